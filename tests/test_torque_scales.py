"""grasp.torque_scale, add-part --q-min and parts that keep no grasp, through the store and the CLI.

The torque scale shapes a part's FCGS (stored with it; same file and scale reuse, another scale
recomputes), `parts` shows it, solve refuses to mix scales; at "paper" the stored Q is the paper's
(checked against the per-triplet Qhull oracle on the paper's literal wrenches); a part that keeps
fewer than 10 grasps reports its exact best Q, the contacts reaching it and the ways out.
"""
from __future__ import annotations

import itertools
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import trimesh
from cli_checks import error_line, ok
from reference import scaled_reference

from gripdesign.engine.mesh import load_part, mesh_from_arrays
from gripdesign.engine.quality import FC_EPS, contact_data, triplet_quality
from gripdesign.engine.scales import PAPER, RHO, TorqueScale, scaled_quality
from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.workflows.parts import AddRequest, add_part, list_parts
from gripdesign.store.settings import Settings, parse_settings

N = 40
MU, S = 0.6, 5


def _set_scale(project, value: str) -> None:
    toml = project / "gripdesign.toml"
    text = toml.read_text()
    assert 'torque_scale = "rho"' in text  # the default file spells the setting
    toml.write_text(text.replace('torque_scale = "rho"', f"torque_scale = {value}", 1))


@pytest.fixture(scope="module")
def bar_file(tmp_path_factory, write_part):
    """A slender 10 x 10 x 150 mm bar: on "rho" no grasp of its 40 contacts reaches Q 0.1."""
    tm = trimesh.creation.box((10.0, 10.0, 150.0))
    return write_part(mesh_from_arrays(tm.vertices, tm.faces, source="<bar>"), tmp_path_factory.mktemp("bar") / "bar.stl")


# ----------------------------------------------------------------------------- settings
def test_setting_values_and_errors(tmp_path):
    path = tmp_path / "gripdesign.toml"
    assert Settings().grasp.torque_scale == RHO and "torque_scale" not in Settings().fcgs_shaping()
    for text, want in (('"paper"', PAPER), ("25", TorqueScale("length", 25.0)), ('"rho"', RHO),
                       ("0.5", TorqueScale("length", 0.5))):
        got = parse_settings(path, f"[grasp]\ntorque_scale = {text}\n").grasp
        assert got.torque_scale == want
    paper = parse_settings(path, '[grasp]\ntorque_scale = "paper"\n').fcgs_shaping()
    assert paper["torque_scale"] == "paper"
    from gripdesign.engine.errors import GripError

    for bad in ('"Paper"', "0", "-1", "1e9", "true", '"25"', "[1]"):
        with pytest.raises(GripError, match="torque_scale") as exc:
            parse_settings(path, f"[grasp]\ntorque_scale = {bad}\n")
        assert str(path) in str(exc.value) and "\n" not in str(exc.value)


def test_bad_setting_is_one_line_and_exit_2(project, run_cli, tree_digest):
    _set_scale(project, '"meters"')
    before = tree_digest(project)
    line = error_line(run_cli("parts", "-p", project), "gripdesign.toml")
    assert "torque_scale" in line and tree_digest(project) == before


# ----------------------------------------------------------------------------- the paper's scale, stored
def test_paper_scale_stores_the_papers_q(project, part_files):
    """All C(40, 3) triplets of the box on "paper": the stored kept set and Q are the oracle's (Qhull
    on the paper's literal wrenches), and the part row says "paper"."""
    _set_scale(project, '"paper"')
    res = add_part(project, AddRequest(file=part_files["box"], contacts=N))
    assert res["torque_scale"] == "paper" and res["n_grasps"] > 100
    with Project.open(project, read_only=True) as pr:
        row = pr.part("box")
        c = pr.contacts(row["part_id"])
        mesh = pr.mesh(row["part_id"])
        tab = pr.fcgs_table(row["part_id"]).to_pydict()
    assert mesh.torque_scale == PAPER
    tris = np.array(list(itertools.combinations(range(N), 3)))
    off = scaled_reference(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S, "paper", tris)
    q_ref = np.where(off > FC_EPS * PAPER.factor(MU), off, 0.0)
    keep = q_ref > 0.1
    stored = {tuple(sorted(t)): q for t, q in zip(zip(tab["c1"], tab["c2"], tab["c3"]), tab["quality"])}
    assert set(stored) == {tuple(t) for t in tris[keep]}
    got = np.array([stored[tuple(t)] for t in tris[keep]])
    assert np.abs(got - q_ref[keep]).max() <= 1e-9 and got.min() > 0.1
    assert res["best_q"] == max(stored.values()) and abs(res["best_q"] - q_ref.max()) <= 1e-9
    assert sorted(res["best_contacts"]) == res["best_contacts"]
    assert abs(stored[tuple(res["best_contacts"])] - res["best_q"]) <= 0


def test_same_scale_reuses_another_scale_recomputes(project, part_files, run_cli):
    first = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--json")).stdout)
    again = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--json")).stdout)
    assert first["torque_scale"] == again["torque_scale"] == "rho" and again["reused"]
    _set_scale(project, "30")
    error_line(run_cli("add-part", part_files["box"], "-p", project, "-c", N), "already exists", "--replace")
    other = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--replace", "--json")).stdout)
    assert not other["reused"] and other["torque_scale"] == "30.0 mm" and other["n_grasps"] != first["n_grasps"]
    assert json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--json")).stdout)["reused"]


def test_parts_shows_scales_in_80_columns_and_solve_refuses_to_mix(project, part_files, run_cli):
    ok(run_cli("add-part", part_files["sphere"], "-p", project, "-c", N, "--name", "sphere_with_a_rather_long_name"))
    _set_scale(project, '"paper"')
    ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--count-fc"))  # the FC column too
    env = dict(os.environ, COLUMNS="80", GRIPDESIGN_PROGRESS="0")  # a fresh process: rich reads COLUMNS at start
    got = subprocess.run([sys.executable, "-m", "gripdesign.plugin.cli", "parts", "-p", str(project)], env=env,
                         capture_output=True, text=True, timeout=120)
    assert got.returncode == 0, got.stderr
    out = got.stdout
    lines = out.splitlines()
    assert all(len(ln) <= 80 for ln in lines), out
    head = next(ln for ln in lines if "name" in ln)
    for h in ("id", "name", "contacts", "FC", "kept", "best Q", "q_part", "scale"):
        assert f" {h} " in f" {head} ", (h, head)
    assert "…" not in out and " rho " in out and " paper " in out
    line = error_line(run_cli("solve", "-p", project), "torque scales", "sphere_with_a_rather_long_name", "box")
    assert "rho" in line and "paper" in line


def test_verification_rates_a_design_at_the_parts_scale(project, part_files):
    """Project.mesh carries the stored scale, and engine.verify rates with it (verified Q at "paper"
    is the paper's Q of the projected fingertips)."""
    from gripdesign.engine.verify import verify

    _set_scale(project, '"paper"')
    add_part(project, AddRequest(file=part_files["sphere"], contacts=N))
    with Project.open(project, read_only=True) as pr:
        row = pr.part("sphere")
        mesh, c, tab = pr.mesh(row["part_id"]), pr.contacts(row["part_id"]), pr.fcgs_table(row["part_id"]).to_pydict()
    feats = np.array([[tab[f][i] for f in ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2",
                                           "theta3")] for i in range(5)])
    ids = np.array([[tab["c1"][i], tab["c2"][i], tab["c3"][i]] for i in range(5)])
    v = verify(mesh, feats, c.points[ids], MU, S)
    assert np.array_equal(v.q, scaled_quality(v.points, v.normals, v.tangents, mesh.com, mesh.rho, MU, S, PAPER))
    assert np.all(v.q > 0.1)  # on the rho scale the sphere's Q stays below 0.3; the paper's is larger
    assert np.all(v.q > scaled_quality(v.points, v.normals, v.tangents, mesh.com, mesh.rho, MU, S, RHO))


# ----------------------------------------------------------------------------- parts that keep no grasp
def test_an_empty_part_reports_its_exact_best_q_and_the_way_out(project, bar_file, run_cli):
    r = ok(run_cli("add-part", bar_file, "-p", project, "-c", N, "--json"))
    res = json.loads(r.stdout)
    assert res["n_grasps"] == 0 and res["best_q"] > 0
    mesh = load_part(bar_file)
    with Project.open(project, read_only=True) as pr:
        c = pr.contacts(pr.part("bar")["part_id"])
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    tris = np.array(list(itertools.combinations(range(N), 3)))
    q = triplet_quality(cd, tris)
    assert res["best_q"] == q.max() and res["best_contacts"] == tris[int(np.argmax(q))].tolist()
    advice = " ".join(res["advice"])
    assert f"{res['best_q']:.4g}" in advice and "--q-min" in advice and 'torque_scale = "paper"' in advice
    assert res["estimate"]["torque_scale"] == "paper" and res["estimate"]["best_q"] > 0.1
    # the human summary says the same, and `parts` keeps the best Q
    text = ok(run_cli("add-part", bar_file, "-p", project, "-c", N)).stdout
    assert "note: 'bar' keeps no grasp" in text and f"{res['best_q']:.4f}" in text
    assert "contacts " + ", ".join(map(str, res["best_contacts"])) in text
    (row,) = list_parts(project)
    assert row["best_q"] == res["best_q"] and row["best_contacts"] == res["best_contacts"]
    # the suggested bound keeps grasps; solve names the empty part and its best Q
    suggested = float(advice.split("--q-min ")[1].split()[0])
    assert 0 < suggested < res["best_q"]
    low = json.loads(ok(run_cli("add-part", bar_file, "-p", project, "-c", N, "--name", "bar_low", "--q-min",
                                suggested, "--json")).stdout)
    assert low["n_grasps"] > 0 and low["q_part"] == suggested and low["best_q"] == res["best_q"]
    line = error_line(run_cli("solve", "-p", project), "'bar'", "empty FCGS", "--q-min")
    assert f"{res['best_q']:.4g}" in line


def test_q_min_is_checked_and_shapes_the_fcgs(project, part_files, run_cli, tree_digest):
    before = tree_digest(project)
    for bad in ("-0.1", "nan", "11"):
        error_line(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--q-min", bad), "--q-min")
    assert tree_digest(project) == before
    a = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--json")).stdout)
    same = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--q-min", "0.1",
                                 "--json")).stdout)
    assert same["reused"]  # the project's own q_min: the same FCGS
    low = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--q-min", "0.05",
                                "--replace", "--json")).stdout)
    assert not low["reused"] and low["q_part"] == 0.05 and low["n_grasps"] > a["n_grasps"]
    heavy = json.loads(ok(run_cli("add-part", part_files["box"], "-p", project, "-c", N, "--q-min", "0.01",
                                  "--mass", "0.5", "--replace", "--json")).stdout)
    assert heavy["q_part"] == pytest.approx(0.5 * 9.81 / 100.0)  # q_part = max(q_min, m a / F) as before


def test_a_part_with_few_grasps_gets_advice_and_many_do_not(project, part_files):
    many = add_part(project, AddRequest(file=part_files["box"], contacts=N, name="many"))
    with Project.open(project, read_only=True) as pr:
        q = np.sort(pr.fcgs_table(many["part_id"]).column("quality").to_numpy())[::-1]
    few = add_part(project, AddRequest(file=part_files["box"], contacts=N, q_min=float(q[3] + q[4]) / 2, name="few"))
    assert few["n_grasps"] == 4 and many["n_grasps"] >= 10 and few["best_q"] == many["best_q"]
    assert few["advice"] and f"keeps only {few['n_grasps']} grasp" in few["advice"][0]
    assert not many["advice"]
    rows = {r["name"]: r for r in list_parts(project)}
    assert rows["few"]["advice"] and not rows["many"]["advice"]


# ----------------------------------------------------------------------------- older catalogs
def test_a_version_2_catalog_is_read_and_upgraded(project, part_files):
    add_part(project, AddRequest(file=part_files["box"], contacts=N))
    with Project.open(project) as pr:
        for c in schema.PART_ADDED:
            pr.con.execute(f"ALTER TABLE parts DROP COLUMN {c}")
        pr.con.execute("UPDATE meta SET value = '2' WHERE key = 'schema_version'")
    (row,) = list_parts(project)
    assert row["torque_scale"] == "rho" and row["best_contacts"] is None
    with Project.open(project, read_only=True) as pr:
        assert pr.mesh(row["part_id"]).torque_scale == RHO
    add_part(project, AddRequest(file=part_files["sphere"], contacts=N))
    with Project.open(project, read_only=True) as pr:
        version = pr.con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0]
        cols = {r[0] for r in pr.con.execute("DESCRIBE parts").fetchall()}
    assert version == str(schema.SCHEMA_VERSION) and set(schema.PART_ADDED) <= cols
    rows = {r["name"]: r for r in list_parts(project)}
    assert rows["box"]["torque_scale"] == "rho" and rows["sphere"]["best_contacts"] is not None


def test_default_shaping_is_unchanged_for_rho():
    """A "rho" part's shaping digest does not mention the setting, so parts stored before it are reused."""
    from gripdesign.store.settings import settings_digest

    s = Settings()
    assert settings_digest(s.fcgs_shaping()) == settings_digest(
        {k: v for k, v in s.fcgs_shaping().items() if k != "torque_scale"})
    assert math.isfinite(s.grasp.q_min)


def test_the_milk_carton_case(project, run_cli):
    """The issue's case, as a user meets it: the shipped gable-top carton (44 x 44 x 160 mm) with the
    default settings keeps no grasp and says its best Q and the way out; --q-min 0.05 keeps grasps,
    and so does a project on the paper's torque scale."""
    from pathlib import Path

    carton = Path(__file__).resolve().parents[1] / "examples" / "milk_carton.stl"
    r = ok(run_cli("add-part", carton, "-p", project))
    assert "kept (Q > 0.1)    0" in r.stdout and "best Q            0.09" in r.stdout
    assert "--q-min 0.05" in r.stdout and 'torque_scale = "paper"' in r.stdout
    low = json.loads(ok(run_cli("add-part", carton, "-p", project, "--q-min", "0.05", "--name", "carton_low",
                                "--json")).stdout)
    assert low["n_grasps"] > 10_000 and not low["advice"] and 0.09 < low["best_q"] < 0.1
    _set_scale(project, '"paper"')
    paper = json.loads(ok(run_cli("add-part", carton, "-p", project, "--name", "carton_paper", "--json")).stdout)
    assert paper["torque_scale"] == "paper" and paper["n_grasps"] > 100_000 and paper["best_q"] > 0.4
