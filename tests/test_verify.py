"""engine/verify.py: design triangle, rigid fit, surface projection and Q recomputed.

Q is checked against scipy's Qhull (tests/reference.py), independent of the
engine's exact kernel; a planted false match must fail verification.
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from gripdesign.engine.contacts import closest_surface
from gripdesign.engine.features import canonical_features, features_of
from gripdesign.engine.quality import grasp_quality
from gripdesign.engine.verify import design_triangle, rigid_fit, verify
from gripdesign.engine.wrenches import contact_wrenches
from gripdesign.workflows.solve import Design, Verifier
from gripdesign.store.search import LabelRow, SearchWitness
from reference import qhull_quality

MU, S = 0.6, 5


def _triangle(rng) -> np.ndarray:
    while True:
        p = rng.normal(0.0, 20.0, (3, 3))
        if np.linalg.norm(np.cross(p[1] - p[0], p[2] - p[0])) > 50.0:
            return p


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_design_triangle_has_the_features_edges_and_angles(seed):
    rng = np.random.default_rng(seed)
    p = _triangle(rng)
    u = -np.eye(3)
    f = features_of(p[None], u[None])
    tri = design_triangle(f)[0]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        assert np.linalg.norm(tri[i] - tri[j]) == pytest.approx(np.linalg.norm(p[i] - p[j]), rel=1e-9)
    assert tri[2, 1] > 0 and np.all(tri[:, 2] == 0)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 32 - 1))
def test_rigid_fit_recovers_a_rotation_without_reflection(seed):
    rng = np.random.default_rng(seed)
    src = _triangle(rng)[None]
    rot = Rotation.random(random_state=int(rng.integers(2 ** 31))).as_matrix()
    t = rng.normal(0, 50, 3)
    dst = src @ rot.T + t
    r, t2, rms = rigid_fit(src, dst)
    np.testing.assert_allclose(r[0], rot, atol=1e-9)
    np.testing.assert_allclose(t2[0], t, atol=1e-7)
    assert rms[0] < 1e-8 and np.linalg.det(r[0]) == pytest.approx(1.0)
    tetra = np.concatenate([src[0], [src[0].mean(axis=0) + 10 * np.cross(src[0, 1] - src[0, 0],
                                                                      src[0, 2] - src[0, 0]) / 100]])[None]
    mirrored = tetra * np.array([1.0, 1.0, -1.0])  # a solid's mirror image is no rotation of it
    r, _, rms = rigid_fit(tetra, mirrored)
    assert np.linalg.det(r[0]) == pytest.approx(1.0) and rms[0] > 1e-3


def _good_grasps(mesh, contacts, n=5, q_min=0.1):
    """The first n triplets of the contacts with Q > q_min, their labels and features."""
    c = contacts
    rng = np.random.default_rng(0)
    trip = np.sort(rng.choice(len(c.points), (400, 3)), axis=1)
    trip = trip[(trip[:, 0] < trip[:, 1]) & (trip[:, 1] < trip[:, 2])]
    q = grasp_quality(c.points[trip], c.normals[trip], c.tangents[trip], mesh.com, mesh.rho, MU, S)
    trip = trip[q > q_min][:n]
    labels, feats = canonical_features(c.points, c.normals, trip)
    return labels, feats


def test_verify_at_the_own_contacts_gives_back_the_qhull_q(icosphere_mesh, sampled_contacts):
    c = sampled_contacts(icosphere_mesh, 60)
    labels, feats = _good_grasps(icosphere_mesh, c)
    assert len(labels) == 5
    v = verify(icosphere_mesh, feats, c.points[labels], MU, S)
    np.testing.assert_allclose(v.points, c.points[labels], atol=1e-9)
    assert np.all(v.rms < 1e-9)
    w = contact_wrenches(v.points.reshape(-1, 3), v.normals.reshape(-1, 3), v.tangents.reshape(-1, 3),
                         icosphere_mesh.com, icosphere_mesh.rho, MU, S).reshape(len(labels), 3 * S, 6)
    ref = np.array([qhull_quality(x) for x in w])
    np.testing.assert_allclose(v.q, ref, rtol=1e-6, atol=1e-9)
    assert np.all(v.q > 0.1)


def test_verified_points_lie_on_the_surface_with_its_normals(lumpy_mesh, sampled_contacts):
    c = sampled_contacts(lumpy_mesh, 60)
    labels, feats = _good_grasps(lumpy_mesh, c, n=3)
    f = feats.copy()
    f[:, 2] *= 1.03  # a design 3 % larger than the grasp: fingertips leave the surface, then project back
    v = verify(lumpy_mesh, f, c.points[labels], MU, S)
    again = closest_surface(lumpy_mesh, v.points.reshape(-1, 3))
    np.testing.assert_allclose(again.points, v.points.reshape(-1, 3), atol=1e-9)
    np.testing.assert_allclose(again.normals, v.normals.reshape(-1, 3), atol=1e-9)
    assert np.all(v.rms > 0.01)


@pytest.fixture(scope="module")
def plate_mesh():
    """An 80 x 80 x 10 mm plate centred at the origin: a big flat top face at z = 5."""
    import trimesh

    from gripdesign.engine.mesh import mesh_from_arrays

    b = trimesh.creation.box((80.0, 80.0, 10.0))
    return mesh_from_arrays(b.vertices, b.faces, source="<plate>")


def _flat_copy(feats: np.ndarray) -> np.ndarray:
    """The design triangle of ``feats (1, 9)`` laid flat on the plate's top face, centred: (1, 3, 3)."""
    tri = design_triangle(feats)[0]
    tri -= tri.mean(axis=0)
    tri[:, 2] = 5.0
    return tri[None]


def test_planted_false_match_fails_verification(plate_mesh, sampled_contacts):
    """Stored features claim a good grasp, but the matched contacts lie on one face: Q = 0."""
    c = sampled_contacts(plate_mesh, 80)
    labels, feats = _good_grasps(plate_mesh, c, n=1, q_min=0.02)
    assert len(labels) == 1
    v = verify(plate_mesh, feats, _flat_copy(feats), MU, S)
    assert v.rms[0] < 1e-9  # the triangle fits exactly ...
    assert np.all(np.abs(v.points[0, :, 2] - 5.0) < 1e-9)  # ... onto the top face ...
    assert v.q[0] == 0.0  # ... where three parallel normals hold nothing
    good = verify(plate_mesh, feats, c.points[labels], MU, S)
    assert good.q[0] > 0.02


def _witness(pid_rows: dict, feats: np.ndarray, score=0.3) -> SearchWitness:
    return SearchWitness(0, score, pid_rows, feats.copy(), feats.copy())


def test_verifier_tries_witnesses_until_one_holds_every_part(plate_mesh, sampled_contacts):
    """Witness 1 is a planted false match on part 2; witness 2 holds: the design reports witness 2."""
    c = sampled_contacts(plate_mesh, 80)
    labels, feats = _good_grasps(plate_mesh, c, n=2, q_min=0.02)
    n = len(c.points)
    points = {1: c.points, 2: np.concatenate([c.points, _flat_copy(feats[:1])[0]])}  # ids n..n+2: flat
    good = [tuple(int(x) for x in labels[k]) for k in range(2)]
    w1 = _witness({1: LabelRow(1, 0, 0, good[0], 0.5, feats[0]), 2: LabelRow(2, 9, 0, (n, n + 1, n + 2), 0.5,
                                                                               feats[0])}, feats[:1][0], 0.5)
    w2 = _witness({1: LabelRow(1, 1, 0, good[1], 0.3, feats[1]), 2: LabelRow(2, 1, 0, good[1], 0.3, feats[1])},
                  feats[1])
    project = SimpleNamespace(settings=SimpleNamespace(grasp=SimpleNamespace(mu=MU, cone_sides=S)),
                              mesh=lambda pid: plate_mesh, contacts=lambda pid: SimpleNamespace(points=points[pid]))
    ver = Verifier(project, [{"part_id": 1, "q_part": 0.02}, {"part_id": 2, "q_part": 0.02}])
    d = Design((1, 2), 1, [w1, w2], 2)
    ver.verify([d])
    assert d.tried == 2 and d.holds and d.chosen is w2
    assert d.results[2].covered and d.worst_q > 0.02
    only_bad = Design((1, 2), 1, [w1], 1)
    ver.verify([only_bad])
    assert not only_bad.holds and only_bad.covered == [1]
    assert only_bad.results[2].verified_q == 0.0 and not only_bad.results[2].covered
