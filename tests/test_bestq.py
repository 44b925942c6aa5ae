"""engine.bestq: the exact best Q over all triplets (rising-bound enumeration) against brute force."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import trimesh
from reference import reference_quality

from gripdesign.engine.bestq import best_grasp, inside_limits, sample_best, sample_triplets
from gripdesign.engine.mesh import mesh_from_arrays
from gripdesign.engine.executors import ThreadExecutor
from gripdesign.engine.quality import FC_EPS, contact_data, triplet_quality

MU, S = 0.6, 5


def _all(n: int) -> np.ndarray:
    return np.array(list(itertools.combinations(range(n), 3)), dtype=np.int64)


def _brute(cd, points, span=0.0, spacing=0.0):
    """(max Q, lexicographically first triplet reaching it) over all triplets inside the limits."""
    tris = _all(cd.tips.shape[0])
    p = points[tris]
    edges = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)
    ok = np.ones(len(tris), dtype=bool)
    if span:
        ok &= edges.max(axis=1) <= span
    if spacing:
        ok &= edges.min(axis=1) >= spacing
    q = np.where(ok, triplet_quality(cd, tris), 0.0)
    r = int(np.argmax(q))
    return (float(q[r]), tris[r]) if q[r] > FC_EPS else (0.0, None)


@pytest.fixture(scope="module")
def slender_mesh():
    """A 10 x 10 x 150 mm bar: slender, so at torque / rho no grasp reaches Q 0.1."""
    tm = trimesh.creation.box((10.0, 10.0, 150.0))
    return mesh_from_arrays(tm.vertices, tm.faces, source="<bar>")


@pytest.mark.parametrize("name", ["sphere", "box", "bottle", "slender", "lumpy"])
def test_best_grasp_is_the_brute_force_maximum(name, part_meshes, slender_mesh, sampled_contacts):
    mesh = slender_mesh if name == "slender" else part_meshes[name]
    c = sampled_contacts(mesh, 45, 0)
    for length in (mesh.rho, 1.0):
        cd = contact_data(c.points, c.normals, c.tangents, mesh.com, length, MU, S)
        want_q, want_t = _brute(cd, c.points)
        got_q, got_t = best_grasp(cd, c.points, rho=length, workers=2)
        assert got_q == want_q and np.array_equal(got_t, want_t), (name, length, got_q, want_q, got_t, want_t)
        # and the Qhull twin agrees on the maximum's value
        ref = reference_quality(c.points, c.normals, c.tangents, mesh.com, length, MU, S, got_t[None])[0]
        assert abs(ref - got_q) <= 1e-9


def test_best_grasp_respects_the_gripper_limits(part_meshes, sampled_contacts):
    mesh = part_meshes["sphere"]
    c = sampled_contacts(mesh, 45, 0)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    free_q, free_t = _brute(cd, c.points)
    p = c.points[free_t]
    span = float(np.linalg.norm(p - p[[1, 2, 0]], axis=1).max()) * 0.9  # excludes the unrestricted best
    for spacing in (0.0, 3.0):
        want = _brute(cd, c.points, span, spacing)
        got = best_grasp(cd, c.points, max_span_mm=span, min_spacing_mm=spacing, rho=mesh.rho, workers=2)
        assert got[0] == want[0] < free_q and np.array_equal(got[1], want[1])


def test_best_grasp_ties_and_workers(part_meshes, sampled_contacts):
    """Every contact twice (ids k and k + 30): every triplet's Q is reached by exact twins, and the
    answer is the lexicographically first of them whatever the number of workers."""
    mesh = part_meshes["lumpy"]
    c = sampled_contacts(mesh, 30, 0)
    p, n, t = (np.concatenate([a, a]) for a in (c.points, c.normals, c.tangents))
    cd = contact_data(p, n, t, mesh.com, mesh.rho, MU, S)
    q = triplet_quality(cd, _all(60))
    assert (q == q.max()).sum() >= 4  # real ties
    want = _brute(cd, p)
    assert np.all(want[1] < 30)
    for workers in (1, 2, 3):
        got = best_grasp(cd, p, rho=mesh.rho, executor=ThreadExecutor(workers))
        assert got[0] == want[0] and np.array_equal(got[1], want[1])


def test_no_force_closure_gives_zero_and_no_triplet(box_mesh):
    """Contacts all on one face: no triplet is in force closure."""
    top = float(box_mesh.vertices[:, 2].max())
    rng = np.random.default_rng(0)
    p = np.column_stack([rng.uniform(-3, 3, 12), rng.uniform(-8, 8, 12), np.full(12, top)])
    n = np.tile([0.0, 0.0, 1.0], (12, 1))
    t = np.tile([1.0, 0.0, 0.0], (12, 1))
    cd = contact_data(p, n, t, box_mesh.com, box_mesh.rho, MU, S)
    assert best_grasp(cd, p, rho=box_mesh.rho, workers=2) == (0.0, None)
    assert sample_best(cd, p) == (0.0, None)


def test_sample_triplets_are_distinct_sorted_and_seeded():
    t = sample_triplets(400, 5000, 3)
    assert len(t) == 5000 and np.all((t[:, 0] < t[:, 1]) & (t[:, 1] < t[:, 2]))
    assert len(np.unique(t, axis=0)) == 5000 and np.array_equal(t, np.unique(t, axis=0))
    assert np.array_equal(t, sample_triplets(400, 5000, 3)) and not np.array_equal(t, sample_triplets(400, 5000, 4))
    assert len(sample_triplets(10, 5000)) == math.comb(10, 3) and len(sample_triplets(2, 10)) == 0


def test_inside_limits_is_conservative():
    p = np.array([[0.0, 0, 0], [10.0, 0, 0], [0.0, 5.0, 0]])
    t = np.array([[0, 1, 2]])
    longest = math.hypot(10.0, 5.0)
    assert inside_limits(p, t, longest * (1 + 1e-6), 0.0)[0] and not inside_limits(p, t, longest, 0.0)[0]
    assert inside_limits(p, t, 0.0, 5.0 * (1 - 1e-6))[0] and not inside_limits(p, t, 0.0, 5.0)[0]


@pytest.mark.parametrize("name", ["box", "slender"])
def test_best_grasp_over_many_groups_of_blocks(name, part_meshes, slender_mesh, sampled_contacts):
    """220 contacts: 1.7 M triplets in several groups of blocks, so the bound rises between groups."""
    from gripdesign.engine.quality import triplet_blocks

    mesh = slender_mesh if name == "slender" else part_meshes[name]
    c = sampled_contacts(mesh, 220, 0)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    assert len(triplet_blocks(220)) > 4  # ThreadExecutor(1) runs 4 blocks per group
    want = _brute(cd, c.points)
    got = best_grasp(cd, c.points, rho=mesh.rho, executor=ThreadExecutor(1))
    assert got[0] == want[0] and np.array_equal(got[1], want[1])
