"""The project store: init, the add-part pipeline's round trip, views, reuse, replace, remove, q_part.

docs/design.md §9 "The store": what add_part stores and the public `fcgs` / `labelings`
views return must equal, bit for bit, what compute_fcgs computes; the views show
only committed shards; a part is written completely or not at all; re-adding an
unchanged file reuses it; a refused command leaves the project byte-identical.
"""
from __future__ import annotations

import math
import shutil
import warnings

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.errors import GripError
from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.engine.grid import cell_widths
from gripdesign.engine.mesh import load_part
from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.workflows.parts import AddRequest, add_part, compute_fcgs, list_parts, q_bound, remove_part
from gripdesign.store.settings import DEFAULT_TOML, TOML_NAME

N = 40  # contacts per part in these tests: C(40, 3) = 9,880 triplets, milliseconds each


def _add(project, file, **kw):
    kw.setdefault("contacts", N)
    return add_part(project, AddRequest(file=file, **kw))


def _bits(a: np.ndarray) -> np.ndarray:
    """Bit pattern of a numeric array (distinguishes -0.0 from 0.0, compares NaN exactly)."""
    a = np.ascontiguousarray(a)
    return a.view(f"u{a.dtype.itemsize}") if a.dtype.kind == "f" else a


def _assert_table_equal(got: pa.Table, want: pa.Table):
    """Columns of want (with their arrow types) equal got's, bit for bit."""
    for field in want.schema:
        col = got.column(field.name)
        assert col.type == field.type, (field.name, col.type, field.type)
        g, w = col.to_numpy(), want.column(field.name).to_numpy()
        assert g.dtype == w.dtype and np.array_equal(_bits(g), _bits(w)), field.name


def _arrow(con, sql, params=()) -> pa.Table:
    """Arrow table of a query on con (the copy duckdb warns about is irrelevant at this size)."""
    res = con.execute(sql, list(params))
    fetch = getattr(res, "to_arrow_table", None) or res.fetch_arrow_table  # duckdb >= 1.4 / older
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return fetch()


def _view(project, sql, params=()):
    with Project.open(project, read_only=True) as pr:
        return _arrow(pr.con, sql, params)


# ----------------------------------------------------------------------------- init
def test_init_creates_settings_catalog_and_folders(tmp_path):
    pr = Project.init(tmp_path / "p")
    pr.close()
    root = tmp_path / "p"
    assert (root / TOML_NAME).read_text() == DEFAULT_TOML
    assert (root / schema.DB_NAME).is_file()
    for sub in (schema.FCGS_DIR, schema.LABELS_DIR, schema.MESH_DIR):
        assert (root / sub).is_dir() and not any((root / sub).iterdir())
    with Project.open(root, read_only=True) as pr:
        assert pr.parts() == []
        assert pr.con.execute("SELECT count(*) FROM contacts").fetchone() == (0,)
        grid = pr.con.execute("SELECT dim, width, ncells FROM grid ORDER BY dim").fetchall()
        widths, counts = cell_widths(pr.settings.tolerances)
        want = sorted((f, float(w), int(c)) for f, w, c in zip(FEATURE_NAMES, widths, counts))
        assert grid == want


def test_init_refuses_an_existing_project_and_a_file(tmp_path, project, tree_digest):
    before = tree_digest(project)
    with pytest.raises(GripError, match="already a gripdesign project"):
        Project.init(project)
    assert tree_digest(project) == before
    f = tmp_path / "afile"
    f.write_text("x")
    with pytest.raises(GripError, match="not a folder"):
        Project.init(f)
    assert f.read_text() == "x"


def test_open_refuses_a_folder_that_is_not_a_project(tmp_path):
    with pytest.raises(GripError, match="not a gripdesign project"):
        Project.open(tmp_path)


# ----------------------------------------------------------------------------- views
def _schema_names(sch):
    return ["part_id"] + [f.name for f in sch]


def test_views_work_on_a_project_with_no_parts(project):
    with Project.open(project, read_only=True) as pr:
        for view, sch in (("fcgs", schema.FCGS_SCHEMA), ("labelings", schema.LABELS_SCHEMA)):
            t = _arrow(pr.con, f"SELECT * FROM {view}")
            assert t.num_rows == 0 and t.column_names == _schema_names(sch)
            types = dict(pr.con.execute(f"SELECT column_name, column_type FROM (DESCRIBE {view})").fetchall())
            assert types["part_id"] == "BIGINT" and types["quality"] == "DOUBLE" and types["c1"] == "INTEGER"
            got = pr.con.execute(f"SELECT count(*), max(quality) FROM {view} WHERE part_id = 1").fetchone()
            assert got == (0, None)


# ----------------------------------------------------------------------------- round trip
def test_round_trip_is_bit_identical(project, part_files):
    file = part_files["sphere"]
    res = _add(project, file, workers=2, count_fc=True)
    assert res["reused"] is False and res["n_contacts"] == N and res["n_fc"] > res["n_grasps"]
    mesh = load_part(file)
    with Project.open(project, read_only=True) as pr:
        settings = pr.settings
        comp = compute_fcgs(mesh, N, settings, settings.grasp.q_min, workers=1, count_fc=True)
        pid = res["part_id"]
        en = comp["enumeration"]
        assert len(en.quality) > 100
        fc = _arrow(pr.con, "SELECT * FROM fcgs WHERE part_id = ? ORDER BY grasp_id", [pid])
        assert fc.column_names == _schema_names(schema.FCGS_SCHEMA)
        assert fc.num_rows == len(en.quality) == res["n_grasps"]
        _assert_table_equal(fc, comp["fcgs"])
        assert fc.column("part_id").type == pa.int64() and set(fc.column("part_id").to_pylist()) == {pid}
        lab = _arrow(pr.con, "SELECT * FROM labelings WHERE part_id = ? ORDER BY grasp_id, perm", [pid])
        assert lab.num_rows == comp["labels"].num_rows == res["n_labelings"]
        _assert_table_equal(lab, comp["labels"])
        _assert_table_equal(pr.fcgs_table(pid), comp["fcgs"])  # the catalog's own reader
        # contacts and mesh read back
        c, want = pr.contacts(pid), comp["contacts"]
        for name in ("points", "normals", "tangents", "face_ids"):
            a, b = getattr(c, name), getattr(want, name)
            assert a.dtype == b.dtype and np.array_equal(_bits(a), _bits(b)), name
        m = pr.mesh(pid)
        assert np.array_equal(_bits(m.vertices), _bits(mesh.vertices)) and np.array_equal(m.faces, mesh.faces)
        assert np.array_equal(_bits(m.com), _bits(mesh.com)) and m.rho == mesh.rho and m.volume == mesh.volume
        # the stored mesh regenerates the stored contacts (tangent rule "in the part's mesh as stored")
        again = sample_contacts(m, N, settings.grasp.seed)
        assert np.array_equal(again.points, c.points) and np.array_equal(again.tangents, c.tangents)
        row = pr.part_by_id(pid)
    assert row["n_triplets"] == math.comb(N, 3) == en.n_triplets and row["n_fc"] == en.n_fc
    assert row["best_q"] == float(en.quality.max()) and row["q_part"] == settings.grasp.q_min
    assert (row["com_x"], row["com_y"], row["com_z"]) == tuple(float(x) for x in mesh.com)
    assert row["rho"] == mesh.rho and row["volume"] == mesh.volume and row["n_faces"] == len(mesh.faces)
    # the shard on disk is what the view reads (hive partition part_id=<id>)
    shard = project / row["fcgs_file"]
    assert shard.parent.name == f"part_id={pid}" and shard.is_file()
    _assert_table_equal(pq.read_table(shard), comp["fcgs"])


def test_parts_listing_matches_the_stored_rows(project, part_files):
    a = _add(project, part_files["sphere"])
    b = _add(project, part_files["box"], name="box-1")
    rows = list_parts(project)
    assert [r["name"] for r in rows] == ["sphere", "box-1"] and [r["part_id"] for r in rows] == [1, 2]
    for r, res in zip(rows, (a, b)):
        for k in ("n_contacts", "n_triplets", "n_fc", "n_grasps", "best_q", "q_part"):
            assert r[k] == res[k], k
    got = _view(project, "SELECT part_id, count(*) AS n FROM fcgs GROUP BY part_id ORDER BY part_id").to_pylist()
    assert got == [{"part_id": 1, "n": a["n_grasps"]}, {"part_id": 2, "n": b["n_grasps"]}]


# ----------------------------------------------------------------------------- crash debris
def test_stray_shards_are_not_visible(project, part_files):
    res = _add(project, part_files["sphere"])
    pid = res["part_id"]
    with Project.open(project, read_only=True) as pr:
        row = pr.part_by_id(pid)
    shard = project / row["fcgs_file"]
    lshard = project / row["labels_file"]
    # debris: an uncommitted generation of the same part, a part that never committed, a temp file
    for src, d in ((shard, schema.FCGS_DIR), (lshard, schema.LABELS_DIR)):
        shutil.copy(src, src.with_name("g999.parquet"))
        (project / d / "part_id=77").mkdir()
        shutil.copy(src, project / d / "part_id=77" / "g5.parquet")
        shutil.copy(src, src.with_name(f".tmp-123-{src.name}"))
    for view, n in (("fcgs", res["n_grasps"]), ("labelings", res["n_labelings"])):
        got = _view(project, f"SELECT part_id, count(*) AS n FROM {view} GROUP BY part_id").to_pylist()
        assert got == [{"part_id": pid, "n": n}], view


def test_crash_before_commit_leaves_the_previous_state(project, part_files):
    _add(project, part_files["sphere"])
    before_rows = list_parts(project)
    before_view = _view(project, "SELECT * FROM fcgs ORDER BY part_id, grasp_id")

    class Crash(Exception):
        pass

    def hook(phase):
        if phase == "commit":  # shards are on disk, the catalog transaction has not run
            raise Crash

    with pytest.raises(Crash):
        add_part(project, AddRequest(file=part_files["box"], contacts=N), hook=hook)
    assert list_parts(project) == before_rows
    after_view = _view(project, "SELECT * FROM fcgs ORDER BY part_id, grasp_id")
    assert after_view.equals(before_view)
    debris = list((project / schema.FCGS_DIR / "part_id=2").glob("*.parquet"))
    assert len(debris) == 1 and pq.read_table(debris[0]).num_rows > 0  # written, never committed: invisible
    assert _view(project, "SELECT count(*) AS n FROM contacts WHERE part_id = 2").to_pylist() == [{"n": 0}]


# ----------------------------------------------------------------------------- reuse and replace
def test_readding_the_same_file_reuses_it(project, part_files, tree_digest):
    first = _add(project, part_files["sphere"])
    before = tree_digest(project)
    again = _add(project, part_files["sphere"])
    assert again["reused"] is True and first["reused"] is False
    for k in ("part_id", "n_grasps", "n_fc", "best_q", "n_contacts"):
        assert again[k] == first[k]
    assert tree_digest(project) == before


def test_changed_contacts_need_replace_and_then_recompute(project, part_files, tree_digest):
    first = _add(project, part_files["sphere"])
    before = tree_digest(project)
    with pytest.raises(GripError, match="already exists"):
        _add(project, part_files["sphere"], contacts=N + 10)
    assert tree_digest(project) == before
    new = _add(project, part_files["sphere"], contacts=N + 10, replace=True)
    assert new["reused"] is False and new["n_contacts"] == N + 10 and new["part_id"] == first["part_id"]
    assert new["n_triplets"] == math.comb(N + 10, 3)
    got = _view(project, "SELECT count(*) AS n, max(c3) AS m FROM fcgs").to_pylist()[0]
    assert got["n"] == new["n_grasps"] and got["m"] >= N  # contacts beyond the old N appear
    with Project.open(project, read_only=True) as pr:
        assert pr.con.execute("SELECT count(*) FROM contacts").fetchone() == (N + 10,)
        row = pr.part_by_id(new["part_id"])
    files = sorted(p.name for p in (project / schema.FCGS_DIR / f"part_id={new['part_id']}").iterdir())
    assert files == [row["fcgs_file"].rsplit("/", 1)[1]]  # the replaced generation's shard is gone


def test_changed_toml_setting_recomputes_with_replace(project, part_files):
    first = _add(project, part_files["sphere"])
    toml = project / TOML_NAME
    toml.write_text(toml.read_text().replace("q_min = 0.1 ", "q_min = 0.05"))
    with pytest.raises(GripError, match="already exists"):
        _add(project, part_files["sphere"])
    new = _add(project, part_files["sphere"], replace=True)
    assert new["reused"] is False and new["q_part"] == 0.05 and new["n_grasps"] > first["n_grasps"]


def test_duplicate_name_is_refused_and_the_project_is_unchanged(project, part_files, tree_digest):
    _add(project, part_files["sphere"], name="p")
    before = tree_digest(project)
    with pytest.raises(GripError, match="already exists") as err:
        _add(project, part_files["box"], name="p")
    assert "box.stl" in str(err.value)
    assert tree_digest(project) == before


# ----------------------------------------------------------------------------- remove
def test_remove_part(project, part_files, tree_digest):
    a = _add(project, part_files["sphere"])
    b = _add(project, part_files["box"])
    with Project.open(project, read_only=True) as pr:
        row_a = pr.part_by_id(a["part_id"])
    removed = remove_part(project, "sphere")
    assert removed["part_id"] == a["part_id"]
    assert [r["name"] for r in list_parts(project)] == ["box"]
    for key in ("fcgs_file", "labels_file", "mesh_file"):
        assert not (project / row_a[key]).exists()
    assert _view(project, "SELECT DISTINCT part_id FROM fcgs").to_pylist() == [{"part_id": b["part_id"]}]
    assert _view(project, "SELECT count(*) AS n FROM contacts WHERE part_id = ?", [a["part_id"]]).to_pylist() \
        == [{"n": 0}]
    before = tree_digest(project)
    with pytest.raises(GripError, match="no part named"):
        remove_part(project, "sphere")
    assert tree_digest(project) == before
    remove_part(project, "box")
    assert list_parts(project) == []
    assert _view(project, "SELECT count(*) AS n FROM labelings").to_pylist() == [{"n": 0}]


# ----------------------------------------------------------------------------- q_part
@pytest.mark.parametrize("q_min, mass, accel, force, want", [
    (0.1, None, 0.0, 100.0, 0.1),
    (0.1, 0.5, 0.0, 100.0, 0.1),  # 0.04905 < q_min
    (0.1, 2.0, 0.0, 100.0, 2.0 * 9.81 / 100.0),
    (0.1, 1.0, 10.19, 100.0, 1.0 * 20.0 / 100.0),
    (0.3, 1.0, 10.19, 100.0, 0.3),
    (0.1, 1.0, 0.0, 50.0, 9.81 / 50.0),
])
def test_q_bound(q_min, mass, accel, force, want):
    assert q_bound(q_min, mass, accel, 9.81, force) == pytest.approx(want, rel=1e-15)


def test_mass_raises_the_bound_and_keeps_exactly_the_grasps_above_it(project, part_files):
    base = _add(project, part_files["sphere"], name="base", count_fc=True)
    heavy = _add(project, part_files["sphere"], name="heavy", mass=1.0, accel=10.19, count_fc=True)
    assert base["q_part"] == 0.1 and heavy["q_part"] == pytest.approx(0.2, rel=1e-15)
    cols = "c1, c2, c3, quality, d, theta3"
    a = _view(project, f"SELECT {cols} FROM fcgs WHERE part_id = ? AND quality > ? ORDER BY grasp_id",
              [base["part_id"], heavy["q_part"]])
    b = _view(project, f"SELECT {cols} FROM fcgs WHERE part_id = ? ORDER BY grasp_id", [heavy["part_id"]])
    assert 0 < b.num_rows < base["n_grasps"] and a.equals(b)
    assert heavy["n_fc"] == base["n_fc"] > 0
    light = _add(project, part_files["sphere"], name="light", mass=0.5)  # m a / F = 0.049 < q_min
    assert light["q_part"] == 0.1 and light["n_grasps"] == base["n_grasps"]


def test_finger_force_comes_from_the_toml(project, part_files):
    toml = project / TOML_NAME
    toml.write_text(toml.read_text().replace("finger_force_n = 100.0", "finger_force_n = 50.0"))
    res = _add(project, part_files["sphere"], mass=1.0)
    assert res["q_part"] == pytest.approx(9.81 / 50.0, rel=1e-15)
    got = _view(project, "SELECT min(quality) AS q FROM fcgs").to_pylist()[0]["q"]
    assert got > res["q_part"]
