"""Many parts (issue 8): a 50-part project solves correctly; the search spills to disk; a
running solve does not hold the catalog.

- 50 real parts (a family of boxes, each axis scaled by up to +-3 %, turned and moved;
  trimesh, written as STL) are added with the real add_part at CONTACTS contacts, then
  solved. The search's taking-part pivot grasps must be exactly those of a brute force
  on the same stored rows (brute_force_fc: a depth-first search with forward checking;
  engine.match.brute_force, which also proves each witness optimal, took 227 s on 4 of
  these parts and does not finish on 50), each witness a real solution
  (tests/test_solve_sql.py's check); the stored report must agree with itself (complete
  designs verified on all 50 parts, or else a cover of partial designs).
- The same family at 400 contacts per part (issue 8's size: ~16 k grasps, ~35 k labelings
  per part; the add-parts take ~2.5 minutes, the solve ~2): every witness is checked row by
  row (check_witnesses, vectorised), which proves its pivot grasp takes part; a pivot grasp
  without one would go to the brute force (on this family every pivot grasp takes part).
  tests/bench/bench_many_parts.py times the solve against the number of parts.
- Spilling: DuckDB only reads in the search (each part's labelings, sorted); under a memory
  limit below a part's size the sort writes temp files to the search folder (watched by a
  thread) and the search gets the same witnesses.
- The search runs on its own connection: an add-part commits while a solve is paused
  in its search (a pause point injected by tests/bad_inputs/paused_cli.py), without waiting.
"""
from __future__ import annotations

import contextlib
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import trimesh
from bad_inputs import procs
from bad_inputs.make_corpus import cube_files
from scipy.spatial.transform import Rotation
from test_solve_sql import SPREAD, TOL, centres_of, check_witnesses, part_labels, random_part

from gripdesign.engine.match import hull_add, normalize_theta, pivot_index
from gripdesign.store import search as search_mod
from gripdesign.workflows import solve as solve_mod
from gripdesign.store.catalog import Project
from gripdesign.workflows.parts import AddRequest, add_part
from gripdesign.workflows.solve import SolveRequest, solve
from gripdesign.store.search import search_common, search_connection

N_PARTS = 50
CONTACTS = 120  # per part in the brute-force test (C(120, 3) = 280,840 triplets)
CONTACTS_FULL = 400  # per part in the full-size test (issue 8), C(400, 3) = 10,586,800 triplets
BOX_MM = (40.0, 30.0, 20.0)


def family_mesh(k: int, spread: float = 0.03) -> trimesh.Trimesh:
    """Part k of the family: the BOX_MM box, each axis scaled by 1 +- spread (seeded), turned
    by a random rotation and moved by up to 50 mm."""
    rng = np.random.default_rng(1000 + k)
    tm = trimesh.creation.box(tuple(np.array(BOX_MM) * (1.0 + spread * rng.uniform(-1.0, 1.0, 3))))
    m = np.eye(4)
    m[:3, :3] = Rotation.random(random_state=k).as_matrix()
    m[:3, 3] = rng.uniform(-50.0, 50.0, 3)
    tm.apply_transform(m)
    return tm


def build_family(root, n_parts: int, contacts: int, progress=None):
    """A project at ``root`` holding parts p00.. of the family, added with add_part; returns its path."""
    pr = Project.init(root)
    pr.close()
    for k in range(n_parts):
        f = root.parent / f"p{k:02d}.stl"
        family_mesh(k).export(str(f))
        add_part(pr.path, AddRequest(file=f, name=f"p{k:02d}", contacts=contacts))
        if progress:
            progress(k + 1, n_parts)
    return pr.path


def stored_tables(project) -> tuple[list[dict], list[dict]]:
    """The parts rows and each part's stored labelings (columns of view labelings)."""
    with Project.open(project, read_only=True) as pr:
        parts = pr.parts()
        tables = []
        for p in parts:
            t = pr.con.execute("SELECT * FROM labelings WHERE part_id = ? ORDER BY grasp_id, perm",
                               [p["part_id"]]).fetchnumpy()
            tables.append({k: np.asarray(v) for k, v in t.items()})
    return parts, tables


def brute_force_fc(parts, tol, only=None) -> set[int]:
    """The pivot grasps taking part in a solution (``parts``: PartLabels; the pivot as in
    engine.match.brute_force): for each pivot labeling, a depth-first search for one solution
    with forward checking. After each choice every other part keeps only its rows that still
    fit the hull; a branch where one has none is abandoned (no solution lies below it); the
    part with the fewest rows left goes next. Exhaustive otherwise, with no grid and no SQL.
    ``only``: the pivot grasp ids to decide (default all).
    """
    pi = pivot_index(parts)
    seq = [parts[pi]] + [p for i, p in enumerate(parts) if i != pi]
    pivot = normalize_theta(seq[0].features)
    rows = normalize_theta(np.concatenate([p.features for p in seq[1:]]))  # every other part's rows
    part = np.repeat(np.arange(1, len(seq)), [len(p.features) for p in seq[1:]])
    out: set[int] = set()
    for row in range(len(seq[0].grasp_id)):
        g = int(seq[0].grasp_id[row])
        left = np.ones(len(seq), bool)
        left[0] = False
        if only is not None and g not in only:
            continue
        if g not in out and _exists_fc(rows, part, np.arange(len(rows)), pivot[row:row + 1], left, tol):
            out.add(g)
    return out


def _exists_fc(rows, part, idx, hull, left, tol) -> bool:
    """Whether one row of each part still ``left`` can join ``hull`` (lo = hi for a point) so
    that it stays a solution box; ``idx``: the rows of those parts that may (a superset)."""
    lo, hi = hull if isinstance(hull, tuple) else (hull, hull)
    _, _, ok = hull_add(np.repeat(lo, len(idx), 0), np.repeat(hi, len(idx), 0), rows[idx], tol)
    idx = idx[ok]
    counts = np.bincount(part[idx], minlength=len(left))
    if not left.any():
        return True
    if (counts[left] == 0).any():
        return False
    head = min(np.flatnonzero(left), key=lambda k: (counts[k], k))
    mine, rest = idx[part[idx] == head], idx[part[idx] != head]
    left = left.copy()
    left[head] = False
    for r in mine:
        lo2, hi2, _ = hull_add(lo, hi, rows[r:r + 1], tol)
        if _exists_fc(rows, part, rest, (lo2, hi2), left, tol):
            return True
    return False


def solved(root):
    """Solve the project at ``root``: (root, the solve's summary, its full search's SearchResult)."""
    searches = []

    def recording(*args, **kw):
        res = search_common(*args, **kw)
        searches.append(res)
        return res

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(solve_mod, "search_common", recording)
        summary = solve(root, SolveRequest())
    return root, summary, searches[0]


@pytest.fixture(scope="module")
def many(tmp_path_factory):
    """The 50-part project, solved once; the full search of that solve is recorded."""
    return solved(build_family(tmp_path_factory.mktemp("many") / "proj", N_PARTS, CONTACTS))


def test_fifty_parts_search_matches_brute_force(many):
    root, _, search = many
    parts, tables = stored_tables(root)
    assert len(parts) == N_PARTS and all(p["n_contacts"] == CONTACTS and p["n_grasps"] > 0 for p in parts)
    tol = Project.open(root, read_only=True).settings.tolerances
    brute = brute_force_fc([part_labels(t, int(p["n_grasps"]), tol) for t, p in zip(tables, parts)], tol)
    got = sorted(w.pivot_grasp for w in search.witnesses)
    assert got == sorted(brute) and len(got) > 0
    assert sorted(search.part_ids) == [p["part_id"] for p in parts]
    for w in search.witnesses:
        assert sorted(w.rows) == sorted(search.part_ids)
    check_witnesses(search.witnesses, tables, tol, list(search.part_ids))


def test_fifty_parts_report_is_consistent(many):
    root, summary, search = many
    assert summary["parts"] == [f"p{k:02d}" for k in range(N_PARTS)]
    assert summary["n_taking"] == len(search.witnesses)
    names = set(summary["parts"])
    with Project.open(root, read_only=True) as pr:
        rows = pr.con.execute("SELECT design_id, part, covered, verified_q, q_part FROM design_parts").fetchall()
        complete = dict(pr.con.execute("SELECT design_id, complete FROM designs").fetchall())
    by_design: dict[int, list] = {}
    for d, part, covered, vq, bound in rows:
        by_design.setdefault(d, []).append((part, covered, vq, bound))
        assert covered == (vq > bound)  # covered iff the verified Q exceeds the part's bound
    for d, flag in complete.items():
        covered = {p for p, c, _, _ in by_design[d] if c}
        assert flag == (covered == names)
    if summary["complete"]:
        assert summary["designs"] and summary["cover"] == [summary["designs"][0]["id"]]
        for d in summary["designs"]:
            assert len(d["parts"]) == N_PARTS
            assert d["worst_q"] == pytest.approx(min(vq for _, _, vq, _ in by_design[d["id"]]), abs=1e-12)
    else:  # the cover's partial designs together cover every part
        covered = {p for d in summary["cover"] for p, c, _, _ in by_design[d] if c}
        assert covered == names
    assert not (root / search_mod.TMP_DIR).exists()  # the spill folder is gone


@pytest.fixture(scope="module")
def many_full(tmp_path_factory):
    """The 50-part project at 400 contacts per part, solved once (full search recorded)."""
    return solved(build_family(tmp_path_factory.mktemp("many400") / "proj", N_PARTS, CONTACTS_FULL))


def test_fifty_parts_of_400_contacts_solve_exactly(many_full):
    """Issue 8: 50 parts of 400 contacts. Every pivot grasp with a witness takes part (the
    witness, checked row by row, proves it); any other one must have no solution (the
    brute-force depth-first search on the stored rows decides those). On this family of
    near-identical boxes every pivot grasp takes part, and complete designs are verified."""
    root, summary, search = many_full
    parts, tables = stored_tables(root)
    assert len(parts) == N_PARTS and all(p["n_contacts"] == CONTACTS_FULL for p in parts)
    assert sum(int(p["n_grasps"]) for p in parts) > 500_000  # a real load: ~16 k grasps per part
    tol = Project.open(root, read_only=True).settings.tolerances
    check_witnesses(search.witnesses, tables, tol, list(search.part_ids))
    pivot_table = next(t for t in tables if int(t["part_id"][0]) == search.pivot)
    taking = {w.pivot_grasp for w in search.witnesses}
    missing = {int(g) for g in np.unique(pivot_table["grasp_id"])} - taking
    if missing:
        labels = [part_labels(t, int(p["n_grasps"]), tol) for t, p in zip(tables, parts)]
        assert brute_force_fc(labels, tol, only=missing) == set()
    assert len(taking) == int(next(p for p in parts if p["part_id"] == search.pivot)["n_grasps"])
    assert summary["complete"] and summary["n_taking"] == len(taking)
    assert summary["cover"] == [summary["designs"][0]["id"]]
    for d in summary["designs"]:
        assert len(d["parts"]) == N_PARTS and not d["failed"] and d["worst_q"] > 0.1


# ----------------------------------------------------------------------------- spilling
def _spill_case(tmp_path, n: int = 300_000):
    rng = np.random.default_rng(3)
    centres = centres_of(rng, 40)
    files, tables = [], []
    for pid in (1, 2):
        t = random_part(rng, pid, n, centres, SPREAD)
        tables.append(t)
        files.append(str(tmp_path / f"p{pid}.parquet"))
        pq.write_table(pa.table(t), files[-1])
    parts = [{"part_id": pid, "n_grasps": n} for pid in (1, 2)]
    return f"SELECT * FROM read_parquet({files})", parts, tables


def _search(tmp_path, view, parts, limit, monkeypatch):
    """The search under DuckDB memory ``limit``; returns it and the most bytes seen in its spill folder
    (a thread watches the folder: DuckDB removes a sort's temp files when the sort ends)."""
    import threading

    monkeypatch.setenv(search_mod.MEMORY_ENV, limit)
    spilled, stop = [0], threading.Event()
    with search_connection(tmp_path, view) as con:
        folder = Path(con.execute("SELECT current_setting('temp_directory')").fetchone()[0])
        assert folder.is_relative_to(tmp_path / search_mod.TMP_DIR)

        def watch():
            while not stop.is_set():
                with contextlib.suppress(OSError):
                    spilled[0] = max(spilled[0], sum(f.stat().st_size for f in folder.rglob("*") if f.is_file()))
                time.sleep(0.005)

        watcher = threading.Thread(target=watch)
        watcher.start()
        try:
            res = search_common(con, parts, TOL)
        finally:
            stop.set()
            watcher.join()
    assert not (tmp_path / search_mod.TMP_DIR).exists()
    return res, spilled[0]


def test_search_spills_to_disk_and_gets_the_same_result(tmp_path, monkeypatch):
    """DuckDB only reads in the search: each part's labelings, sorted. Under a memory limit below a
    part's size that sort spills to the search folder, and the search finds the same witnesses."""
    view, parts, tables = _spill_case(tmp_path)
    free, spilled_free = _search(tmp_path, view, parts, "4GB", monkeypatch)
    tight, spilled = _search(tmp_path, view, parts, "80MB", monkeypatch)  # spills; under ~60MB DuckDB fails instead
    assert spilled_free == 0 and spilled > 0  # the tight limit really made it write temp files
    assert len(free.witnesses) > 10_000
    key = [(w.pivot_grasp, w.score, {p: (r.grasp_id, r.perm) for p, r in w.rows.items()}) for w in free.witnesses]
    assert key == [(w.pivot_grasp, w.score, {p: (r.grasp_id, r.perm) for p, r in w.rows.items()})
                   for w in tight.witnesses]
    some = tight.witnesses[::997]
    check_witnesses(some, tables, TOL, sorted(some[0].rows, key=lambda p: (p != tight.pivot, p)))  # at once


def test_bad_memory_limit_is_a_one_line_error(tmp_path, monkeypatch):
    from gripdesign.engine.errors import GripError

    monkeypatch.setenv(search_mod.MEMORY_ENV, "lots")
    with pytest.raises(GripError, match="GRIPDESIGN_SOLVE_MEMORY='lots' is not a DuckDB memory limit"):
        with search_connection(tmp_path, "SELECT 1 AS x"):
            pass
    assert not (tmp_path / search_mod.TMP_DIR).exists()


# ----------------------------------------------------------------------------- the catalog is free
def test_add_part_commits_while_a_solve_searches(tmp_path):
    files = cube_files(tmp_path, (("cube", 1.0, 1.0), ("brick", 1.7, 0.5), ("big", 1.5, 1.0)))
    pr = Project.init(tmp_path / "proj")
    pr.close()
    for name in ("cube", "brick"):  # in-process
        add_part(pr.path, AddRequest(file=files[name], contacts=40))
    paused, resume = tmp_path / "paused", tmp_path / "resume"
    solver = procs.start("solve", "-p", pr.path, "--json", TEST_PAUSE="search",
                         TEST_PAUSE_FILE=paused, TEST_RESUME_FILE=resume)
    procs.wait_for(paused, solver)
    # the solve is inside its search: a writer needing the catalog gets it at once (a 2 s wait would fail)
    r = procs.run("add-part", files["big"], "-p", pr.path, "--contacts", 40, GRIPDESIGN_LOCK_WAIT="2")
    assert r.returncode == 0 and "waiting for" not in r.stderr, r.stderr
    resume.write_text("go")
    rc, out, err = procs.finish(solver)
    assert rc == 0 and "Traceback" not in err, err
    with Project.open(pr.path, read_only=True) as p2:
        assert [p["name"] for p in p2.parts()] == ["cube", "brick", "big"]
        assert p2.con.execute("SELECT parts FROM solves").fetchone()[0] == ["cube", "brick"]
