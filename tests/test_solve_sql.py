"""The common-design search (store/search.py, engine/solutions.py) against its brute-force twin
(engine/match.py).

Synthetic FCGS labelings are written straight into DuckDB tables with the
public columns of view ``labelings`` (docs/internals.md), so the search is
tested on its own: seam (theta near +-pi), near-tie labelings, boundary cases
exactly at 2 eps / just inside / just outside, planted common configurations,
greedy traps that only the exhaustive stage gets out of, and (with the greedy
stage off) the exhaustive stage alone.
"""
from __future__ import annotations

import math

import duckdb
import numpy as np
import pyarrow as pa
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from gripdesign.engine.match import PartLabels, brute_force, hull_add, normalize_theta
from gripdesign.store.settings import Tolerances
from gripdesign.store.search import choose_pivot, search_common

FEAT = ["gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3"]
# dyadic tolerances: sums and differences of the boundary cases below are exact
TOL = Tolerances(eps_d=0.04, eps_gamma=2.0 ** -4, eps_phi=2.0 ** -2, eps_theta=2.0 ** -2)
MARGIN = 0.10


def labelings_table(part_id: int, feats: np.ndarray, q: np.ndarray, grasp_id=None, perm=None,
                    lens=None) -> dict:
    """Columns of view ``labelings`` for rows ``feats (r, 9)``; lens (r, 3) = len12, len23, len31."""
    r = len(feats)
    grasp_id = np.arange(r) if grasp_id is None else np.asarray(grasp_id)
    perm = np.zeros(r, np.int64) if perm is None else np.asarray(perm)
    lens = np.tile([3.0, 2.0, 1.0], (r, 1)) if lens is None else np.asarray(lens)
    cols = {"part_id": np.full(r, part_id, np.int32), "grasp_id": grasp_id.astype(np.int64),
            "perm": perm.astype(np.int8), "c1": (grasp_id * 3) % 997, "c2": (grasp_id * 3 + 1) % 997,
            "c3": (grasp_id * 3 + 2) % 997, "quality": np.asarray(q, np.float64)}
    cols.update({name: feats[:, i] for i, name in enumerate(FEAT)})
    cols.update({"len12": lens[:, 0], "len23": lens[:, 1], "len31": lens[:, 2]})
    return cols


def make_con(tables: list[dict]) -> tuple[duckdb.DuckDBPyConnection, list[dict]]:
    """A DuckDB connection holding table ``labelings`` of ``tables`` and the parts rows."""
    con = duckdb.connect()
    con.execute("SET threads = 2")
    merged = {k: np.concatenate([t[k] for t in tables]) for k in tables[0]}
    con.register("lab_src", pa.table(merged))
    con.execute("CREATE TABLE labelings AS SELECT * FROM lab_src")
    con.unregister("lab_src")
    parts = []
    for t in tables:
        pid = int(t["part_id"][0])
        parts.append({"part_id": pid, "n_grasps": int(len(np.unique(t["grasp_id"])))})
    return con, parts


def part_labels(table: dict, n_grasps: int, tol) -> PartLabels:
    """The brute force's view of a table: admissible rows (same test as the SQL)."""
    l12, l23, l31 = table["len12"], table["len23"], table["len31"]
    ok = (table["perm"] == 0) | ((l12 * (1 + tol.eps_d) >= l23) & (l23 * (1 + tol.eps_d) >= l31))
    order = np.lexsort((table["perm"][ok], table["grasp_id"][ok]))
    feats = np.stack([table[n] for n in FEAT], axis=1)[ok][order]
    return PartLabels(int(table["part_id"][0]), n_grasps, table["grasp_id"][ok][order],
                      table["perm"][ok][order].astype(np.int64), table["quality"][ok][order], feats)


def random_part(rng, part_id: int, n: int, centres: np.ndarray, spread: np.ndarray) -> dict:
    """Grasps scattered around shared centres, ~1/3 of them with a second labeling."""
    k = rng.integers(0, len(centres), n)
    f = centres[k] + rng.normal(0.0, 1.0, (n, 9)) * spread
    f[:, 2] = centres[k, 2] * np.exp(rng.normal(0.0, 1.0, n) * spread[2])
    f[:, 6:] = np.mod(f[:, 6:] + math.pi, 2 * math.pi) - math.pi
    q = np.round(rng.uniform(0.1, 0.6, n), 3)  # rounded: many ties in stored Q
    gid, perm, lens = np.arange(n), np.zeros(n, np.int64), np.tile([3.0, 2.0, 1.0], (n, 1))
    extra = rng.random(n) < 0.35
    e = np.flatnonzero(extra)
    f2 = f[e] + rng.normal(0.0, 1.0, (len(e), 9)) * spread
    f2[:, 2] = f[e, 2]
    f2[:, 6:] = np.mod(f2[:, 6:] + math.pi, 2 * math.pi) - math.pi
    ratio = rng.choice([1.0 + TOL.eps_d * 0.5, 1.0 + TOL.eps_d, 1.0 + TOL.eps_d * 1.5], len(e))
    lens2 = np.stack([np.full(len(e), 3.0), 3.0 * ratio, np.full(len(e), 1.0)], axis=1)
    feats = np.concatenate([f, f2])
    return labelings_table(part_id, feats, np.concatenate([q, q[e]]), np.concatenate([gid, e]),
                           np.concatenate([perm, np.ones(len(e), np.int64)]), np.concatenate([lens, lens2]))


def centres_of(rng, k: int) -> np.ndarray:
    c = np.empty((k, 9))
    c[:, 0] = rng.uniform(0.9, 1.3, k)
    c[:, 1] = rng.uniform(0.6, 0.9, k)
    c[:, 2] = rng.uniform(20.0, 60.0, k)
    c[:, 3:6] = rng.uniform(1.2, 1.9, (k, 3))
    c[:, 6:] = rng.uniform(-math.pi, math.pi, (k, 3))
    c[: max(1, k // 3), 6] = math.pi - 0.01  # seam cases
    return c


SPREAD = np.array([TOL.eps_gamma, TOL.eps_gamma, 0.04, TOL.eps_phi, TOL.eps_phi, TOL.eps_phi,
                   TOL.eps_theta, TOL.eps_theta, TOL.eps_theta]) * 1.2


def solve_both(tables: list[dict], tol=TOL, greedy: bool = True):
    con, parts = make_con(tables)
    res = search_common(con, parts, tol, greedy=greedy)
    counts = {p["part_id"]: p["n_grasps"] for p in parts}
    brute = brute_force([part_labels(t, counts[int(t["part_id"][0])], tol) for t in tables], tol)
    return res, brute


def check_witness(w, tables: list[dict], tol, pivot: int) -> None:
    """The witness is a real solution: its chosen labelings exist and their hull fits."""
    check_witnesses([w], tables, tol, sorted(w.rows, key=lambda p: (p != pivot, p)))


def check_witnesses(witnesses, tables: list[dict], tol, order: list[int]) -> None:
    """Every witness is a real solution, checked for many witnesses at once (vectorised): every
    chosen labeling is a stored row (features bit for bit, contacts, Q), the hull of one
    labeling per part fits (engine.match.hull_add, the parts in ``order``, the pivot first),
    the score is the worst stored Q and the pivot's row is the pivot grasp."""
    by_part = {int(t["part_id"][0]): t for t in tables}
    lo = hi = None
    worst = np.full(len(witnesses), np.inf)
    for pid in order:
        t = by_part[pid]
        index = {(int(g), int(p)): i for i, (g, p) in enumerate(zip(t["grasp_id"], t["perm"]))}
        assert len(index) == len(t["grasp_id"])  # (grasp_id, perm) names one stored row
        rows = [w.rows[pid] for w in witnesses]
        idx = np.array([index[(r.grasp_id, r.perm)] for r in rows])
        got = np.stack([r.features for r in rows])
        np.testing.assert_array_equal(normalize_theta(np.stack([t[n] for n in FEAT], axis=1)[idx]), got)
        np.testing.assert_array_equal(np.stack([t["c1"][idx], t["c2"][idx], t["c3"][idx]], axis=1),
                                      np.array([r.contacts for r in rows]))
        q = np.array([r.q for r in rows])
        np.testing.assert_array_equal(t["quality"][idx], q)
        worst = np.minimum(worst, q)
        if lo is None:
            lo, hi = got, got
            assert [r.grasp_id for r in rows] == [w.pivot_grasp for w in witnesses]
        else:
            lo, hi, ok = hull_add(lo, hi, got, tol)
            assert ok.all()
    np.testing.assert_array_equal(worst, [w.score for w in witnesses])


@pytest.mark.parametrize("greedy", [True, False], ids=["greedy", "exhaustive"])
@pytest.mark.parametrize("seed, n_parts, k", [(0, 2, 6), (1, 3, 4), (2, 3, 8), (3, 4, 3), (4, 5, 2)])
def test_search_matches_brute_force(seed, n_parts, k, greedy):
    rng = np.random.default_rng(seed)
    centres = centres_of(rng, k)
    sizes = rng.integers(40, 90, n_parts)
    tables = [random_part(rng, pid + 1, int(n), centres, SPREAD) for pid, n in enumerate(sizes)]
    res, brute = solve_both(tables, greedy=greedy)
    got = sorted(w.pivot_grasp for w in res.witnesses)
    assert got == sorted(brute), (len(got), len(brute))
    assert len(got) > 0
    for w in res.witnesses:
        check_witness(w, tables, TOL, res.pivot)
        assert w.score <= brute[w.pivot_grasp].score


def trap_tables() -> list[dict]:
    """Greedy traps: per case, part 2's best-Q partner of the pivot grasp leads to a dead end
    on part 3 and only a lower-Q partner completes the solution (in gamma1, d or theta1)."""
    p1, p2, p3, q2, g2 = [], [], [], [], []
    for case, dim in enumerate((0, 2, 6, 8)):
        base = np.array([1.0, 0.75, 32.0 * 2 ** case, 1.5, 1.5, 1.5, 0.5, -0.5, 3.0])  # cases apart
        e = {0: TOL.eps_gamma, 2: math.log1p(TOL.eps_d), 6: TOL.eps_theta, 8: TOL.eps_theta}[dim]
        pts = []
        for off in (1.5, -0.5, -1.5):  # the trap, the way out, part 3's only grasp
            v = base.copy()
            v[dim] = base[dim] * math.exp(off * e) if dim == 2 else base[dim] + off * e
            pts.append(v)
        p1.append(base)
        p2 += pts[:2]
        p3.append(pts[2])
        q2 += [0.5, 0.2]
        g2 += [2 * case, 2 * case + 1]
    feats = [np.stack(p) for p in (p1, p2, p3)]
    for f in feats:
        f[:, 6:] = np.mod(f[:, 6:] + math.pi, 2 * math.pi) - math.pi
    # part 3 repeats each grasp in three admissible labelings so that the search joins
    # part 2 first (it orders the parts by their row count after the reduction)
    lens3 = np.tile([[3.0, 3.0, 3.0]], (12, 1))
    part3 = labelings_table(3, np.repeat(feats[2], 3, axis=0), np.full(12, 0.3),
                            grasp_id=np.repeat(np.arange(4), 3), perm=np.tile([0, 1, 2], 4), lens=lens3)
    return [labelings_table(1, feats[0], np.full(4, 0.3)), labelings_table(2, feats[1], q2, grasp_id=g2),
            part3]


def test_greedy_traps_are_left_to_the_exhaustive_stage():
    """Part 2's best-Q partner of each pivot grasp is a dead end on part 3; only the lower-Q
    one completes a solution. However the greedy chain goes, the search finds every one."""
    tables = trap_tables()
    for greedy in (True, False):
        res, brute = solve_both(tables, greedy=greedy)
        assert sorted(brute) == [0, 1, 2, 3]
        assert sorted(w.pivot_grasp for w in res.witnesses) == sorted(brute)
        for w in res.witnesses:
            assert w.rows[2].q == 0.2  # the way out
            check_witness(w, tables, TOL, res.pivot)
        stages = {r[0]: r for r in res.stats.rounds}
        assert sum(r[2] for r in res.stats.rounds) == 4  # every pivot grasp decided once
        assert ("greedy" in stages) == greedy


def test_exhaustive_stage_finds_the_way_out_past_the_trap():
    """With the greedy stage off, the exhaustive stage decides every pivot grasp: with three parts
    by one paired query of parts 2 and 3 per pivot row (nothing listed), with a fourth part (a copy
    of part 3) by listing part 2 in descending Q: the trap (Q 0.5) dies at the forward check, the
    way out (Q 0.2) completes."""
    tables = trap_tables()
    res, _ = solve_both(tables, greedy=False)
    assert res.stats.rounds[-1][0] == "exhaustive" and res.stats.rounds[-1][2] == 4
    assert res.stats.max_candidates == 0
    four = tables + [{**tables[2], "part_id": np.full(12, 4, np.int32)}]
    res, brute = solve_both(four, greedy=False)
    assert sorted(brute) == [0, 1, 2, 3] and sorted(w.pivot_grasp for w in res.witnesses) == [0, 1, 2, 3]
    assert res.stats.max_candidates >= 2  # both of part 2's candidates were listed for some state
    for w in res.witnesses:
        assert w.rows[2].q == 0.2
        check_witness(w, four, TOL, res.pivot)


def test_random_parts_agree_greedy_or_not():
    rng = np.random.default_rng(7)
    centres = centres_of(rng, 2)
    tables = [random_part(rng, pid + 1, 80, centres, SPREAD * 0.7) for pid in range(4)]
    with_greedy, brute = solve_both(tables)
    without, _ = solve_both(tables, greedy=False)
    assert sorted(w.pivot_grasp for w in with_greedy.witnesses) == sorted(brute)
    assert sorted(w.pivot_grasp for w in without.witnesses) == sorted(brute)
    for w in with_greedy.witnesses + without.witnesses:
        assert w.score <= brute[w.pivot_grasp].score


def _pair(base: np.ndarray, shift: np.ndarray):
    return np.stack([base, base + shift])


def boundary_tables(delta: float) -> list[dict]:
    """Part 1 (the pivot): one grasp per case; part 2: its partner moved by 2 eps + delta."""
    base = np.array([1.0, 0.75, 32.0, 1.5, 1.5, 1.5, 0.5, -0.5, 0.0])
    cases = []
    for dim in range(9):
        other = base.copy()
        if dim in (0, 1):
            other[dim] += 2 * TOL.eps_gamma + delta
        elif dim == 2:
            other[dim] = base[2] * (1 + TOL.eps_d) ** 2 * (1 + delta)
        elif dim in (3, 4, 5):
            other[dim] += 2 * TOL.eps_phi + delta
        else:
            other[dim] += 2 * TOL.eps_theta + delta
        cases.append((base, other))
    seam = base.copy()
    seam[6] = math.pi - TOL.eps_theta
    seam_other = seam.copy()
    seam_other[6] = -math.pi + TOL.eps_theta + delta  # arc across +-pi of length 2 eps + delta
    cases.append((seam, seam_other))
    p1 = np.stack([c[0] for c in cases])
    p2 = np.stack([c[1] for c in cases])
    p2[:, 6:] = np.where(p2[:, 6:] > math.pi, p2[:, 6:] - 2 * math.pi, p2[:, 6:])
    q = np.full(len(cases), 0.3)
    # part 2 gets grasp ids offset so a wrong pairing would show
    return [labelings_table(1, p1, q), labelings_table(2, p2, q, grasp_id=np.arange(len(cases)) + 100)]


@pytest.mark.parametrize("delta, expect_all", [(0.0, True), (-1e-9, True), (1e-9, False), (1e-6, False)])
def test_boundary_cases(delta, expect_all):
    tables = boundary_tables(delta)
    res, brute = solve_both(tables)
    got = sorted(w.pivot_grasp for w in res.witnesses)
    assert got == sorted(brute)
    n = len(tables[0]["grasp_id"])
    if expect_all:
        assert got == list(range(n))
    else:
        # at delta > 0 only the ulp-exact boundary on theta across the seam may differ; all others fail
        assert got == []


def one_case(tables: list[dict], case: int) -> list[dict]:
    """boundary_tables restricted to one case (one pivot grasp and its only partner)."""
    return [{k: v[case:case + 1] for k, v in t.items()} for t in tables]


@pytest.mark.parametrize("greedy", [True, False])
def test_exactly_at_eps_is_inside_for_dyadic_values(greedy):
    """gamma 1.0 and 1.125 with eps_gamma = 1/16: max - min == 2 eps exactly, a solution."""
    tables = one_case(boundary_tables(0.0), 0)
    res, _ = solve_both(tables, greedy=greedy)
    w = {w.pivot_grasp: w for w in res.witnesses}[0]
    assert w.rows[2].features[0] - w.rows[1].features[0] == 2 * TOL.eps_gamma
    assert w.configuration[0] == 1.0625


@pytest.mark.parametrize("greedy", [True, False])
def test_seam_configuration_wraps(greedy):
    tables = one_case(boundary_tables(0.0), 9)
    res, _ = solve_both(tables, greedy=greedy)
    w = {w.pivot_grasp: w for w in res.witnesses}[9]
    # values pi - eps and -pi + eps: the arc's midpoint is pi (or -pi), never 0
    assert abs(abs(w.configuration[6]) - math.pi) < 1e-12


def test_near_tie_labelings_match_on_every_part():
    """Two parts label one near-isosceles triangle differently: only the second labeling matches."""
    f_a = np.array([[1.0, 0.8, 30.0, 1.5, 1.6, 1.7, 0.1, 0.2, 0.3],
                    [0.8, 1.0, 30.0, 1.6, 1.5, 1.7, 0.2, 0.1, 0.3]])
    f_b = f_a[[1]].copy()
    lens_a = np.array([[30.0, 29.5, 20.0], [30.0, 30.2, 20.0]])  # second: len23 1.0067 x len12
    a = labelings_table(1, f_a, [0.3, 0.3], grasp_id=[0, 0], perm=[0, 1], lens=lens_a)
    b = labelings_table(2, np.concatenate([f_b, f_b + 5.0]), [0.4, 0.5], grasp_id=[0, 1])
    res, brute = solve_both([a, b])
    assert [w.pivot_grasp for w in res.witnesses] == [0] == sorted(brute)
    assert res.witnesses[0].rows[1].perm == 1
    # with eps_d below the 0.67 % the tie needs, that labeling is not admissible: no solution
    tight = Tolerances(0.005, TOL.eps_gamma, TOL.eps_phi, TOL.eps_theta)
    res, brute = solve_both([a, b], tol=tight)
    assert res.witnesses == [] and brute == {}


def test_planted_common_configuration_is_found():
    rng = np.random.default_rng(11)
    centres = centres_of(rng, 30)
    spread = SPREAD * 0.2
    tables = [random_part(rng, pid + 1, 60, centres[pid * 10:(pid + 1) * 10], spread) for pid in range(3)]
    plant = np.array([1.1, 0.7, 44.0, 1.4, 1.6, 1.8, 3.0, -3.0, 0.5])
    half = np.array([TOL.eps_gamma] * 2 + [0.0] + [TOL.eps_phi] * 3 + [TOL.eps_theta] * 3) * 0.9
    for k, t in enumerate(tables):
        v = plant + (k - 1) * half  # parts spread by 1.8 eps: only the centre covers all
        v[2] = plant[2] * (1.0 + TOL.eps_d) ** (k - 1)
        v[6:] = np.mod(v[6:] + math.pi, 2 * math.pi) - math.pi
        for i, name in enumerate(FEAT):
            t[name] = np.append(t[name], v[i])
        for name, v in (("part_id", k + 1), ("grasp_id", 999), ("perm", 0), ("c1", 0), ("c2", 1),
                        ("c3", 2), ("quality", 0.55), ("len12", 3.0), ("len23", 2.0), ("len31", 1.0)):
            t[name] = np.append(t[name], v).astype(t[name].dtype)
    res, brute = solve_both(tables)
    assert 999 in {w.pivot_grasp for w in res.witnesses}
    assert sorted(w.pivot_grasp for w in res.witnesses) == sorted(brute)


def test_pivot_is_part_with_fewest_grasps_ties_lowest_id():
    assert choose_pivot([{"part_id": 3, "n_grasps": 5}, {"part_id": 1, "n_grasps": 7}]) == 3
    assert choose_pivot([{"part_id": 3, "n_grasps": 5}, {"part_id": 2, "n_grasps": 5}]) == 2


def test_search_leaves_no_temp_tables():
    rng = np.random.default_rng(5)
    centres = centres_of(rng, 3)
    con, parts = make_con([random_part(rng, i + 1, 30, centres, SPREAD) for i in range(2)])
    search_common(con, parts, TOL)
    names = {r[0] for r in con.execute("SELECT table_name FROM duckdb_tables()").fetchall()}
    assert names == {"labelings"}


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2 ** 31 - 1), n_parts=st.integers(2, 4))
def test_search_brute_force_agreement_property(seed, n_parts):
    rng = np.random.default_rng(seed)
    centres = centres_of(rng, int(rng.integers(1, 5)))
    tables = [random_part(rng, pid + 1, int(rng.integers(5, 30)), centres, SPREAD)
              for pid in range(n_parts)]
    for greedy in (True, False):
        res, brute = solve_both(tables, greedy=greedy)
        assert sorted(w.pivot_grasp for w in res.witnesses) == sorted(brute)
