"""Contact sampling and surface projection (engine/contacts.py)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.distance import pdist

from gripdesign.engine.contacts import (
    closest_on_triangles,
    closest_surface,
    face_normals,
    farthest_points,
    raw_sample,
    sample_contacts,
    tangent_rule,
)
from gripdesign.engine.errors import GripError
from gripdesign.engine.mesh import PartMesh, mesh_from_arrays

FIELDS = ("points", "normals", "tangents", "face_ids")


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def box() -> PartMesh:
    """10 x 20 x 30 mm box centred at (1, 2, 3)."""
    b = trimesh.creation.box((10.0, 20.0, 30.0)).apply_translation([1.0, 2.0, 3.0])
    return mesh_from_arrays(b.vertices, b.faces)


@pytest.fixture(scope="module")
def sphere() -> PartMesh:
    s = trimesh.creation.icosphere(subdivisions=3, radius=10.0)
    return mesh_from_arrays(s.vertices, s.faces)


@pytest.fixture(scope="module")
def lumpy() -> PartMesh:
    """A non-convex, unsymmetric closed mesh: an icosphere with radii 8..12 mm."""
    s = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    r = 10.0 + 2.0 * np.sin(3 * s.vertices[:, 0] + 1) * np.cos(2 * s.vertices[:, 1])
    return mesh_from_arrays(s.vertices * r[:, None], s.faces)


@pytest.fixture(scope="module")
def tetra() -> PartMesh:
    v = [[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [0.0, 10.0, 0.0], [0.0, 0.0, 10.0]]
    return mesh_from_arrays(v, [[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])


def _distance_to_own_face(mesh: PartMesh, c) -> np.ndarray:
    tri = mesh.vertices[mesh.faces[c.face_ids]]
    return np.linalg.norm(closest_on_triangles(c.points, tri) - c.points, axis=1)


def _reference_tangent(mesh: PartMesh, c) -> np.ndarray:
    """The tangent rule (docs/design.md §2) written out independently: unit(e - (e.n) n), e = v1 - v0."""
    f = mesh.faces[c.face_ids]
    e = mesh.vertices[f[:, 1]] - mesh.vertices[f[:, 0]]
    t = e - np.sum(e * c.normals, axis=1, keepdims=True) * c.normals
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def _assert_valid(mesh: PartMesh, c, n: int) -> None:
    assert len(c) == n
    assert c.points.shape == c.normals.shape == c.tangents.shape == (n, 3)
    assert c.face_ids.shape == (n,) and c.face_ids.dtype == np.int64
    assert c.points.dtype == c.normals.dtype == c.tangents.dtype == np.float64
    assert np.all(_distance_to_own_face(mesh, c) <= 1e-9)
    np.testing.assert_allclose(np.linalg.norm(c.normals, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c.tangents, axis=1), 1.0, atol=1e-12)
    assert np.all(np.abs(np.sum(c.normals * c.tangents, axis=1)) <= 1e-12)
    np.testing.assert_allclose(c.tangents, _reference_tangent(mesh, c), atol=1e-12)
    tri = mesh.vertices[mesh.faces[c.face_ids]]
    own = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    np.testing.assert_allclose(c.normals, own / np.linalg.norm(own, axis=1, keepdims=True),
                               atol=1e-12)


# ----------------------------------------------------------------------------- sampling
@pytest.mark.parametrize("n", [3, 10, 257])
def test_exact_count_and_geometry(lumpy, n):
    _assert_valid(lumpy, sample_contacts(lumpy, n, seed=0), n)


def test_box_normals_are_outward_axes(box):
    c = sample_contacts(box, 200, seed=5)
    _assert_valid(box, c, 200)
    half = np.array([5.0, 10.0, 15.0])
    rel = c.points - [1.0, 2.0, 3.0]
    axis = np.argmax(np.abs(rel) / half, axis=1)  # the side each point lies on
    expected = np.zeros((200, 3))
    expected[np.arange(200), axis] = np.sign(rel[np.arange(200), axis])
    np.testing.assert_allclose(c.normals, expected, atol=1e-12)
    np.testing.assert_allclose(np.abs(rel[np.arange(200), axis]), half[axis], atol=1e-9)


def test_sphere_normals_outward(sphere):
    c = sample_contacts(sphere, 300, seed=1)
    _assert_valid(sphere, c, 300)
    radial = c.points / np.linalg.norm(c.points, axis=1, keepdims=True)
    assert np.all(np.sum(c.normals * radial, axis=1) > 0.98)


def test_bitwise_deterministic(lumpy):
    a, b = sample_contacts(lumpy, 100, seed=42), sample_contacts(lumpy, 100, seed=42)
    for name in FIELDS:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()
    other = sample_contacts(lumpy, 100, seed=43)
    assert not np.array_equal(a.points, other.points)


def test_contacts_are_farthest_points_of_the_raw_sample(lumpy):
    n = 50
    c = sample_contacts(lumpy, n, seed=9)
    raw, fid = raw_sample(lumpy, 2000, 9)
    keep = farthest_points(raw, n)
    assert keep[0] == 0
    np.testing.assert_array_equal(c.points, raw[keep])
    np.testing.assert_array_equal(c.face_ids, fid[keep])


def test_spread_beats_the_raw_sample(sphere):
    n = 100
    c = sample_contacts(sphere, n, seed=3)
    raw, _ = raw_sample(sphere, 2000, 3)
    fps_gap, raw_gap = pdist(c.points).min(), pdist(raw[:n]).min()
    assert fps_gap > 3.0 * raw_gap
    assert fps_gap > 0.5 * np.sqrt(4 * np.pi * 100 / n)  # near the ideal spacing on the sphere


def test_farthest_points_greedy_rule():
    pts = np.array([[0.0, 0, 0], [1, 0, 0], [10, 0, 0], [5, 0, 0], [9, 0, 0]])
    np.testing.assert_array_equal(farthest_points(pts, 3), [0, 2, 3])


def test_raw_sample_is_area_weighted(box):
    _, fid = raw_sample(box, 60_000, 11)
    tri = box.vertices[box.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    share = np.bincount(fid, minlength=len(box.faces)) / 60_000
    np.testing.assert_allclose(share, area / area.sum(), atol=0.01)


def test_fewer_faces_than_contacts(tetra):
    c = sample_contacts(tetra, 50, seed=2)
    _assert_valid(tetra, c, 50)
    assert set(c.face_ids.tolist()) == {0, 1, 2, 3}


@pytest.mark.parametrize("n", [2, 0, -5, 3.5, True])
def test_too_few_contacts_refused(tetra, n):
    with pytest.raises(GripError, match="at least|>= 3"):
        sample_contacts(tetra, n, seed=0)


def _rotation(q) -> np.ndarray:
    w, x, y, z = np.asarray(q) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


_coord = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(q=st.tuples(_coord, _coord, _coord, _coord).filter(lambda q: np.linalg.norm(q) > 0.1),
       shift=st.tuples(*[st.floats(-500.0, 500.0, allow_nan=False)] * 3),
       seed=st.integers(0, 2**31 - 1))
def test_rigid_motion_moves_contacts_rigidly(lumpy, q, shift, seed):
    rot, t = _rotation(q), np.asarray(shift)
    moved = mesh_from_arrays(lumpy.vertices @ rot.T + t, lumpy.faces)
    np.testing.assert_array_equal(moved.faces, lumpy.faces)
    a, b = sample_contacts(lumpy, 40, seed), sample_contacts(moved, 40, seed)
    np.testing.assert_array_equal(a.face_ids, b.face_ids)
    np.testing.assert_allclose(b.points, a.points @ rot.T + t, rtol=0, atol=1e-6)
    np.testing.assert_allclose(b.normals, a.normals @ rot.T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.tangents, a.tangents @ rot.T, rtol=0, atol=1e-9)


# ----------------------------------------------------------------------------- rules
def test_face_normals_unit_and_right_handed():
    v = np.array([[0.0, 0, 0], [2, 0, 0], [0, 3, 0], [0, 0, 0]])
    n = face_normals(v, [[0, 1, 2], [0, 2, 1], [0, 3, 1]])
    np.testing.assert_allclose(n, [[0, 0, 1], [0, 0, -1], [0, 0, 0]], atol=0)


def test_tangent_rule_projects_first_edge():
    v = np.array([[0.0, 0, 0], [2, 0, 1], [0, 3, 0]])
    normal = np.array([[0.0, 0.0, 1.0]])  # not the face normal: e has a normal component
    np.testing.assert_allclose(tangent_rule(v, [[0, 1, 2]], [0], normal), [[1, 0, 0]], atol=1e-15)
    along = np.array([[1.0, 0.0, 0.5]]) / np.linalg.norm([1.0, 0.0, 0.5])  # parallel to v1 - v0
    t = tangent_rule(v, [[0, 1, 2]], [0], along)
    assert abs(t @ along[0]) <= 1e-12 and np.linalg.norm(t) == pytest.approx(1.0)


# ----------------------------------------------------------------------------- projection
def test_closest_on_triangles_matches_trimesh():
    rng = np.random.default_rng(4)
    tri = rng.normal(size=(500, 3, 3))
    p = rng.normal(size=(500, 3)) * 2
    ref = trimesh.triangles.closest_point(tri, p)
    np.testing.assert_allclose(closest_on_triangles(p, tri), ref, atol=1e-12)


def test_closest_surface_returns_sampled_points(sphere):
    c = sample_contacts(sphere, 80, seed=6)
    back = closest_surface(sphere, c.points + 0.5 * c.normals)  # convex: projects straight back
    np.testing.assert_allclose(back.points, c.points, atol=1e-9)
    np.testing.assert_array_equal(back.face_ids, c.face_ids)
    _assert_valid(sphere, back, 80)


def test_closest_surface_matches_brute_force(lumpy):
    q = np.random.default_rng(8).normal(size=(60, 3)) * 9.0  # inside and outside
    got = closest_surface(lumpy, q)
    _assert_valid(lumpy, got, 60)
    tri = lumpy.vertices[lumpy.faces]
    for i in range(len(q)):
        d = np.linalg.norm(closest_on_triangles(np.broadcast_to(q[i], (len(tri), 3)), tri) - q[i],
                           axis=1)
        assert np.linalg.norm(got.points[i] - q[i]) == pytest.approx(d.min(), abs=1e-12)
        assert got.face_ids[i] == np.flatnonzero(d <= d.min() + 1e-9)[0]


def test_closest_surface_ties_go_to_lowest_face(box):
    corner = box.vertices[0]
    outside = corner + 3.0 * np.sign(corner - [1.0, 2.0, 3.0])
    got = closest_surface(box, outside[None])
    np.testing.assert_allclose(got.points[0], corner, atol=1e-12)
    assert got.face_ids[0] == np.flatnonzero(np.any(box.faces == 0, axis=1))[0]


def test_closest_surface_deterministic(lumpy):
    q = np.random.default_rng(2).normal(size=(30, 3)) * 15.0
    a, b = closest_surface(lumpy, q), closest_surface(lumpy, q)
    for name in FIELDS:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes()


def _closest_one_at_a_time(mesh, q):
    """The per-point loop closest_surface replaced (its slow twin): each query's candidate faces alone."""
    from gripdesign.engine.contacts import TIE_TOL_MM, _surface_index

    tri, live, centre, radius, vertex_tree, centre_tree = _surface_index(mesh)
    upper = vertex_tree.query(q)[0]
    balls = centre_tree.query_ball_point(q, upper + radius.max() + TIE_TOL_MM)
    pts, faces = np.empty_like(q), np.empty(len(q), dtype=np.int64)
    for i, cand in enumerate(balls):
        cand = np.asarray(cand, dtype=np.int64)
        near = np.linalg.norm(centre[cand] - q[i], axis=1) - radius[cand] <= upper[i] + TIE_TOL_MM
        ids = live[cand[near]]
        cp = closest_on_triangles(np.broadcast_to(q[i], (len(ids), 3)), tri[ids])
        dist = np.linalg.norm(cp - q[i], axis=1)
        j = int(np.argmin(np.where(dist <= dist.min() + TIE_TOL_MM, ids, np.iinfo(np.int64).max)))
        pts[i], faces[i] = cp[j], ids[j]
    return pts, faces


@pytest.mark.parametrize("pairs", [1, 7, 1 << 18])
def test_closest_surface_batched_equals_one_at_a_time(lumpy, box, monkeypatch, pairs):
    """Every (query, face) pair at once, in batches of any size, gives the loop's points and faces bit for bit."""
    import gripdesign.engine.contacts as contacts

    monkeypatch.setattr(contacts, "CLOSEST_PAIRS", pairs)
    rng = np.random.default_rng(11)
    for mesh, scale in ((lumpy, 9.0), (box, 4.0)):
        q = rng.normal(size=(200, 3)) * scale
        q[:20] = mesh.vertices[rng.integers(0, len(mesh.vertices), 20)]  # on vertices: ties
        got = closest_surface(mesh, q)
        pts, faces = _closest_one_at_a_time(mesh, q)
        assert got.points.tobytes() == pts.tobytes() and (got.face_ids == faces).all()
