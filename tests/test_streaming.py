"""Streaming the FCGS to its shards (workflows/parts.py compute_fcgs, store/catalog.py Spool).

Kept grasps become rows a chunk of STREAM_GRASPS at a time, written to a temporary shard in
the project while the enumeration runs; the rows must not depend on the chunking, a live
add-part's temporary shard is not debris (a dead one's is), a failed add-part leaves no file,
and a catalog of schema version 1 (n_fc NOT NULL) is upgraded on its next write.
"""
from __future__ import annotations

import os

import duckdb
import pyarrow as pa
import pytest

from gripdesign.engine.errors import GripError
from gripdesign.engine.mesh import load_part
from gripdesign.workflows import parts as parts_mod
from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.store.files import Spool
from gripdesign.workflows.check import check_project
from gripdesign.workflows.parts import AddRequest, add_part, compute_fcgs

N = 40


def _rows(project, view: str, pid: int) -> pa.Table:
    order = "grasp_id" if view == "fcgs" else "grasp_id, perm"
    with Project.open(project, read_only=True) as pr:
        return pr.con.sql(f"SELECT * EXCLUDE (part_id) FROM {view} WHERE part_id = {int(pid)} ORDER BY {order}"
                          ).to_arrow_table()


def test_chunked_rows_equal_one_chunk(project, part_files, tmp_path, monkeypatch):
    """STREAM_GRASPS = 7 (many chunks, a remainder) stores exactly the rows of one in-memory chunk."""
    file = part_files["sphere"]
    with Project.open(project, read_only=True) as pr:
        settings = pr.settings
    whole = compute_fcgs(load_part(file), N, settings, settings.grasp.q_min, workers=1)
    assert whole["n_grasps"] > 30 and whole["n_grasps"] % 7 != 0
    monkeypatch.setattr(parts_mod, "STREAM_GRASPS", 7)
    res = add_part(project, AddRequest(file=file, contacts=N))
    assert res["n_grasps"] == whole["n_grasps"] and res["n_labelings"] == whole["n_labelings"]
    assert res["best_q"] == whole["best_q"]
    for view, key in (("fcgs", "fcgs"), ("labelings", "labels")):
        got = _rows(project, view, res["part_id"])
        assert got.equals(whole[key].select(got.column_names)), view
    assert check_project(project)["ok"]


def test_live_spool_is_not_debris_but_a_dead_ones_is(project):
    sp = Spool(project, schema.FCGS_DIR, schema.FCGS_SCHEMA)
    assert sp.path.name.startswith(f".tmp-{os.getpid()}-")
    assert check_project(project)["ok"]  # this process is alive: its spool is work in progress
    sp.discard()
    assert not sp.path.exists()
    dead = project / schema.FCGS_DIR / ".tmp-999999999-abc.parquet"
    dead.write_bytes(b"left by a crash")
    rep = check_project(project)
    assert not rep["ok"] and rep["debris"] == [f"{schema.FCGS_DIR}/{dead.name}"]
    assert check_project(project, repair=True)["remaining"] == [] and not dead.exists()


def test_failed_add_part_leaves_no_temporary_shard(project, part_files, monkeypatch, tree_digest):
    """An error while the chunks are written (here: in the rows of the labelings) removes the spools."""
    before = tree_digest(project)

    def boom(*a, **k):
        raise GripError("simulated failure", part_files["box"])

    monkeypatch.setattr(parts_mod, "grasp_rows", boom)
    with pytest.raises(GripError):
        add_part(project, AddRequest(file=part_files["box"], contacts=N))
    assert tree_digest(project) == before


def test_schema_version_1_catalog_is_upgraded_on_write(project, part_files):
    con = duckdb.connect(str(project / schema.DB_NAME))
    con.execute("ALTER TABLE parts ALTER COLUMN n_fc SET NOT NULL")
    con.execute("UPDATE meta SET value = '1' WHERE key = 'schema_version'")
    con.close()
    res = add_part(project, AddRequest(file=part_files["box"], contacts=N))
    assert res["n_fc"] is None
    with Project.open(project, read_only=True) as pr:
        got = pr.con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
        assert got == str(schema.SCHEMA_VERSION) == "3"
        assert pr.part_by_id(res["part_id"])["n_fc"] is None
