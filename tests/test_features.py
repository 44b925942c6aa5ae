"""The 9-D feature vector, its canonical labeling and the admissible labelings (engine/features.py).

Checked against an independent, literal transcription of docs/design.md (§6, "The feature
vector", "Admissible labelings") written below with plain loops and arccos, and
for the invariants docs/design.md states: rigid motions leave every Q and feature
unchanged, permuting the contacts leaves the canonical features unchanged,
scaling the part scales d only. Hypothesis runs derandomized (seeded).
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gripdesign.engine.features import FEATURE_NAMES, PERMS, TIE_EPS, canonical_features, features_of, labelings
from gripdesign.engine.quality import contact_data, enumerate_fcgs, grasp_quality, triplet_quality

MU, S = 0.6, 5
ANG_TOL = 1e-9  # rad
D_RTOL = 1e-12
SETTINGS = settings(derandomize=True, max_examples=60, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])


# ----------------------------------------------------------------------------- the literal twin (docs/design.md §6 text)
def _unit(v):
    return v / math.sqrt(float(v @ v))


def literal_features(p, u):
    """docs/design.md §6, word for word, for one labeling: p (3, 3) points p1, p2, p3; u (3, 3) inward normals."""
    p1, p2, p3 = p

    def angle(x, y):
        return math.acos(max(-1.0, min(1.0, float(x @ y) / math.sqrt(float(x @ x) * float(y @ y)))))

    gamma1 = angle(p2 - p1, p3 - p1)
    gamma2 = angle(p1 - p2, p3 - p2)
    d = math.sqrt(float((p2 - p1) @ (p2 - p1)))
    nf = _unit(np.cross(p2 - p1, p3 - p1))
    a = [_unit(p2 - p1), _unit(p3 - p2), _unit(p1 - p3)]
    phi, theta = [], []
    for i in range(3):
        phi.append(math.acos(max(-1.0, min(1.0, float(u[i] @ nf)))))
        if np.linalg.norm(np.cross(u[i], nf)) < 1e-12:
            theta.append(0.0)  # u_i perpendicular to the plane
            continue
        t = math.atan2(float(nf @ np.cross(a[i], u[i])), float(a[i] @ u[i]))
        theta.append(math.pi if t <= -math.pi else t)
    return np.array([gamma1, gamma2, d, *phi, *theta])


def _lengths(p):
    return [float(np.linalg.norm(p[1] - p[0])), float(np.linalg.norm(p[2] - p[1])),
            float(np.linalg.norm(p[0] - p[2]))]


def literal_admissible(points, normals, ids, eps):
    """Every labeling (c1, c2, c3) of ids with |p1p2| (1 + eps) >= |p2p3| and |p2p3| (1 + eps) >= |p3p1|,
    as (feature tuple, label tuple) pairs."""
    out = []
    for lab in itertools.permutations(ids):
        p = points[list(lab)]
        l12, l23, l31 = _lengths(p)
        if l12 * (1 + eps) >= l23 and l23 * (1 + eps) >= l31:
            out.append((tuple(literal_features(p, -normals[list(lab)])), tuple(int(x) for x in lab)))
    return out


def literal_canonical(points, normals, ids):
    """Canonical labeling: edges in order up to a relative 1e-9, then the lexicographically smallest vector."""
    feat, lab = min(literal_admissible(points, normals, ids, 1e-9))
    return np.array(lab), np.array(feat)


# ----------------------------------------------------------------------------- strategies
coord = st.floats(-50.0, 50.0, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(coord, coord, coord)


def _generic(p, rel_gap=1e-6, min_angle=1e-2):
    """True for a triangle far from edge-length ties and from degeneracy."""
    l = sorted(_lengths(p))
    if l[0] <= 1e-3:
        return False
    if l[1] - l[0] < rel_gap * l[1] or l[2] - l[1] < rel_gap * l[2]:
        return False
    area2 = np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
    return area2 / (l[2] * l[1]) > math.sin(min_angle)


@st.composite
def triangles(draw, generic=True):
    """(points (3, 3) mm, outward unit normals (3, 3)): normals well away from the plane normal."""
    p = np.array([draw(vec3) for _ in range(3)])
    raw = np.array([draw(vec3) for _ in range(3)])
    if generic:
        assume(_generic(p))
    norms = np.linalg.norm(raw, axis=1)
    assume(np.all(norms > 1.0))
    n = raw / norms[:, None]
    nf = _unit(np.cross(p[1] - p[0], p[2] - p[0])) if np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) > 0 else None
    assume(nf is not None and np.all(np.abs(n @ nf) < 1 - 1e-6))
    return p, n


@st.composite
def rigid_motions(draw):
    """(R (3, 3) proper rotation, t (3,) mm) from a random unit quaternion."""
    q = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(4)])
    assume(np.linalg.norm(q) > 0.1)
    w, x, y, z = q / np.linalg.norm(q)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    t = np.array(draw(vec3)) * 4.0
    return r, t


def _assert_features_close(a, b, d_scale=1.0):
    a, b = np.asarray(a), np.asarray(b)
    ang = [i for i in range(9) if FEATURE_NAMES[i] != "d"]
    np.testing.assert_allclose(a[..., 2], b[..., 2] * d_scale, rtol=D_RTOL * 10, atol=0)
    da = np.abs(a[..., ang] - b[..., ang])
    theta = np.array([FEATURE_NAMES[i].startswith("theta") for i in ang])
    da[..., theta] = np.minimum(da[..., theta], 2 * math.pi - da[..., theta])  # theta is circular
    assert da.max() <= ANG_TOL, da.max()


# ----------------------------------------------------------------------------- vs the literal twin
def test_feature_names_follow_design_order():
    assert FEATURE_NAMES == ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")


@SETTINGS
@given(triangles(generic=False))
def test_features_of_matches_literal(tri):
    p, n = tri
    l = sorted(_lengths(p))
    area2 = np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0]))
    assume(l[0] > 1e-3 and area2 / (l[2] * l[1]) > 1e-2)  # arccos of the literal twin is exact enough here
    for perm in PERMS:
        got = features_of(p[perm], -n[perm])
        _assert_features_close(got, literal_features(p[perm], -n[perm]))


@SETTINGS
@given(triangles())
def test_canonical_matches_literal(tri):
    p, n = tri
    labels, feats = canonical_features(p, n, np.array([[0, 1, 2]]))
    lab, feat = literal_canonical(p, n, (0, 1, 2))
    assert labels.dtype == np.int32 and labels.shape == (1, 3) and feats.shape == (1, 9)
    assert labels[0].tolist() == lab.tolist()
    _assert_features_close(feats[0], feat)


def test_canonical_matches_literal_on_a_parts_kept_grasps(lumpy_mesh, sampled_contacts):
    mesh = lumpy_mesh
    c = sampled_contacts(mesh, 40, 0)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    en = enumerate_fcgs(cd, 0.05, rho=mesh.rho, workers=1)
    assert len(en.triplets) >= 100
    labels, feats = canonical_features(c.points, c.normals, en.triplets)
    for row, tri in enumerate(en.triplets):
        lab, feat = literal_canonical(c.points, c.normals, tuple(tri))
        assert labels[row].tolist() == lab.tolist(), tri
        _assert_features_close(feats[row], feat)


# ----------------------------------------------------------------------------- canonical order and ranges
@SETTINGS
@given(st.lists(triangles(generic=False), min_size=1, max_size=8))
def test_canonical_order_and_ranges(tris):
    pts = np.concatenate([p for p, _ in tris])
    nrm = np.concatenate([n for _, n in tris])
    triplets = np.arange(len(pts)).reshape(-1, 3)
    labels, f = canonical_features(pts, nrm, triplets)
    for row in range(len(triplets)):
        assert sorted(labels[row].tolist()) == triplets[row].tolist()
        l12, l23, l31 = _lengths(pts[labels[row]])
        assert l12 * (1 + TIE_EPS) >= l23 and l23 * (1 + TIE_EPS) >= l31
        assert f[row, 2] == pytest.approx(l12, rel=1e-12)
    assert np.all(f[:, 0] >= f[:, 1] - 1e-9)  # gamma1 >= gamma2 (opposite |p2p3| >= |p3p1|)
    assert np.all((f[:, 0] >= 0) & (f[:, 0] <= math.pi) & (f[:, 1] >= 0) & (f[:, 1] <= math.pi))
    phi, theta = f[:, 3:6], f[:, 6:9]
    assert np.all((phi >= 0.0) & (phi <= math.pi))
    assert np.all((theta > -math.pi) & (theta <= math.pi))


def test_theta_minus_pi_is_reported_as_pi():
    """u_1 = -a_1 exactly (in the plane, against the edge): atan2(-0, -1) = -pi must read +pi."""
    p = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [1.0, 3.0, 0.0]])
    n = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.6, 0.8]])  # u_1 = -n_1 = (-1, -0, -0)
    f = features_of(p, -n)
    assert f[6] == math.pi
    assert f[3] == pytest.approx(math.pi / 2, abs=1e-15)


def test_normal_perpendicular_to_the_plane_gives_theta_zero():
    p = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [1.0, 3.0, 0.0]])
    n = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.6, 0.0, 0.8]])
    f = features_of(p, -n)
    assert f[6] == 0.0 and f[7] == 0.0 and f[8] != 0.0
    assert f[3] == pytest.approx(math.pi, abs=1e-15) and f[4] == pytest.approx(0.0, abs=1e-15)


# ----------------------------------------------------------------------------- the tie rule
def _exact_ties():
    """Triangles whose tied edges and angles are bitwise equal by symmetry, with asymmetric normals."""
    iso = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 3.0, 0.0]])  # |AC| = |BC| > |AB|
    iso_short = np.array([[-2.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.5, 0.0]])  # |AB| > |AC| = |BC|
    equi = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]) * 8.0  # cyclic: all bitwise equal
    rng = np.random.default_rng(3)
    out = []
    for p in (iso, iso_short, equi):
        for _ in range(4):
            n = rng.normal(size=(3, 3))
            out.append((p, n / np.linalg.norm(n, axis=1, keepdims=True)))
    return out


@pytest.mark.parametrize("case", range(12))
def test_exact_tie_takes_the_lexicographically_smallest_vector(case):
    p, n = _exact_ties()[case]
    cands = literal_admissible(p, n, (0, 1, 2), TIE_EPS)
    assert len(cands) in (2, 6)  # the tie really is a tie
    for order in PERMS:  # whatever order the contacts come in
        labels, f = canonical_features(p, n, order[None])
        lab, feat = literal_canonical(p, n, (0, 1, 2))
        assert labels[0].tolist() == lab.tolist()
        _assert_features_close(f[0], feat)
        # and, exactly, on the implementation's own vectors: no admissible labeling is smaller
        own = [tuple(features_of(p[list(lab_)], -n[list(lab_)])) for _, lab_ in cands]
        assert tuple(f[0]) == min(own)


def test_near_tie_within_1e9_is_a_tie_and_beyond_is_not():
    """Apex moved so that |p1p2| and |p2p3| differ by a relative 1e-11 (a tie) or 1e-6 (not)."""
    n = np.array([[0.3, -0.2, 0.93], [-0.5, 0.1, 0.86], [0.2, 0.7, -0.68]])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    for shift, tie in ((3e-11, True), (3e-6, False)):
        p = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [shift, 3.0, 0.0]])
        cands = literal_admissible(p, n, (0, 1, 2), TIE_EPS)
        assert len(cands) == (2 if tie else 1)
        labels, f = canonical_features(p, n, np.array([[0, 1, 2]]))
        lab, feat = literal_canonical(p, n, (0, 1, 2))
        assert labels[0].tolist() == lab.tolist()
        _assert_features_close(f[0], feat)


# ----------------------------------------------------------------------------- admissible labelings
@SETTINGS
@given(st.lists(triangles(generic=False), min_size=1, max_size=6), st.sampled_from([0.0, 0.04, 0.1, 0.3]))
def test_labelings_are_exactly_the_admissible_ones(tris, margin):
    pts = np.concatenate([p for p, _ in tris])
    nrm = np.concatenate([n for _, n in tris])
    triplets = np.arange(len(pts)).reshape(-1, 3)
    canon, cfeat = canonical_features(pts, nrm, triplets)
    grasp, perm, labels, feats, lengths = labelings(pts, nrm, triplets, margin)
    assert grasp.dtype == np.int64 and perm.dtype == np.int8 and labels.dtype == np.int32
    assert list(zip(grasp, perm)) == sorted(zip(grasp, perm))  # ordered by grasp, then perm
    for g in range(len(triplets)):
        rows = np.flatnonzero(grasp == g)
        assert len(rows) >= 1 and perm[rows[0]] == 0  # the canonical labeling is always there
        assert labels[rows[0]].tolist() == canon[g].tolist()
        assert np.array_equal(feats[rows[0]], cfeat[g])
        want = {lab for _, lab in literal_admissible(pts, nrm, tuple(canon[g]), margin)} | {tuple(canon[g])}
        got = {tuple(labels[r].tolist()) for r in rows}
        assert got == want
        for r in rows:
            assert labels[r].tolist() == canon[g][PERMS[perm[r]]].tolist()
            lab = labels[r]
            np.testing.assert_allclose(lengths[r], _lengths(pts[lab]), rtol=1e-13)
            assert np.array_equal(feats[r], features_of(pts[lab], -nrm[lab]))


def test_labelings_of_an_equilateral_triangle_are_all_six():
    p = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    n = np.array([[0.6, 0.8, 0.0], [0.0, 0.6, 0.8], [0.8, 0.0, 0.6]])
    grasp, perm, labels, _, _ = labelings(p, n, np.array([[0, 1, 2]]), 0.0)
    assert sorted(perm.tolist()) == list(range(6)) and len({tuple(x) for x in labels.tolist()}) == 6


def test_empty_inputs():
    labels, f = canonical_features(np.zeros((3, 3)), np.eye(3), np.empty((0, 3), dtype=np.int32))
    assert labels.shape == (0, 3) and f.shape == (0, 9)
    g, perm, lab, feats, lengths = labelings(np.zeros((3, 3)), np.eye(3), np.empty((0, 3), dtype=np.int32), 0.1)
    assert len(g) == len(perm) == len(lab) == len(feats) == len(lengths) == 0


# ----------------------------------------------------------------------------- invariants
@SETTINGS
@given(st.lists(triangles(), min_size=1, max_size=6), rigid_motions())
def test_rigid_motion_leaves_features_unchanged(tris, motion):
    r, t = motion
    pts = np.concatenate([p for p, _ in tris])
    nrm = np.concatenate([n for _, n in tris])
    triplets = np.arange(len(pts)).reshape(-1, 3)
    lab0, f0 = canonical_features(pts, nrm, triplets)
    lab1, f1 = canonical_features(pts @ r.T + t, nrm @ r.T, triplets)
    assert np.array_equal(lab0, lab1)
    _assert_features_close(f1, f0)


@pytest.fixture(scope="module")
def part_grasps(lumpy_mesh, sampled_contacts):
    """60 contacts of the lumpy part, 400 triplets incl. all the FC ones among the first rows."""
    mesh = lumpy_mesh
    c = sampled_contacts(mesh, 60, 0)
    tris = np.array(list(itertools.combinations(range(60), 3)))[::80][:400]
    return mesh, c, tris


@settings(derandomize=True, max_examples=15, deadline=None)
@given(rigid_motions())
def test_rigid_motion_leaves_q_and_part_features_unchanged(part_grasps, motion):
    r, t = motion
    mesh, c, tris = part_grasps
    p, n, tg = c.points[tris], c.normals[tris], c.tangents[tris]
    q0 = grasp_quality(p, n, tg, mesh.com, mesh.rho, MU, S)
    q1 = grasp_quality(p @ r.T + t, n @ r.T, tg @ r.T, mesh.com @ r.T + t, mesh.rho, MU, S)
    assert (q0 > 0).sum() >= 10
    assert np.array_equal(q0 > 0, q1 > 0)
    assert np.abs(q0 - q1).max() <= 1e-9
    fc = tris[q0 > 0]
    lab0, f0 = canonical_features(c.points, c.normals, fc)
    lab1, f1 = canonical_features(c.points @ r.T + t, c.normals @ r.T, fc)
    assert np.array_equal(lab0, lab1)
    _assert_features_close(f1, f0)


@SETTINGS
@given(st.lists(triangles(generic=False), min_size=1, max_size=6), st.permutations(range(3)))
def test_permuting_contacts_leaves_canonical_features_unchanged(tris, order):
    pts = np.concatenate([p for p, _ in tris])
    nrm = np.concatenate([n for _, n in tris])
    triplets = np.arange(len(pts)).reshape(-1, 3)
    lab0, f0 = canonical_features(pts, nrm, triplets)
    lab1, f1 = canonical_features(pts, nrm, triplets[:, list(order)])
    assert np.array_equal(lab0, lab1) and np.array_equal(f0, f1)
    # renumbering the contacts themselves: same vectors, labels mapped through the renumbering
    new_of_old = np.random.default_rng(len(pts)).permutation(len(pts))
    old_of_new = np.argsort(new_of_old)
    lab2, f2 = canonical_features(pts[old_of_new], nrm[old_of_new], new_of_old[triplets])
    assert np.array_equal(f0, f2) and np.array_equal(lab2, new_of_old[lab0])


@pytest.mark.parametrize("k", [2.0, 0.5])
def test_scaling_a_part_by_a_power_of_two_scales_d_exactly(lumpy_mesh, k):
    """With k = 2^j every step is exact: same contacts times k, Q bit-identical, d times k exactly."""
    from gripdesign.engine.contacts import sample_contacts
    from gripdesign.engine.mesh import mesh_from_arrays

    a = lumpy_mesh
    b = mesh_from_arrays(a.vertices * k, a.faces)
    assert b.rho == a.rho * k and np.array_equal(b.com, a.com * k)
    ca, cb = sample_contacts(a, 30, 0), sample_contacts(b, 30, 0)
    assert np.array_equal(cb.points, ca.points * k) and np.array_equal(cb.normals, ca.normals)
    ea = enumerate_fcgs(contact_data(ca.points, ca.normals, ca.tangents, a.com, a.rho, MU, S), 0.1, rho=a.rho)
    eb = enumerate_fcgs(contact_data(cb.points, cb.normals, cb.tangents, b.com, b.rho, MU, S), 0.1, rho=b.rho)
    assert len(ea.triplets) > 0
    assert np.array_equal(ea.triplets, eb.triplets) and np.array_equal(ea.quality, eb.quality)
    la, fa = canonical_features(ca.points, ca.normals, ea.triplets)
    lb, fb = canonical_features(cb.points, cb.normals, eb.triplets)
    assert np.array_equal(la, lb)
    assert np.array_equal(fb[:, 2], fa[:, 2] * k)
    assert np.array_equal(np.delete(fb, 2, axis=1), np.delete(fa, 2, axis=1))


@SETTINGS
@given(st.floats(0.01, 100.0))
def test_scaling_scales_d_only_and_not_q(part_grasps, k):
    mesh, c, tris = part_grasps
    cd0 = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    cd1 = contact_data(c.points * k, c.normals, c.tangents, mesh.com * k, mesh.rho * k, MU, S)
    q0, q1 = triplet_quality(cd0, tris), triplet_quality(cd1, tris)
    assert np.array_equal(q0 > 0, q1 > 0) and np.abs(q0 - q1).max() <= 1e-9
    fc = tris[q0 > 0]
    lab0, f0 = canonical_features(c.points, c.normals, fc)
    lab1, f1 = canonical_features(c.points * k, c.normals, fc)
    assert np.array_equal(lab0, lab1)
    _assert_features_close(f1, f0, d_scale=k)
