"""Bad input, systematically (issue 7): the corpus of tests/bad_inputs/make_corpus.py and a hand-edited store.

The convention (docs/internals.md): a user mistake exits with code 2 and prints
exactly one stderr line, starting "error:" and naming the file, without a
traceback, and the project folder stays byte-identical (every file and folder
hashed before and after). A few inputs are legitimate but odd: they are
documented successes (``outcome="stored"`` in the corpus, each with a note).
A store edited by hand (deleted, corrupted or stray files, edited rows, a
missing catalog) never makes add-part / parts / check crash: `check` names
what is wrong, `check --repair` fixes it, and adding the part again restores it.
Security: part names and paths never escape the project; names and paths with
quotes, semicolons and glob characters are stored verbatim (SQL parameters,
escaped view paths), and a project in such a folder reads only its own shards.
"""
from __future__ import annotations

import json
import os
import shutil
import unicodedata
from pathlib import Path

import duckdb
import pytest
from bad_inputs.make_corpus import (HOSTILE_NAMES, PART_CASES, TOML_CASES, build, cube_triangles,
                                    stl_binary)

from gripdesign.engine import mesh as mesh_mod
from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.store.locks import LOCK_NAME
from gripdesign.workflows.parts import AddRequest, add_part
from gripdesign.store.settings import TOML_NAME
from cli_checks import error_line as _error_line, ok as _ok

N = 20  # contacts per part: C(20, 3) = 1,140 triplets, a few milliseconds


def _parts(run_cli, project) -> list[dict]:
    return json.loads(_ok(run_cli("parts", "-p", project, "--json")).stdout)["parts"]


def _sound(run_cli, project):
    r = _ok(run_cli("check", "-p", project))
    assert "project is sound" in r.stdout, r.stdout


def _fcgs_count(project, part_id: int) -> int:
    with Project.open(project, read_only=True) as pr:
        return pr.con.execute("SELECT count(*) FROM fcgs WHERE part_id = ?", [part_id]).fetchone()[0]


# ----------------------------------------------------------------------------- projects
@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """Two good part files: the 20 mm cube and a 30 mm one."""
    d = tmp_path_factory.mktemp("good")
    (d / "cube.stl").write_bytes(stl_binary(cube_triangles()))
    (d / "cube30.stl").write_bytes(stl_binary(cube_triangles(1.5)))
    return {"cube": d / "cube.stl", "cube30": d / "cube30.stl"}


@pytest.fixture(scope="module")
def template(tmp_path_factory, inputs) -> Path:
    """A project holding the part 'cube' (id 1); copied, never used itself."""
    pr = Project.init(tmp_path_factory.mktemp("template") / "proj")
    pr.close()
    add_part(pr.path, AddRequest(file=inputs["cube"], contacts=N))
    return pr.path


@pytest.fixture
def stocked(template, tmp_path) -> Path:
    """A copy of the template in its own folder (its stored views still name the template's files;
    gripdesign's own connections read the copy's through TEMP views)."""
    dest = tmp_path / "proj"
    shutil.copytree(template, dest, symlinks=True)
    return dest


@pytest.fixture
def sound(stocked, run_cli) -> Path:
    """The copy after `check --repair` pointed its stored views here: `check` finds it sound."""
    _ok(run_cli("check", "--repair", "-p", stocked))
    return stocked


# ----------------------------------------------------------------------------- the part-file corpus
def test_the_corpus_is_large_enough():
    assert len(PART_CASES) + len(TOML_CASES) + len(HOSTILE_NAMES) >= 30
    assert len({c.id for c in PART_CASES}) == len(PART_CASES)
    assert all(c.note for c in PART_CASES if c.outcome == "stored")  # every odd success says why


@pytest.mark.parametrize("case", [c for c in PART_CASES if c.outcome == "refused"], ids=lambda c: c.id)
def test_bad_part_file_is_refused(case, stocked, tmp_path, run_cli, tree_digest, monkeypatch):
    path = build(case, tmp_path / "in")
    for key, value in case.patch.items():
        monkeypatch.setattr(mesh_mod, key, value)
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", path, "-p", stocked, "--contacts", N, *case.args), path)
    for w in case.words:
        assert w in line, (w, line)
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("case", [c for c in PART_CASES if c.outcome == "stored"], ids=lambda c: c.id)
def test_odd_but_legitimate_part_is_stored(case, project, tmp_path, run_cli):
    path = build(case, tmp_path / "in")
    res = json.loads(_ok(run_cli("add-part", path, "-p", project, "--contacts", N, "--json", *case.args)).stdout)
    assert res["reused"] is False and res["n_contacts"] == N and res["n_triplets"] == 1140
    assert [p["name"] for p in _parts(run_cli, project)] == [Path(case.filename).stem]
    _sound(run_cli, project)


def test_path_with_spaces_and_non_ascii_letters(project, tmp_path, run_cli, tree_digest):
    folder = tmp_path / "my parts — Größe"
    folder.mkdir()
    good = folder / "Flansch ø 12 (v2).stl"
    good.write_bytes(stl_binary(cube_triangles()))
    res = json.loads(_ok(run_cli("add-part", good, "-p", project, "--contacts", N, "--json")).stdout)
    # the default name is the file stem with each run of other characters turned into '_'
    assert res["name"] == "Flansch_ø_12_v2" and res["source"] == str(good)
    bad = folder / "leer ü.stl"
    bad.write_bytes(b"")
    before = tree_digest(project)
    _error_line(run_cli("add-part", bad, "-p", project, "--contacts", N), bad, "empty")
    assert tree_digest(project) == before


def test_control_characters_in_a_path_stay_on_one_line(stocked, tmp_path, run_cli, tree_digest):
    bad = tmp_path / "two\nlines\tand\x1bescape.stl"
    bad.write_bytes(b"")
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", bad, "-p", stocked, "--contacts", N), "two\\nlines\\tand\\x1bescape.stl")
    assert "empty" in line
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("name", HOSTILE_NAMES, ids=repr)
def test_hostile_part_name_is_refused(name, stocked, inputs, run_cli, tree_digest):
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", inputs["cube30"], "-p", stocked, "--contacts", N, "--name", name),
                       inputs["cube30"])
    assert "not a plain file name" in line
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("args", [("add-part", "CUBE", "--contacts", "abc"), ("add-part", "CUBE", "--bogus"),
                                  ("add-part",), ("frobnicate",), ("check", "--repair", "yes")],
                         ids=lambda a: " ".join(a))
def test_usage_mistakes_are_one_line_too(args, stocked, inputs, run_cli, tree_digest):
    before = tree_digest(stocked)
    argv = [inputs["cube"] if a == "CUBE" else a for a in args]
    line = _error_line(run_cli(*argv, "-p", stocked) if args[0] != "frobnicate" else run_cli(*argv))
    assert "--help" in line
    assert tree_digest(stocked) == before


# ----------------------------------------------------------------------------- gripdesign.toml
@pytest.mark.parametrize("case", TOML_CASES, ids=lambda c: c.id)
def test_bad_settings_are_refused_by_every_command(case, stocked, inputs, run_cli, tree_digest):
    toml = stocked / TOML_NAME
    toml.write_bytes(case.text)
    before = tree_digest(stocked)
    for args in (("add-part", inputs["cube30"], "--contacts", N), ("parts",), ("check",), ("remove-part", "cube")):
        line = _error_line(run_cli(*args, "-p", stocked), toml)
        for w in case.words:
            assert w in line, (w, line)
    assert tree_digest(stocked) == before


def test_a_missing_toml_means_not_a_project(stocked, inputs, run_cli, tree_digest):
    (stocked / TOML_NAME).unlink()
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", inputs["cube30"], "-p", stocked), stocked)
    assert "not a gripdesign project" in line
    assert tree_digest(stocked) == before


# ----------------------------------------------------------------------------- a store edited by hand
def _row(project, name: str) -> dict:
    with Project.open(project, read_only=True) as pr:
        return pr.part(name)


def test_deleted_shard_is_reported_and_readding_restores_it(sound, inputs, run_cli, tree_digest):
    _ok(run_cli("add-part", inputs["cube30"], "-p", sound, "--contacts", N))
    row, other = _row(sound, "cube"), _row(sound, "cube30")
    (sound / row["fcgs_file"]).unlink()
    assert [p["name"] for p in _parts(run_cli, sound)] == ["cube", "cube30"]  # the catalog still lists it
    before = tree_digest(sound)
    r = run_cli("check", "-p", sound)
    assert r.exit_code == 1 and f"problem: part 'cube': missing {row['fcgs_file']}" in r.stdout, r.stdout
    assert tree_digest(sound) == before  # check without --repair only reads
    with Project.open(sound, read_only=True) as pr:  # the damaged part's rows raise a clear error ...
        with pytest.raises(duckdb.Error, match="check --repair"):
            pr.con.execute("SELECT count(*) FROM fcgs").fetchone()
        # ... while the other part's rows still read
        assert pr.con.execute("SELECT count(*) FROM fcgs WHERE part_id = ?", [other["part_id"]]).fetchone() \
            == (other["n_grasps"],)
    r = _ok(run_cli("add-part", inputs["cube"], "-p", sound, "--contacts", N, "--json"))
    assert json.loads(r.stdout)["reused"] is False and "damaged; recomputing" in r.stderr
    _sound(run_cli, sound)
    assert _fcgs_count(sound, row["part_id"]) == row["n_grasps"]


def test_corrupted_shard_is_dropped_by_repair(sound, inputs, run_cli):
    row = _row(sound, "cube")
    shard = sound / row["labels_file"]
    data = bytearray(shard.read_bytes())
    data[len(data) // 2] ^= 0xFF  # same size, one byte flipped
    shard.write_bytes(bytes(data))
    r = run_cli("check", "-p", sound)
    assert r.exit_code == 1 and f"{row['labels_file']} does not match its checksum" in r.stdout
    r = _ok(run_cli("check", "--repair", "-p", sound))
    assert "dropped damaged part 'cube'" in r.stdout and "project is sound now" in r.stdout
    assert _parts(run_cli, sound) == []
    assert not any((sound / schema.LABELS_DIR).rglob("*.parquet"))  # its other files went as debris
    _sound(run_cli, sound)
    _ok(run_cli("add-part", inputs["cube"], "-p", sound, "--contacts", N))
    _sound(run_cli, sound)


def test_truncated_shard_leaves_parts_and_adding_working(stocked, inputs, run_cli):
    row = _row(stocked, "cube")
    (stocked / row["fcgs_file"]).write_bytes(b"PAR1")  # not a parquet file any more
    assert [p["name"] for p in _parts(run_cli, stocked)] == ["cube"]
    _ok(run_cli("add-part", inputs["cube30"], "-p", stocked, "--contacts", N))
    r = run_cli("check", "-p", stocked)
    assert r.exit_code == 1 and "does not match its checksum" in r.stdout
    with Project.open(stocked, read_only=True) as pr:
        with pytest.raises(duckdb.Error, match="unreadable"):
            pr.con.execute("SELECT * FROM fcgs WHERE part_id = ?", [row["part_id"]]).fetchall()


def test_stray_files_are_invisible_debris(sound, inputs, run_cli, tree_digest):
    row = _row(sound, "cube")
    shard = sound / row["fcgs_file"]
    strays = [shard.with_name("notes.txt"), shard.with_name(f".tmp-123-{shard.name}"),
              sound / schema.FCGS_DIR / "part_id=99" / "g5.parquet", sound / schema.MESH_DIR / "stray.npy"]
    for p in strays:
        p.parent.mkdir(exist_ok=True)
        p.write_bytes(shard.read_bytes())
    assert _fcgs_count(sound, row["part_id"]) == row["n_grasps"]
    assert _fcgs_count(sound, 99) == 0
    r = run_cli("check", "-p", sound)
    assert r.exit_code == 1
    for p in strays:
        assert f"debris: {p.relative_to(sound)}" in r.stdout
    _ok(run_cli("add-part", inputs["cube30"], "-p", sound, "--contacts", N))
    kept = {k: v for k, v in tree_digest(sound).items() if not any(k == str(p.relative_to(sound)) for p in strays)}
    r = _ok(run_cli("check", "--repair", "-p", sound))
    assert r.stdout.count("repaired: removed debris") == len(strays)
    assert not any(p.exists() for p in strays) and not (sound / schema.FCGS_DIR / "part_id=99").exists()
    after = tree_digest(sound)
    assert all(after.get(k) == v for k, v in kept.items() if k != "./gripdesign.duckdb" and "part_id=99" not in k)
    _sound(run_cli, sound)


def test_deleted_mesh_file_is_reported(sound, run_cli):
    row = _row(sound, "cube")
    (sound / row["mesh_file"]).unlink()
    r = run_cli("check", "-p", sound)
    assert r.exit_code == 1 and f"missing {row['mesh_file']}" in r.stdout
    with Project.open(sound, read_only=True) as pr:
        with pytest.raises(Exception, match="check --repair") as err:
            pr.mesh(row["part_id"])
    assert type(err.value).__name__ == "GripError"


def test_edited_rows_are_reported_and_repaired(sound, run_cli):
    con = duckdb.connect(str(sound / schema.DB_NAME))
    con.execute("UPDATE parts SET n_grasps = n_grasps + 1 WHERE name = 'cube'")
    con.execute("INSERT INTO contacts SELECT 42, contact_id, x, y, z, nx, ny, nz, tx, ty, tz, face_id "
                "FROM contacts WHERE part_id = 1")
    con.close()
    r = run_cli("check", "-p", sound)
    assert r.exit_code == 1
    assert "fcgs has" in r.stdout and "contacts of part_id 42" in r.stdout
    r = _ok(run_cli("check", "--repair", "-p", sound))
    assert "dropped damaged part 'cube'" in r.stdout and "dropped the contacts of part_id 42" in r.stdout
    _sound(run_cli, sound)


@pytest.mark.parametrize("damage", ["catalog-deleted", "catalog-garbage", "catalog-empty"])
def test_a_damaged_catalog_is_refused_by_every_command(damage, stocked, inputs, run_cli, tree_digest):
    db = stocked / schema.DB_NAME
    if damage == "catalog-deleted":
        db.unlink()
    else:
        db.write_bytes(b"" if damage == "catalog-empty" else os.urandom(4096))
    before = tree_digest(stocked)
    for args in (("add-part", inputs["cube30"], "--contacts", N), ("parts",), ("check",), ("check", "--repair"),
                 ("remove-part", "cube")):
        line = _error_line(run_cli(*args, "-p", stocked), db if damage != "catalog-deleted" else stocked)
        assert "catalog" in line
    assert tree_digest(stocked) == before


def test_lock_path_that_is_a_folder_is_refused(stocked, inputs, run_cli, tree_digest):
    (stocked / LOCK_NAME).unlink()
    (stocked / LOCK_NAME).mkdir()
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", inputs["cube30"], "-p", stocked, "--contacts", N), stocked)
    assert "cannot open the project lock" in line
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("folder", [schema.FCGS_DIR, schema.MESH_DIR])
def test_store_folder_replaced_by_a_file_is_refused(folder, stocked, inputs, run_cli, tree_digest):
    shutil.rmtree(stocked / folder)
    (stocked / folder).write_text("not a folder")
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", inputs["cube30"], "-p", stocked, "--contacts", N), stocked)
    assert "cannot write" in line and folder in line
    assert tree_digest(stocked) == before  # nothing staged is left behind


def test_moved_project_reads_its_own_shards(template, tmp_path, run_cli):
    """A copied project reads the copy's shards (TEMP views); check flags the stored views, repair rewrites them."""
    src = tmp_path / "src"
    shutil.copytree(template, src)
    _ok(run_cli("check", "--repair", "-p", src))
    dest = tmp_path / "moved"
    shutil.move(src, dest)
    n = _row(dest, "cube")["n_grasps"]
    assert _fcgs_count(dest, 1) == n  # the old folder is gone: these rows come from dest
    r = run_cli("check", "-p", dest)
    assert r.exit_code == 1 and "the stored view fcgs does not list exactly the committed files" in r.stdout
    _ok(run_cli("check", "--repair", "-p", dest))
    _sound(run_cli, dest)
    con = duckdb.connect(str(dest / schema.DB_NAME), read_only=True)  # a user's own session: stored views
    assert con.execute("SELECT count(*) FROM fcgs").fetchone() == (n,)
    con.close()


# ----------------------------------------------------------------------------- security
def _files_outside(root: Path, skip: Path) -> set[str]:
    out = set()
    for dirpath, dirnames, filenames in os.walk(root):
        if Path(dirpath) == skip or skip in Path(dirpath).parents:
            continue
        out |= {str(Path(dirpath, f).relative_to(root)) for f in filenames}
        out |= {str(Path(dirpath, d).relative_to(root)) + "/" for d in dirnames}
    return out


def test_hostile_paths_and_names_never_escape_the_project(tmp_path, run_cli, monkeypatch):
    """Quotes, semicolons, '$(...)', glob characters and '..' in folder, file and part names: the catalog
    holds them verbatim, no file appears outside the project, and the project reads only its own shards
    although a sibling folder matches its path as a glob pattern."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    hostile = "p[1]*'; DROP TABLE parts; -- $(touch pwned)"
    decoy = tmp_path / "p1X'; DROP TABLE parts; -- $(touch pwned)"  # matches `hostile` read as a glob
    proj = tmp_path / hostile
    for p in (decoy, proj):
        _ok(run_cli("init", p))
    src = tmp_path / "in \"quoted\" ; dir"
    src.mkdir()
    big = src / "x'; DROP TABLE parts; --.stl"
    big.write_bytes(stl_binary(cube_triangles(2.0)))
    small = src / "cube.stl"
    small.write_bytes(stl_binary(cube_triangles()))
    _ok(run_cli("add-part", small, "-p", decoy, "--contacts", N + 5))  # decoy's part 1: other rows
    before = _files_outside(tmp_path, proj)
    odd = ["Größe_ø-1.5+x", "DROP.TABLE--parts", "ｆｕｌｌ", unicodedata.normalize("NFD", "Käse")]
    r = _ok(run_cli("add-part", big, "-p", proj, "--contacts", N, "--json"))
    for name in odd:
        _ok(run_cli("add-part", small, "-p", proj, "--contacts", N, "--name", name))
    assert _files_outside(tmp_path, proj) == before and not any(work.iterdir())
    res = json.loads(r.stdout)
    assert res["name"] == "x_DROP_TABLE_parts_--" and res["source"] == str(big)
    with Project.open(proj, read_only=True) as pr:
        rows = pr.parts()
        assert [p["name"] for p in rows] == ["x_DROP_TABLE_parts_--"] + [unicodedata.normalize("NFC", n) for n in odd]
        assert rows[0]["source"] == str(big)
        got = pr.con.execute("SELECT part_id, count(*) FROM fcgs GROUP BY part_id ORDER BY part_id").fetchall()
        assert got == [(p["part_id"], p["n_grasps"]) for p in rows]
        assert pr.con.execute("SELECT count(*) FROM labelings").fetchone()[0] == sum(p["n_labelings"] for p in rows)
    for name in ("x'; DROP TABLE parts; --", "../" + hostile):
        _error_line(run_cli("remove-part", name, "-p", proj), "no part named")
    _ok(run_cli("remove-part", "DROP.TABLE--parts", "-p", proj))
    assert len(_parts(run_cli, proj)) == len(odd)
    _sound(run_cli, proj)
    assert _files_outside(tmp_path, proj) == before


@pytest.mark.parametrize("char", ["?", "\\"])
def test_project_path_duckdb_cannot_open_is_refused(char, tmp_path, run_cli, tree_digest):
    """DuckDB reads '?' in a database path as the start of its options and '\\' as '/': refused up front."""
    before = tree_digest(tmp_path)
    target = tmp_path / f"line{char}7"
    line = _error_line(run_cli("init", target), target)
    assert "DuckDB cannot open" in line
    assert tree_digest(tmp_path) == before
