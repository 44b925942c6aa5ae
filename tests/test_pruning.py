"""The pruned enumeration (engine.quality, "Pruning by the bound") against its slow twins.

The default enumeration decides only "Q > q" and drops triplets by an upper bound on Q
(pair_scan_q). These tests check (1) the bound itself, h_c sin(alpha - beta_c) >= Q for every
contact c, on every triplet of several parts against Qhull; (2) that the vectorised scan keeps
every triplet whose numpy bound exceeds q; (3) that the pruned enumeration keeps exactly the
triplets the exhaustive one (count_fc, which decides every triplet) keeps, byte for byte, at
300 contacts on several meshes; (4) that at 2,000 contacts the pruned decision of sampled
triplets equals the per-triplet Qhull twin's, with the gripper limits too.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh
from kernel_checks import candidate_values
from reference import reference_quality

from gripdesign.engine import _qkernel as K
from gripdesign.engine import quality
from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.mesh import load_part, mesh_from_arrays
from gripdesign.engine.quality import FC_EPS, contact_data, enumerate_fcgs, kept_decisions, pack

MU, S = 0.6, 5
SIN_A, COS_A = math.sin(math.atan(MU)), math.cos(math.atan(MU))
Q_TOL = 1e-9
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
BOTTLE_PROFILE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 100.0], [26.0, 115.0], [12.0, 135.0],
                           [10.0, 140.0], [10.0, 170.0], [0.0, 170.0]])  # (radius, z) mm, as tests/bench


def _mesh(name: str):
    if name in ("bottle", "banana", "phone_handset", "bracket"):
        return load_part(EXAMPLES / f"{name}.stl")
    if name == "sphere":
        tm = trimesh.creation.icosphere(subdivisions=3, radius=40.0)
    elif name == "box":
        tm = trimesh.creation.box((60.0, 40.0, 25.0))
        tm.apply_translation([5.0, -3.0, 12.5])
    elif name == "revolved":
        tm = trimesh.creation.revolve(BOTTLE_PROFILE, sections=48)
    else:
        raise ValueError(name)
    return mesh_from_arrays(tm.vertices, tm.faces, source=f"<{name}>")


def _cd(name: str, n: int, seed: int = 0):
    mesh = _mesh(name)
    c = sample_contacts(mesh, n, seed)
    args = (c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
    return mesh, args, contact_data(*args)


def _numpy_bound(cd, tris: np.ndarray) -> np.ndarray:
    """min over c of h_c sin(alpha - beta_c) (rule 2 of the docstring), in numpy: (m,)."""
    p = cd.r[tris]
    u = cd.u[tris]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = np.full(len(tris), np.inf)
    for c in range(3):
        e = np.linalg.norm(p[:, (c + 2) % 3] - p[:, (c + 1) % 3], axis=1)
        slack = (SIN_A * np.linalg.norm(np.cross(nrm, u[:, c]), axis=1)
                 - COS_A * np.abs(np.einsum("mx,mx->m", nrm, u[:, c])))
        out = np.minimum(out, slack / e)
    return out


def _sample(n: int, m: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, n, size=(m * 2, 3)), axis=1)
    t = t[(t[:, 0] < t[:, 1]) & (t[:, 1] < t[:, 2])]
    return np.unique(t, axis=0)[:m]


@pytest.mark.parametrize("name", ["sphere", "box", "revolved", "banana", "bracket"])
def test_bound_is_above_q_on_every_triplet(name):
    """Rule 2's bound is >= the Qhull Q on all C(40, 3) triplets of each part (and on 2,000
    triplets at 400 contacts): the proof's inequality itself, not only at q = 0.1."""
    for n, tris in ((40, np.array(list(itertools.combinations(range(40), 3)))), (400, _sample(400, 2000, 1))):
        _, args, cd = _cd(name, n)
        ref = reference_quality(*args, tris)
        bound = _numpy_bound(cd, tris)
        fc = ref > FC_EPS
        assert fc.sum() > 20
        assert np.all(ref[fc] <= bound[fc] * (1.0 + 1e-9) + 1e-12), f"{name}: bound below Q"


@pytest.mark.parametrize("q", [0.0, 0.05, 0.1, 0.2])
@pytest.mark.parametrize("name", ["sphere", "box", "banana"])
def test_scan_keeps_every_triplet_the_bound_keeps(name, q):
    """pair_scan_q (vectorised) passes every triplet whose numpy bound exceeds q by 1e-9, and
    with q = 0 it is the normal-within-alpha condition."""
    _, _, cd = _cd(name, 60)
    ru, _, _, _, _, sin_a = pack(cd)
    n = ru.shape[0]
    rt, ut = np.ascontiguousarray(ru[:, 0].T), np.ascontiguousarray(ru[:, 1].T)
    lim = K.scan_limits(sin_a, (1.0, 0.0, 0.0))
    ok = np.zeros(n, dtype=np.bool_)
    tris, got = [], []
    for i in range(n):
        for j in range(i + 1, n):
            K.pair_scan_q(i, j, rt, ut, lim, max(q, FC_EPS) * (1.0 - 1e-9), ok)
            tris += [(i, j, k) for k in range(j + 1, n)]
            got.append(ok[j + 1:].copy())
    tris, got = np.array(tris), np.concatenate(got)
    bound = _numpy_bound(cd, tris)
    must = bound > max(q, FC_EPS) * (1.0 + 1e-9) + 1e-12
    assert must.sum() > 0 and not np.any(must & ~got)
    assert got.sum() <= (bound > max(q, FC_EPS) * (1.0 - 1e-6) - 1e-9).sum()  # and it really prunes


@pytest.mark.parametrize("name,n", [("box", 300), ("revolved", 300), ("banana", 300), ("phone_handset", 300),
                                    ("sphere", 160)])
def test_pruned_enumeration_equals_exhaustive(name, n):
    """The default (pruned, kept-only) enumeration keeps byte-for-byte what the exhaustive one
    (every triplet decided, force closure counted) keeps; the sphere has many kept grasps."""
    _, _, cd = _cd(name, n)
    fast = enumerate_fcgs(cd, 0.1, workers=2)
    full = enumerate_fcgs(cd, 0.1, workers=2, count_fc=True)
    assert fast.n_fc is None and full.n_fc > len(full.quality) > 0
    assert fast.triplets.tobytes() == full.triplets.tobytes()
    assert fast.quality.tobytes() == full.quality.tobytes()
    assert fast.n_triplets == full.n_triplets == math.comb(n, 3)


def test_pruned_enumeration_with_limits_and_high_bound_equals_exhaustive():
    """Gripper limits and a raised bound (an external load) prune more; still the same kept set."""
    mesh, _, cd = _cd("banana", 200)
    for q, span, spacing in ((0.25, 0.0, 0.0), (0.1, 120.0, 15.0), (0.02, 90.0, 0.0)):
        fast = enumerate_fcgs(cd, q, span, spacing, rho=mesh.rho, workers=2)
        full = enumerate_fcgs(cd, q, span, spacing, rho=mesh.rho, workers=2, count_fc=True)
        assert fast.triplets.tobytes() == full.triplets.tobytes() and fast.quality.tobytes() == full.quality.tobytes()


@pytest.mark.parametrize("name", ["sphere", "box", "revolved"])
def test_pruned_decisions_at_2000_contacts_equal_qhull(name):
    """Sampled triplets of 2,000-contact parts: kept by the pruned path iff the Qhull twin's
    Q > 0.1 (outside 1e-9 of it), with |dQ| <= 1e-9 on the kept; adversarial extras are the
    kept triplets' neighbours (k +- 1), which share a pair with a kept one."""
    _, args, cd = _cd(name, 2000)
    tris = _sample(2000, 1500, 7)
    vals = kept_decisions(cd, tris, 0.1)
    kept = tris[vals > 0.1]
    near = np.concatenate([kept + [0, 0, 1], kept - [0, 0, 1]])
    near = near[(near[:, 2] > near[:, 1]) & (near[:, 2] < 2000)]
    tris = np.unique(np.concatenate([tris, near[:300]]), axis=0)
    vals = kept_decisions(cd, tris, 0.1)
    ref = reference_quality(*args, tris)
    clear = np.abs(ref - 0.1) > 1e-9
    assert np.array_equal((vals > 0.1)[clear], (ref > 0.1)[clear])
    both = (vals > 0.1) & (ref > 0.1)
    assert both.sum() >= (3 if name != "revolved" else 0)
    assert np.abs(vals[both] - ref[both]).max(initial=0.0) <= Q_TOL


def test_kept_decisions_refuses_unsorted_triplets():
    _, _, cd = _cd("box", 20)
    with pytest.raises(ValueError):
        kept_decisions(cd, np.array([[3, 1, 2]]), 0.1)


def _loop_q(cd, t, stop: float, hints=()) -> float:
    """triplet_q of triplet t down to stop: unhinted, or trying the candidates hints first."""
    ru, fv, ft, ck, cos_a, _ = pack(cd)
    s3, ss, tri = quality._block_scratch(fv.shape[2])
    tri[:3] = t
    tri[K.HINTS:K.HINTS + len(hints)] = hints
    return K.triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss, len(hints) > 0)


@pytest.mark.parametrize("name", ["box", "sphere", "banana"])
def test_remembered_candidates_are_the_loops_candidates(name):
    """Engine.quality, "Remembered candidates": each candidate evaluated alone is an upper bound on
    the Qhull Q (force-closure triplets), the smallest of them is the loop's minimum, and one below
    stop (1 - 1e-12) is never a triplet the loop keeps: tried first, it gives the loop's decision."""
    _, args, cd = _cd(name, 300)
    rng = np.random.default_rng(3)
    tris = _sample(300, 2000, 5)
    vals = kept_decisions(cd, tris, FC_EPS)
    tris = np.concatenate([tris[vals > 0.05][:40], tris[(vals > FC_EPS) & (vals <= 0.05)][:20], tris[:20]])
    one = candidate_values(cd, tris)
    ref = reference_quality(*args, tris)
    fc = ref > FC_EPS
    assert fc.sum() >= 20
    assert np.all(one[fc] >= ref[fc, None] - Q_TOL)
    ru, fv = pack(cd)[:2]
    for r, t in enumerate(tris):
        full = _loop_q(cd, t, -np.inf)
        tri = np.asarray(t, dtype=np.int64)
        pp = min(K._poly_poly(tri, ru, fv, p) for p in range(3))
        assert min(pp, one[r].min()) == pytest.approx(full, rel=1e-14, abs=1e-15)
        for h in rng.permutation(np.flatnonzero(np.isfinite(one[r]) & (one[r] > FC_EPS)))[:12]:
            stop = one[r, h] * (1.0 + 2e-12)
            assert _loop_q(cd, t, stop) <= stop  # the loop alone rejects it too
            assert _loop_q(cd, t, stop, (int(h), 0)) == one[r, h] or pp <= stop  # the remembered one decides


def test_remembered_candidates_are_used():
    """The kept-only decision of a box's triplets in block order fills the list of remembered
    candidates (so the pruned-vs-exhaustive tests above exercise it)."""
    _, _, cd = _cd("box", 120)
    tris = np.array(list(itertools.combinations(range(40), 3)), dtype=np.int64)
    s3, ss, tri = quality._block_scratch(S)
    vals = np.zeros(len(tris))
    quality._kept_many(tris, 0.1, *pack(cd), s3, ss, tri, vals)
    assert np.all(tri[K.HINTS:K.HINTS + K._NHINT] >= 0) and (vals > 0.1).sum() > 0
    assert vals.tobytes() == kept_decisions(cd, tris, 0.1).tobytes()
