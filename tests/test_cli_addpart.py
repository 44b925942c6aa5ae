"""`gripdesign init / add-part / parts / remove-part` through typer's CliRunner.

Successful commands print a summary (or one JSON object with --json). A user
mistake exits with code 2 and prints exactly one line on stderr, starting
"error:" and naming the file (or folder), without a traceback, and leaves the
project byte-for-byte unchanged (every file hashed before and after).
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

from gripdesign.store.catalog import Project
from gripdesign.workflows.parts import list_parts
from cli_checks import error_line as _error_line, ok as _ok

N = 40  # --contacts for these tests


@pytest.fixture
def stocked(project, part_files, run_cli):
    """A project holding the sphere part (added through the CLI with --contacts N)."""
    _ok(run_cli("add-part", part_files["sphere"], "-p", project, "--contacts", N))
    return project


# ----------------------------------------------------------------------------- happy paths
def test_init_creates_a_project(tmp_path, run_cli):
    target = tmp_path / "line-7"
    r = _ok(run_cli("init", target))
    assert "created project" in r.stdout and str(target) in r.stdout
    assert (target / "gripdesign.toml").is_file() and (target / "gripdesign.duckdb").is_file()
    assert (target / "fcgs").is_dir()


def test_init_twice_is_refused(project, run_cli, tree_digest):
    before = tree_digest(project)
    _error_line(run_cli("init", project), project)
    assert tree_digest(project) == before


def test_add_part_prints_the_summary(project, part_files, run_cli):
    r = _ok(run_cli("add-part", part_files["sphere"], "-p", project, "--contacts", N, "--count-fc"))
    (row,) = list_parts(project)
    out = r.stdout
    assert "stored: part 'sphere'" in out
    for label, value in (("faces", row["n_faces"]), ("contacts", N), ("triplets decided", math.comb(N, 3)),
                         ("force closure", row["n_fc"]), ("kept (Q > 0.1)", row["n_grasps"])):
        line = next(ln for ln in out.splitlines() if ln.strip().startswith(label))
        assert f"{value:,}" in line, (label, line)
    assert f"{row['best_q']:.4f}" in out and "seconds" in out
    assert r.stderr == ""  # progress bars are off (GRIPDESIGN_PROGRESS=0)


def test_force_closure_count_is_optional_and_recounted_on_request(project, part_files, run_cli):
    """By default n_fc is not counted (NULL); --count-fc on the same file recounts it without
    --replace, and the kept grasps are identical either way."""
    r = _ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N))
    line = next(ln for ln in r.stdout.splitlines() if ln.strip().startswith("force closure"))
    assert "not counted" in line and "--count-fc" in line
    (row,) = list_parts(project)
    assert row["n_fc"] is None
    with Project.open(project, read_only=True) as pr:
        before = pr.fcgs_table(row["part_id"])
    again = json.loads(_ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N, "--json")).stdout)
    assert again["reused"] is True
    counted = json.loads(_ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N, "--count-fc",
                                     "--json")).stdout)
    assert counted["reused"] is False and counted["n_fc"] >= counted["n_grasps"] == row["n_grasps"]
    (row2,) = list_parts(project)
    with Project.open(project, read_only=True) as pr:
        assert pr.fcgs_table(row2["part_id"]).equals(before)
    assert json.loads(_ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N, "--count-fc",
                                  "--json")).stdout)["reused"] is True
    table = _ok(run_cli("parts", "-p", project)).stdout
    assert f"{counted['n_fc']:,}" in table


def test_add_part_json_and_parts_json_agree(project, part_files, run_cli):
    r = _ok(run_cli("add-part", part_files["box"], "-p", project, "--contacts", N, "--name", "b1", "--json",
                    "--count-fc"))
    res = json.loads(r.stdout)
    assert res["name"] == "b1" and res["reused"] is False and res["n_contacts"] == N
    assert res["n_triplets"] == math.comb(N, 3) and 0 <= res["n_grasps"] <= res["n_fc"] <= res["n_triplets"]
    assert set(res) >= {"part_id", "n_faces", "best_q", "q_part", "seconds", "com", "rho", "volume", "repairs"}
    parts = json.loads(_ok(run_cli("parts", "-p", project, "--json")).stdout)["parts"]
    assert len(parts) == 1
    for k in ("name", "part_id", "n_faces", "n_contacts", "n_triplets", "n_fc", "n_grasps", "best_q", "q_part"):
        assert parts[0][k] == res[k], k


def test_parts_table_and_empty_listing(project, part_files, run_cli):
    r = _ok(run_cli("parts", "-p", project))
    assert "no parts yet" in r.stdout
    assert json.loads(_ok(run_cli("parts", "-p", project, "--json")).stdout) == {"parts": []}
    res = json.loads(_ok(run_cli("add-part", part_files["sphere"], "-p", project, "--contacts", N, "--json")).stdout)
    r = _ok(run_cli("parts", "-p", project))
    assert "sphere" in r.stdout and f"{res['n_grasps']:,}" in r.stdout and f"{res['best_q']:.4f}" in r.stdout
    assert " rho " in r.stdout  # the torque scale


def test_project_is_found_from_the_working_directory(stocked, run_cli, monkeypatch):
    monkeypatch.chdir(stocked / "fcgs")  # a subfolder: the project is its nearest ancestor with a toml
    parts = json.loads(_ok(run_cli("parts", "--json")).stdout)["parts"]
    assert [p["name"] for p in parts] == ["sphere"]


def test_readding_says_reused(stocked, part_files, run_cli, tree_digest):
    before = tree_digest(stocked)
    r = _ok(run_cli("add-part", part_files["sphere"], "-p", stocked, "--contacts", N))
    assert "reused the stored FCGS" in r.stdout
    assert json.loads(_ok(run_cli("add-part", part_files["sphere"], "-p", stocked, "--contacts", N,
                                  "--json")).stdout)["reused"] is True
    assert tree_digest(stocked) == before


def test_replace_with_other_contacts_recomputes(stocked, part_files, run_cli):
    r = _ok(run_cli("add-part", part_files["sphere"], "-p", stocked, "--contacts", N + 5, "--replace", "--json"))
    res = json.loads(r.stdout)
    assert res["reused"] is False and res["n_contacts"] == N + 5 and res["part_id"] == 1


def test_mass_option_raises_q_part(project, part_files, run_cli):
    r = _ok(run_cli("add-part", part_files["sphere"], "-p", project, "--contacts", N, "--mass", "2", "--json"))
    assert json.loads(r.stdout)["q_part"] == pytest.approx(2 * 9.81 / 100.0, rel=1e-12)


def test_remove_part(stocked, run_cli, tree_digest):
    r = _ok(run_cli("remove-part", "sphere", "-p", stocked))
    assert "removed part 'sphere'" in r.stdout
    assert list_parts(stocked) == []
    before = tree_digest(stocked)
    line = _error_line(run_cli("remove-part", "sphere", "-p", stocked), stocked)
    assert "no part named 'sphere'" in line
    assert tree_digest(stocked) == before


def test_remove_part_json(stocked, run_cli):
    r = _ok(run_cli("remove-part", "sphere", "-p", stocked, "--json"))
    assert json.loads(r.stdout) == {"removed": "sphere", "part_id": 1}


# ----------------------------------------------------------------------------- bad input
def _binary_stl(mesh) -> bytes:
    return trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False).export(file_type="stl")


def _bad_file(kind, d, box_mesh):
    """Write the bad input `kind` under d; returns (path, words the message must contain)."""
    if kind == "missing":
        return d / "nope.stl", ("no such file",)
    if kind == "unknown-format":
        p = d / "part.xyz"
        p.write_text("1 2 3\n")
        return p, ("unknown part format",)
    if kind == "empty":
        p = d / "empty.stl"
        p.write_bytes(b"")
        return p, ("empty",)
    if kind == "garbage":
        p = d / "junk.obj"
        p.write_bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes())
        return p, ()
    if kind == "truncated-stl":
        p = d / "cut.stl"
        p.write_bytes(_binary_stl(box_mesh)[:-30])
        return p, ("truncated",)
    if kind == "nan":
        p = d / "nan.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
        return p, ("NaN",)
    if kind == "too-few-faces":
        p = d / "two.obj"
        p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\n")
        return p, ("faces",)
    if kind == "zero-volume":
        p = d / "flat.obj"
        p.write_text("v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nf 1 2 3\nf 1 3 4\nf 2 1 4\nf 2 4 3\n")
        return p, ("volume",)
    raise AssertionError(kind)


BAD_FILES = ["missing", "unknown-format", "empty", "garbage", "truncated-stl", "nan", "too-few-faces",
             "zero-volume"]


@pytest.mark.parametrize("kind", BAD_FILES)
def test_bad_part_files_are_refused(kind, stocked, tmp_path, box_mesh, run_cli, tree_digest):
    path, words = _bad_file(kind, tmp_path, box_mesh)
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", path, "-p", stocked, "--contacts", N), path)
    for w in words:
        assert w in line, (w, line)
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("count", ["2", "999999", "0", "-5"])
def test_contact_count_out_of_range_is_refused(count, stocked, part_files, run_cli, tree_digest):
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", part_files["box"], "-p", stocked, "--contacts", count),
                       part_files["box"])
    assert count in line and "3" in line and "5000" in line  # says so and names the limits
    assert tree_digest(stocked) == before


def test_duplicate_name_is_refused(stocked, part_files, run_cli, tree_digest):
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", part_files["box"], "-p", stocked, "--contacts", N, "--name", "sphere"),
                       part_files["box"])
    assert "already exists" in line and "--replace" in line
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("name", ["a/b", "..", "../evil", "x/../y", "with space", ".hidden", ""])
def test_name_that_is_not_a_plain_file_name_is_refused(name, stocked, part_files, run_cli, tree_digest):
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", part_files["box"], "-p", stocked, "--contacts", N, "--name", name),
                       part_files["box"])
    assert "not a plain file name" in line
    assert tree_digest(stocked) == before


@pytest.mark.parametrize("command", ["add-part", "parts", "remove-part"])
def test_folder_that_is_not_a_project_is_refused(command, tmp_path, part_files, run_cli, tree_digest):
    folder = tmp_path / "plain"
    folder.mkdir()
    (folder / "notes.txt").write_text("hello")
    before = tree_digest(folder)
    args = {"add-part": ("add-part", part_files["box"], "--contacts", N), "parts": ("parts",),
            "remove-part": ("remove-part", "x")}[command]
    line = _error_line(run_cli(*args, "-p", folder), folder)
    assert "not a gripdesign project" in line
    assert tree_digest(folder) == before


def test_unknown_units_are_refused(stocked, part_files, run_cli, tree_digest):
    before = tree_digest(stocked)
    line = _error_line(run_cli("add-part", part_files["box"], "-p", stocked, "--units", "furlong"),
                       part_files["box"])
    assert "furlong" in line
    assert tree_digest(stocked) == before
