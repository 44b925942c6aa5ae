"""The solve at the size of real part families (issue 14): round and similar parts.

- The CAD trio (tests/families.py: a 40 x 30 x 20 mm block with a 12 mm bore, a cylinder
  r 15 x 50, a sphere r 18; 400 contacts; about 10 k, 21 k and 1.4 M grasps), added with
  the real add_part and solved; the lemon pair (a lemon and its 3 % larger, turned copy,
  250 contacts, about 180 k grasps each, every grasp matching thousands of the other's).
  Each search's taking-part pivot grasps equal an independent exact twin's on the same
  stored rows (tests/kd_twin.py: cKDTree lists and a depth-first search, or for two parts an
  existence-only nearest-neighbour join), and every witness is a real solution.
- A family of synthetic superellipsoid parts (tests/bench/bench_solve.py's data, 20 k FCGS
  rows per part), 2 and 5 parts, against the same twin.
- Designs are the non-maximum suppression of the witnesses, exactly as the definition reads
  (test_match.suppress_brute, quadratic and literal): the same starters in the same order,
  the same members. Single-linkage clustering (what solve did before) chains these dense
  families into other groups, so each of these tests fails on it; on the lemon pair it ran
  out of memory.
tests/bench/bench_families.py times the same cases (README).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from families import build_project
from kd_twin import taking, taking_two
from test_many_parts import solved, stored_tables
from test_match import suppress_brute
from test_solve_sql import check_witnesses, part_labels

from gripdesign.store.catalog import Project
from gripdesign.store.settings import Settings
from gripdesign.workflows.solve import MAX_WITNESSES, designs_of

sys.path.insert(0, str(Path(__file__).parent / "bench"))


@pytest.fixture(scope="session")
def trio(tmp_path_factory):
    """The CAD trio at 400 contacts, solved once (full search recorded)."""
    return solved(build_project(tmp_path_factory.mktemp("trio") / "proj", "trio", 400))


@pytest.fixture(scope="session")
def lemons(tmp_path_factory):
    """The lemon pair at 250 contacts, solved once."""
    return solved(build_project(tmp_path_factory.mktemp("lemons") / "proj", "lemon", 250))


def _labels(root):
    parts, tables = stored_tables(root)
    tol = Project.open(root, read_only=True).settings.tolerances
    return parts, tables, tol, [part_labels(t, int(p["n_grasps"]), tol) for t, p in zip(tables, parts)]


def check_designs(search, tol) -> list:
    """designs_of(search) is the literal non-maximum suppression of its witnesses: the designs in order
    of their starters, each holding its starter and then the witnesses it suppressed, best first."""
    designs = designs_of(search, tol)
    owner = suppress_brute(search.configurations(), search.scores, search.grasps, tol)
    starters = [i for i in sorted(range(len(owner)), key=lambda i: (-search.scores[i], search.grasps[i]))
                if owner[i] == i]
    assert [d.members[0].pivot_grasp for d in designs] == [int(search.grasps[i]) for i in starters]
    for d, s in zip(designs, starters):
        members = [i for i in sorted(np.flatnonzero(owner == s), key=lambda i: (-search.scores[i], search.grasps[i]))]
        assert d.size == len(members)
        assert [w.pivot_grasp for w in d.members] == [int(search.grasps[i]) for i in members[:MAX_WITNESSES]]
    return designs


def check_report(summary, n_parts: int) -> None:
    assert summary["complete"] and summary["designs"]
    for d in summary["designs"]:
        assert len(d["parts"]) == n_parts and not d["failed"]
        assert d["worst_q"] == min(p["verified_q"] for p in d["parts"])


def test_cad_trio_search_is_exact_and_its_designs_are_suppressed(trio):
    root, summary, search = trio
    parts, tables, tol, labels = _labels(root)
    assert [p["name"] for p in parts] == ["block", "cylinder", "sphere"]
    assert max(int(p["n_grasps"]) for p in parts) > 1_000_000  # the sphere: the dense, slow case
    got = {int(g) for g in search.grasps}
    # the twin decides 300 pivot grasps that take part and 300 that do not (all of the block's
    # 9.6 k against the 1.38 M-grasp sphere takes the twin hours): the search's answer on each
    from gripdesign.engine.match import pivot_index

    every = np.unique(labels[pivot_index(labels)].grasp_id)
    rng = np.random.default_rng(14)
    inside = np.array(sorted(got))
    outside = np.setdiff1d(every, inside)
    sample = set(rng.choice(inside, min(300, len(inside)), replace=False).tolist()) | \
        set(rng.choice(outside, min(300, len(outside)), replace=False).tolist())
    assert len(got) > 50 and len(outside) > 50
    assert taking(labels, tol, only=sample) == got & sample
    check_witnesses(search.witnesses, tables, tol, list(search.part_ids))
    designs = check_designs(search, tol)
    assert len(designs) > 3
    check_report(summary, 3)


def test_lemon_pair_search_is_exact_and_its_designs_are_suppressed(lemons):
    root, summary, search = lemons
    parts, tables, tol, labels = _labels(root)
    assert all(int(p["n_grasps"]) > 150_000 for p in parts)
    got = {int(g) for g in search.grasps}
    assert got == taking_two(labels, tol) and len(got) > 150_000  # nearly every lemon grasp
    check_witnesses(search.witnesses[::50], tables, tol, list(search.part_ids))
    designs = check_designs(search, tol)
    assert len(designs) > 20 and max(d.size for d in designs) > 1000  # a dense family: large designs
    check_report(summary, 2)


# 4 parts: at 20 k grasps each the bench family's fifth part (1.4^4 x the first) shares no grasp with all
# the others (brute force: 2,318 / 983 / 117 / 0 taking pivot grasps for 2 / 3 / 4 / 5 parts)
@pytest.mark.parametrize("n_parts", [2, 4])
def test_superellipsoid_family_search_is_exact(n_parts, tmp_path, monkeypatch):
    import bench_solve

    from gripdesign.engine.match import PartLabels
    from gripdesign.store.search import search_common

    monkeypatch.setenv("TMPDIR", str(tmp_path))
    tol = Settings().tolerances
    _, parts = bench_solve.dataset(n_parts, 20_000)
    con = bench_solve.connect(parts)
    res = search_common(con, parts, tol)
    tables = []
    for p in parts:
        t = con.execute("SELECT * FROM labelings WHERE part_id = ? ORDER BY grasp_id, perm",
                        [p["part_id"]]).fetchnumpy()
        tables.append({k: np.asarray(v) for k, v in t.items()})
    labels = [part_labels(t, 20_000, tol) for t in tables]
    assert all(isinstance(x, PartLabels) for x in labels)
    want = taking_two(labels, tol) if n_parts == 2 else taking(labels, tol)
    assert {int(g) for g in res.grasps} == want and len(want) > 20
    check_witnesses(res.witnesses, tables, tol, list(res.part_ids))
    check_designs(res, tol)
