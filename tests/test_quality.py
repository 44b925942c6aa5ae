"""The exact structured Ferrari-Canny kernel (engine/quality.py) against its slow twins.

Twins (tests/reference.py): Q = min facet offset of scipy's Qhull hull of the 3s
wrenches per triplet; force closure = an LP. The fast path must give identical
FC decisions (Q > 1e-9), |dQ| <= 1e-9 and identical kept sets on >= 100,000
triplets over sphere-, box-, cylinder- and bottle-like parts and a CAD-symmetric
cube whose contacts share faces and normals (docs/kernel.md, "Structured evaluation":
such parts have many grasps with the origin exactly on the hull boundary).

Budget: the Qhull twin costs ~0.7-1 ms per triplet; every triplet is sent to it
once (module-scoped cache), 100,684 in all: TWIN_CASES plus the 40-contact part
of test_enumeration_equals_brute_force.
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from kernel_checks import first_bad
from reference import lp_force_closure, qhull_quality, reference_quality
from scipy.spatial import ConvexHull, QhullError

from gripdesign.engine.quality import (
    FC_EPS,
    contact_data,
    enumerate_fcgs,
    grasp_quality,
    triplet_decisions,
    triplet_quality,
)
from gripdesign.engine.wrenches import contact_wrenches

MU, S = 0.6, 5
Q_TOL = 1e-9  # |Q_fast - Q_qhull|
KEEP_QS = (0.1, 0.03)  # the paper's bound and a lower one (box-like parts keep few at 0.1)
DECISION_QS = KEEP_QS + (0.0,)  # q_keep = 0: the decisions run every candidate loop to its end
# name: (mesh fixture, contacts sampled with engine.contacts.sample_contacts, random triplets; 0 = all)
TWIN_CASES = {
    "sphere": ("icosphere_mesh", 120, 16_500),
    "box": ("box_mesh", 120, 16_500),
    "cylinder": ("cylinder_mesh", 120, 16_500),
    "bottle": ("bottle_mesh", 120, 16_500),
    "cad_box": ("cad_box_mesh", None, 0),  # the 54 grid contacts of cad_box_contacts, all C(54, 3)
}
BRUTE_CONTACTS = 40  # C(40, 3) = 9,880 triplets, all through the twin
TWIN_TOTAL = 4 * 16_500 + math.comb(54, 3) + math.comb(BRUTE_CONTACTS, 3)
LP_PER_CASE = 160  # LP twin on this many FC and this many non-FC triplets per case
LP_CLEAR = 1e-5  # |signed hull offset| beyond which the LP must agree (min LP weight >= Q / (15 sqrt 2) > 1e-7)


def _all_triplets(n: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(n), 3)), dtype=np.int64)


def _random_triplets(n: int, m: int, seed: int) -> np.ndarray:
    """m distinct triplets i < j < k of range(n), in lexicographic order, seeded."""
    every = _all_triplets(n)
    pick = np.sort(np.random.default_rng(seed).choice(len(every), size=m, replace=False))
    return every[pick]


class TwinCase:
    """One part's contacts, its triplets and the Qhull twin's Q for each (computed once)."""

    def __init__(self, name, mesh, contacts, triplets):
        self.name, self.mesh, self.contacts, self.triplets = name, mesh, contacts, triplets
        args = (contacts.points, contacts.normals, contacts.tangents, mesh.com, mesh.rho, MU, S)
        self.cd = contact_data(*args)
        self.wrenches = contact_wrenches(*args)  # (n, s, 6)
        self.q_ref = reference_quality(*args, triplets)

    def grasp_w(self, row: int) -> np.ndarray:
        return self.wrenches[self.triplets[row]].reshape(-1, 6)


@pytest.fixture(scope="module")
def twin(request, sampled_contacts, cad_box_contacts):
    """twin(name) -> TwinCase, built on first use and cached for the module."""
    cache: dict[str, TwinCase] = {}

    def get(name: str) -> TwinCase:
        if name not in cache:
            fixture, n, m = TWIN_CASES[name]
            mesh = request.getfixturevalue(fixture)
            contacts = cad_box_contacts if n is None else sampled_contacts(mesh, n, 0)
            n_c = len(contacts)
            tris = _all_triplets(n_c) if m == 0 else _random_triplets(n_c, m, seed=sorted(TWIN_CASES).index(name))
            cache[name] = TwinCase(name, mesh, contacts, tris)
        return cache[name]

    return get


def _first_bad(case: TwinCase, bad: np.ndarray, fast: np.ndarray, ref: np.ndarray) -> str:
    return first_bad(case.name, case.triplets, bad, fast, ref)


# ----------------------------------------------------------------------------- fast path vs the Qhull twin
def test_twin_budget_is_at_least_100k_triplets():
    assert TWIN_TOTAL >= 100_000


@pytest.mark.parametrize("name", sorted(TWIN_CASES))
def test_quality_matches_qhull(twin, name):
    case = twin(name)
    q = triplet_quality(case.cd, case.triplets)
    ref = case.q_ref
    assert q.shape == ref.shape and q.dtype == np.float64
    fc, fc_ref = q > FC_EPS, ref > FC_EPS
    assert 0 < fc_ref.sum() < len(ref), "the case must hold both FC and non-FC triplets"
    assert np.array_equal(fc, fc_ref), _first_bad(case, fc != fc_ref, q, ref)
    assert np.all(q[~fc] == 0.0), "Q is exactly 0 when not force closure"
    dq = np.abs(q - ref)
    assert dq.max() <= Q_TOL, _first_bad(case, dq > Q_TOL, q, ref)


@pytest.mark.parametrize("q_keep", DECISION_QS)
@pytest.mark.parametrize("name", sorted(TWIN_CASES))
def test_decisions_match_qhull(twin, name, q_keep):
    """triplet_decisions is what the enumeration decides: FC flags and kept sets must be the twin's."""
    case = twin(name)
    val, is_fc = triplet_decisions(case.cd, case.triplets, q_keep)
    ref = case.q_ref
    fc_ref = ref > FC_EPS
    assert np.array_equal(is_fc, fc_ref), _first_bad(case, is_fc != fc_ref, val, ref)
    kept, kept_ref = is_fc & (val > q_keep), ref > q_keep
    assert np.array_equal(kept, kept_ref), _first_bad(case, kept != kept_ref, val, ref)
    dq = np.abs(val[kept] - ref[kept])
    assert dq.size == 0 or dq.max() <= Q_TOL, _first_bad(case, np.abs(val - ref) * kept > Q_TOL, val, ref)
    # a dropped triplet's value never exceeds the bound it was dropped by
    assert np.all(val[~kept] <= max(q_keep, FC_EPS) + Q_TOL)


def test_some_kept_sets_are_nonempty(twin):
    """Guard against vacuous kept-set checks (bottle-like parts keep nothing at 0.1 with 120 contacts)."""
    low, high = KEEP_QS[1], KEEP_QS[0]
    assert (twin("sphere").q_ref > high).sum() >= 1000
    for name in ("box", "cylinder"):
        assert (twin(name).q_ref > high).sum() >= 10, name
    for name in ("sphere", "box", "cylinder", "bottle"):
        assert (twin(name).q_ref > low).sum() >= 100, name


def _signed_offset(w: np.ndarray) -> float | None:
    """Qhull min facet offset of conv(w) (negative: origin outside); None for a flat hull."""
    try:
        hull = ConvexHull(w)
    except QhullError:
        return None
    eq = hull.equations
    return float((-eq[:, -1] / np.linalg.norm(eq[:, :-1], axis=1)).min())


@pytest.mark.parametrize("name", sorted(TWIN_CASES))
def test_lp_agrees_where_clear_of_the_boundary(twin, name):
    case = twin(name)
    q = triplet_quality(case.cd, case.triplets)
    rng = np.random.default_rng(7)
    fc_rows = np.flatnonzero(q > 0)
    nf_rows = np.flatnonzero(q == 0)
    rows = np.concatenate([rng.choice(fc_rows, min(LP_PER_CASE, len(fc_rows)), replace=False),
                           rng.choice(nf_rows, min(LP_PER_CASE, len(nf_rows)), replace=False)])
    checked = {True: 0, False: 0}
    for r in rows:
        w = case.grasp_w(r)
        off = _signed_offset(w)
        if off is None or abs(off) <= LP_CLEAR:
            continue  # flat hull (the LP tests relative interior) or too close to call
        lp = lp_force_closure(w)
        assert lp == bool(q[r] > 0), f"{name} triplet {case.triplets[r].tolist()}: LP {lp}, Q {q[r]!r}, off {off!r}"
        checked[lp] += 1
    assert checked[True] >= LP_PER_CASE // 2 and checked[False] >= LP_PER_CASE // 4, checked


def test_cad_box_is_adversarial(twin):
    """The symmetric cube really puts the origin on the hull boundary (|offset| ~ 1e-16) for
    many triplets, and they are all decided not-FC by both paths (the 1e-9 threshold)."""
    case = twin("cad_box")
    q = triplet_quality(case.cd, case.triplets)
    rows = np.flatnonzero(q == 0)
    boundary = 0
    for r in rows[:: max(1, len(rows) // 400)]:
        off = _signed_offset(case.grasp_w(r))
        if off is not None and abs(off) < 1e-12:
            boundary += 1
            assert case.q_ref[r] == 0.0
    assert boundary >= 20, boundary
    # and the normals are shared: 6 distinct normals over 54 contacts
    assert len(np.unique(np.round(case.contacts.normals, 12), axis=0)) == 6


# ----------------------------------------------------------------------------- analytic cases
def _equator(radius: float, phase: float, tangent: str):
    """Three contacts 120 deg apart on the equator of a sphere at the origin: (1, 3, 3) arrays."""
    ang = phase + np.array([0.0, 2.0, 4.0]) * math.pi / 3.0
    n = np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
    t = np.tile([0.0, 0.0, 1.0], (3, 1)) if tangent == "z" else np.stack([-n[:, 1], n[:, 0], np.zeros(3)], axis=1)
    return radius * n[None], n[None], t[None]


@pytest.mark.parametrize("tangent", ["z", "horizontal"])
@pytest.mark.parametrize("phase", [0.0, 0.3, 2.0])
def test_equator_triplet_is_force_closure_and_matches_qhull(phase, tangent):
    p, n, t = _equator(10.0, phase, tangent)
    com, rho = np.zeros(3), 10.0
    q = grasp_quality(p, n, t, com, rho, MU, S)
    ref = reference_quality(p[0], n[0], t[0], com, rho, MU, S, np.array([[0, 1, 2]]))
    assert q.shape == (1,) and q[0] > 0.05
    assert abs(q[0] - ref[0]) <= Q_TOL
    cd = contact_data(p[0], n[0], t[0], com, rho, MU, S)
    val, fc = triplet_decisions(cd, np.array([[0, 1, 2]]), 0.0)
    assert fc[0] and abs(val[0] - ref[0]) <= Q_TOL
    # with rho = radius the grasp is scale-free: the same Q on a 37 mm sphere
    p2, n2, t2 = _equator(37.0, phase, tangent)
    assert abs(grasp_quality(p2, n2, t2, com, 37.0, MU, S)[0] - q[0]) <= 1e-12


def test_equator_q_does_not_depend_on_contact_order():
    p, n, t = _equator(10.0, 0.3, "z")
    qs = [grasp_quality(p[:, perm], n[:, perm], t[:, perm], np.zeros(3), 10.0, MU, S)[0]
          for perm in itertools.permutations(range(3))]
    assert max(qs) - min(qs) <= 1e-12


def test_two_contacts_sharing_a_face_and_one_opposite():
    """Regression (found by the cad_box case): two contacts with the same normal and tangent on
    one cube face, the third on the opposite face. The edge^3 system for edges (2, 2, 2) is
    rank 2 here (the line between the twins is perpendicular to their edge's e); its noise null
    vector must not count as a facet. Qhull and the LP agree: FC, Q = 0.0054441553732083."""
    p = np.array([[-10.0, -5.0, -5.0], [-10.0, -5.0, 5.0], [10.0, 5.0, 5.0]])
    n = np.array([[-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    t = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    com, rho = np.zeros(3), 17.320508075688775  # the cube's rho as PartMesh computes it (not 10 sqrt 3 rounded)
    ref = reference_quality(p, n, t, com, rho, MU, S, np.array([[0, 1, 2]]))[0]
    assert abs(ref - 0.0054441553732083) <= 1e-12
    assert lp_force_closure(contact_wrenches(p, n, t, com, rho, MU, S).reshape(-1, 6))
    got = {"grasp_quality": grasp_quality(p[None], n[None], t[None], com, rho, MU, S)[0]}
    cd = contact_data(p, n, t, com, rho, MU, S)
    for q_keep in (0.0, 0.001):
        val, fc = triplet_decisions(cd, np.array([[0, 1, 2]]), q_keep)
        got[f"decisions(q_keep={q_keep})"] = val[0] if fc[0] else f"not FC ({val[0]!r})"
    bad = {k: v for k, v in got.items() if isinstance(v, str) or abs(v - ref) > Q_TOL}
    assert not bad, f"Qhull Q {ref!r}; fast: {bad}"


def test_three_contacts_on_one_flat_face_are_not_force_closure(box_mesh):
    top = float(box_mesh.vertices[:, 2].max())
    p = np.array([[[-1.0, 0.0, top], [3.0, -4.0, top], [2.5, 6.0, top]]])
    n = np.tile([0.0, 0.0, 1.0], (1, 3, 1))
    t = np.tile([1.0, 0.0, 0.0], (1, 3, 1))
    assert grasp_quality(p, n, t, box_mesh.com, box_mesh.rho, MU, S)[0] == 0.0
    w = contact_wrenches(p[0], n[0], t[0], box_mesh.com, box_mesh.rho, MU, S).reshape(-1, 6)
    assert qhull_quality(w) == 0.0 and not lp_force_closure(w)
    cd = contact_data(p[0], n[0], t[0], box_mesh.com, box_mesh.rho, MU, S)
    assert not triplet_decisions(cd, np.array([[0, 1, 2]]), 0.0)[1][0]


@pytest.mark.parametrize("spread", [0.0, 1.0])
def test_collinear_contacts_are_not_force_closure(spread):
    """Contacts on one line: never FC, even with normals spread 120 deg around the line."""
    p = np.array([[-6.0, 0.0, 0.0], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0]]) + np.array([0.0, 1.0, 2.0])
    ang = spread * np.array([0.0, 2.0, 4.0]) * math.pi / 3.0
    n = np.stack([np.zeros(3), np.cos(ang), np.sin(ang)], axis=1)
    t = np.tile([1.0, 0.0, 0.0], (3, 1))
    com, rho = np.zeros(3), 10.0
    assert grasp_quality(p[None], n[None], t[None], com, rho, MU, S)[0] == 0.0
    assert reference_quality(p, n, t, com, rho, MU, S, np.array([[0, 1, 2]]))[0] == 0.0
    cd = contact_data(p, n, t, com, rho, MU, S)
    for q_keep in (0.0, 0.1):
        assert not triplet_decisions(cd, np.array([[0, 1, 2]]), q_keep)[1][0]


def test_grasp_quality_batches_equal_triplet_quality(twin):
    case = twin("bottle")
    rows = case.triplets[:300]
    c = case.contacts
    q = grasp_quality(c.points[rows], c.normals[rows], c.tangents[rows], case.mesh.com, case.mesh.rho, MU, S)
    assert np.array_equal(q, triplet_quality(case.cd, rows))
    assert np.all(np.abs(q - case.q_ref[:300]) <= Q_TOL)


# ----------------------------------------------------------------------------- the enumeration
@pytest.fixture(scope="module")
def brute(icosphere_mesh, sampled_contacts):
    """40 sphere contacts, all C(40, 3) triplets through the Qhull twin."""
    mesh = icosphere_mesh
    c = sampled_contacts(mesh, BRUTE_CONTACTS, 0)
    args = (c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    tris = _all_triplets(BRUTE_CONTACTS)
    return contact_data(*args), tris, reference_quality(*args, tris), mesh


@pytest.mark.parametrize("count_fc", [True, False])
@pytest.mark.parametrize("q_keep", KEEP_QS)
def test_enumeration_equals_brute_force(brute, q_keep, count_fc):
    """Both paths (exhaustive with the force-closure count, and pruned) keep Qhull's kept set."""
    cd, tris, ref, mesh = brute
    en = enumerate_fcgs(cd, q_keep, rho=mesh.rho, workers=1, count_fc=count_fc)
    keep = ref > q_keep
    assert en.n_triplets == len(tris) == math.comb(BRUTE_CONTACTS, 3)
    assert en.n_fc == (int((ref > FC_EPS).sum()) if count_fc else None)
    assert en.triplets.dtype == np.int32 and en.triplets.shape == (int(keep.sum()), 3)
    assert keep.sum() >= 50
    assert np.array_equal(en.triplets, tris[keep].astype(np.int32))
    assert np.abs(en.quality - ref[keep]).max() <= Q_TOL


def test_enumeration_workers_are_bit_identical(brute):
    cd, _, _, mesh = brute
    a = enumerate_fcgs(cd, 0.1, rho=mesh.rho, workers=1)
    b = enumerate_fcgs(cd, 0.1, rho=mesh.rho, workers=2)
    assert a.triplets.tobytes() == b.triplets.tobytes() and a.quality.tobytes() == b.quality.tobytes()
    assert (a.n_fc, a.n_triplets) == (b.n_fc, b.n_triplets)


@pytest.fixture(scope="module")
def many_blocks(box_mesh, sampled_contacts):
    """150 box contacts: C(150, 3) = 551,300 triplets, several enumeration blocks."""
    c = sampled_contacts(box_mesh, 150, 0)
    cd = contact_data(c.points, c.normals, c.tangents, box_mesh.com, box_mesh.rho, MU, S)
    tris = _all_triplets(150)
    return cd, tris, triplet_decisions(cd, tris, 0.03), box_mesh


@pytest.mark.parametrize("count_fc", [True, False])
def test_multi_block_enumeration_is_worker_independent_and_equals_decisions(many_blocks, count_fc):
    cd, tris, (val, fc), mesh = many_blocks
    calls = {1: [], 2: []}
    a, b = (enumerate_fcgs(cd, 0.03, rho=mesh.rho, workers=w, progress=lambda d, t, w=w: calls[w].append((d, t)),
                           count_fc=count_fc) for w in (1, 2))
    assert a.triplets.tobytes() == b.triplets.tobytes() and a.quality.tobytes() == b.quality.tobytes()
    keep = fc & (val > 0.03)
    assert np.array_equal(a.triplets, tris[keep].astype(np.int32))
    assert np.array_equal(a.quality, val[keep])
    assert a.n_fc == b.n_fc == (int(fc.sum()) if count_fc else None)
    for w in (1, 2):
        done = [d for d, _ in calls[w]]
        assert len(done) >= 2 and all(t == len(tris) for _, t in calls[w])
        assert done == sorted(done) and len(set(done)) == len(done) and done[-1] == len(tris)
    assert calls[1] == calls[2]


def _threshold_between(lengths: np.ndarray, quantile: float) -> float:
    """A length near the quantile of lengths, midway between two consecutive distinct values
    (so that no edge lies within rounding of the limit)."""
    u = np.unique(lengths)
    i = min(int(np.searchsorted(u, np.quantile(lengths, quantile))), len(u) - 2)
    while u[i + 1] - u[i] < 1e-6 * u[i]:
        i += 1
    return 0.5 * (u[i] + u[i + 1])


@pytest.mark.parametrize("count_fc", [True, False])
@pytest.mark.parametrize("which", ["span", "spacing", "both"])
def test_gripper_limits_equal_edge_length_filtering(icosphere_mesh, sampled_contacts, which, count_fc):
    mesh = icosphere_mesh
    c = sampled_contacts(mesh, 60, 0)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    tris = _all_triplets(60)
    val, fc = triplet_decisions(cd, tris, 0.1)
    p = c.points[tris]
    edges = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)  # (m, 3) mm
    span = _threshold_between(edges.max(axis=1), 0.8) if which in ("span", "both") else 0.0
    spacing = _threshold_between(edges.min(axis=1), 0.2) if which in ("spacing", "both") else 0.0
    inside = np.ones(len(tris), dtype=bool)
    if span:
        inside &= edges.max(axis=1) <= span
    if spacing:
        inside &= edges.min(axis=1) >= spacing
    assert 0.5 < inside.mean() < 0.9
    en = enumerate_fcgs(cd, 0.1, max_span_mm=span, min_spacing_mm=spacing, rho=mesh.rho, workers=2,
                        count_fc=count_fc)
    keep = inside & fc & (val > 0.1)
    assert keep.sum() > 0 and (fc & ~inside).sum() > 0  # the limits do prune force-closure grasps
    assert np.array_equal(en.triplets, tris[keep].astype(np.int32))
    assert np.array_equal(en.quality, val[keep])
    assert en.n_fc == (int((fc & inside).sum()) if count_fc else None)
    assert en.n_triplets == len(tris)
