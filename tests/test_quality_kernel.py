"""The compiled quality kernel (engine._qkernel) against its slow twins, on what it adds.

engine.quality decides all C(n, 3) triplets with a vectorised pair scan (a looser copy
of the prefilter), the planar force-closure test before the candidate loop, a facet test
that reads three tips per candidate and takes v = +-b / |a| on clean facets, and raw
(uncounted) array views. These tests pin each piece to tests/reference.py (Qhull Q, LP
force closure) on the example parts, trimesh primitives and hand-made adversarial
contacts: identical FC decisions (Q > 1e-9), |dQ| <= 1e-9, identical kept sets, and
byte-identical enumerations for any number of workers. tests/test_quality.py holds the
100k-triplet comparison; this file stays small (qhull costs ~0.5-1 ms per triplet).
"""
from __future__ import annotations

import importlib.machinery
import itertools
import math
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import lp_force_closure, qhull_quality, reference_quality
from scipy.spatial.transform import Rotation

from gripdesign.engine import _qkernel as K
from gripdesign.engine import quality
from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.mesh import load_part, mesh_from_arrays
from gripdesign.engine.quality import (
    FC_EPS,
    contact_data,
    enumerate_fcgs,
    grasp_quality,
    kept_decisions,
    pack,
    triplet_blocks,
    triplet_decisions,
    triplet_quality,
)
from gripdesign.engine.wrenches import contact_wrenches

MU, S = 0.6, 5
ALPHA = math.atan(MU)
Q_TOL = 1e-9
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
EXAMPLE_PARTS = ("bottle", "phone_handset", "banana", "bracket")
N_CONTACTS, N_TRIPLETS = 36, 600  # per part, random triplets through the Qhull twin


def _random_triplets(n: int, m: int, seed: int) -> np.ndarray:
    every = np.array(list(itertools.combinations(range(n), 3)), dtype=np.int64)
    return every[np.sort(np.random.default_rng(seed).choice(len(every), size=min(m, len(every)), replace=False))]


class Part:
    """A mesh's contacts, their ContactData and wrenches (mm, part frame)."""

    def __init__(self, mesh, n: int, seed: int = 0):
        self.mesh = mesh
        self.contacts = sample_contacts(mesh, n, seed)
        c = self.contacts
        self.args = (c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S)
        self.cd = contact_data(*self.args)

    def reference(self, triplets: np.ndarray) -> np.ndarray:
        return reference_quality(*self.args, triplets)


def _primitive(name: str):
    if name == "sphere":
        tm = trimesh.creation.icosphere(subdivisions=2, radius=12.0)
    elif name == "box":
        tm = trimesh.creation.box((20.0, 30.0, 45.0))
    else:
        tm = trimesh.creation.cylinder(radius=9.0, height=40.0, sections=24)
    return mesh_from_arrays(tm.vertices, tm.faces, source=f"<{name}>")


@pytest.fixture(scope="module")
def parts() -> dict[str, Part]:
    out = {name: Part(load_part(EXAMPLES / f"{name}.stl"), N_CONTACTS) for name in EXAMPLE_PARTS}
    out.update({name: Part(_primitive(name), N_CONTACTS) for name in ("sphere", "box", "cylinder")})
    return out


def _assert_matches(fast_q, fc, ref, what: str):
    bad = fc != (ref > FC_EPS)
    assert not bad.any(), f"{what}: FC differs at {np.flatnonzero(bad)[:5]}: {fast_q[bad][:5]} vs {ref[bad][:5]}"
    dq = np.abs(np.where(fc, fast_q, 0.0) - np.where(fc, ref, 0.0))
    assert dq.max(initial=0.0) <= Q_TOL, f"{what}: |dQ| = {dq.max()} at {np.argmax(dq)}"


# ----------------------------------------------------------------------------- Q and decisions vs Qhull
@pytest.mark.parametrize("name", EXAMPLE_PARTS + ("sphere", "box", "cylinder"))
def test_quality_and_decisions_match_qhull(parts, name):
    part = parts[name]
    tris = _random_triplets(N_CONTACTS, N_TRIPLETS, seed=len(name))
    ref = part.reference(tris)
    q = triplet_quality(part.cd, tris)
    _assert_matches(q, q > FC_EPS, ref, f"{name} triplet_quality")
    assert np.all(q[q <= FC_EPS] == 0.0)
    for q_keep in (0.1, 0.03):
        val, fc = triplet_decisions(part.cd, tris, q_keep)
        kept, kept_ref = fc & (val > q_keep), ref > q_keep
        assert np.array_equal(fc, ref > FC_EPS), f"{name} q={q_keep}: FC decisions differ"
        assert np.array_equal(kept, kept_ref), f"{name} q={q_keep}: kept sets differ"
        assert np.abs(val[kept] - ref[kept]).max(initial=0.0) <= Q_TOL
        assert np.all(val[~kept] <= max(q_keep, FC_EPS) + Q_TOL)


@pytest.mark.parametrize("sides", [3, 4, 8])
def test_other_pyramid_side_counts_match_qhull(parts, sides):
    """The facet test's tables (tip e+2, neighbours k-1, k+1) and the planar sections for s != 5."""
    part = parts["sphere"]
    c = part.contacts
    args = (c.points, c.normals, c.tangents, part.mesh.com, part.mesh.rho, MU, sides)
    cd = contact_data(*args)
    tris = _random_triplets(N_CONTACTS, 300, seed=sides)
    ref = reference_quality(*args, tris)
    q = triplet_quality(cd, tris)
    _assert_matches(q, q > FC_EPS, ref, f"s = {sides}")
    val, fc = triplet_decisions(cd, tris, 0.05)
    assert np.array_equal(fc, ref > FC_EPS) and np.array_equal(fc & (val > 0.05), ref > 0.05)
    assert (ref > 0.05).sum() > 10


def test_cases_hold_fc_nonfc_and_kept(parts):
    """Guard against vacuous comparisons: the sampled cases mix FC, non-FC and kept triplets."""
    tris = _random_triplets(N_CONTACTS, N_TRIPLETS, seed=len("sphere"))
    q = triplet_quality(parts["sphere"].cd, tris)
    assert (q > 0.1).sum() > 20 and (q == 0.0).sum() > 20 and ((q > FC_EPS) & (q <= 0.1)).sum() > 20


# ----------------------------------------------------------------------------- adversarial contacts
def _tilted_triangle(tilt: float, spin: float):
    """Three contacts on the triangle (0,0,0), (30,0,0), (10,25,0) mm with inward axes pointing at
    the centroid, tilted out of the plane z = 0 by tilt (rad, contact 0 upwards, 1 and 2 downwards),
    pyramids turned by spin (rad) about their axes: (points, normals, tangents) (3, 3) each."""
    p = np.array([[0.0, 0.0, 0.0], [30.0, 0.0, 0.0], [10.0, 25.0, 0.0]])
    inward = p.mean(axis=0) - p
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    signs = np.array([1.0, -1.0, -1.0])
    u = np.cos(tilt) * inward + (np.sin(tilt) * signs)[:, None] * np.array([0.0, 0.0, 1.0])
    t0 = np.cross(u, [0.0, 0.0, 1.0])
    t0 /= np.linalg.norm(t0, axis=1, keepdims=True)
    t = np.cos(spin) * t0 + np.sin(spin) * np.cross(u, t0)
    return p, -u, t


COM, RHO = np.array([12.0, 8.0, 3.0]), 40.0  # mm, for the hand-made triangles


def _margin(tilt: float, spin: float) -> float:
    """The prefilter's margin (min over the necessary conditions) of _tilted_triangle(tilt, spin)."""
    p, n, t = _tilted_triangle(tilt, spin)
    ru, fv, _, _, _, sin_a = pack(contact_data(p, n, t, COM, RHO, MU, S))
    return K.prefilter(np.array([0, 1, 2]), ru, fv, sin_a, (1.0, 0.0, 0.0), np.zeros((16, 3)))


def _boundary_tilt(spin: float) -> float:
    """The tilt at which some pyramid stops straddling the contact plane (margin 0), by bisection."""
    lo, hi = 0.0, ALPHA
    assert _margin(lo, spin) > 0.0 > _margin(hi, spin)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _margin(mid, spin) > 0.0 else (lo, mid)
    return lo


def _fc_boundary_tilt(spin: float) -> float:
    """The tilt at which the triangle leaves force closure (Q drops to 0), by bisection on Q."""
    def q(tilt):
        return grasp_quality(*(x[None] for x in _tilted_triangle(tilt, spin)), COM, RHO, MU, S)[0]

    lo, hi = 0.0, _boundary_tilt(spin)
    assert q(lo) > 0.01 and q(hi) == 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if q(mid) > FC_EPS else (lo, mid)
    return lo


OFFSETS = (-1e-5, -1e-7, -1e-9, -1e-12, 0.0, 1e-12, 1e-9, 1e-7)  # rad, from the boundary tilt
# the FC edge itself (offset 0) is left out: there our Q is 1e-9 to rounding by construction,
# a tie with the threshold that no implementation breaks the way Qhull does
BOUNDARY_CASES = [(w, o) for w in ("straddle", "fc") for o in OFFSETS if (w, o) != ("fc", 0.0)]


@pytest.mark.parametrize("where,offset", BOUNDARY_CASES)
@pytest.mark.parametrize("spin", [0.0, 0.3, 1.1])
def test_decisions_at_the_boundaries(where, offset, spin):
    """Tilts within 1e-12..1e-5 rad of where a pyramid stops straddling the contact plane (the pair
    scan's and the prefilter's edge) or where the triangle leaves force closure (the planar test's
    edge, Q tiny): FC decisions and Q must still be the twin's."""
    tilt = (_boundary_tilt(spin) if where == "straddle" else _fc_boundary_tilt(spin)) + offset
    p, n, t = _tilted_triangle(tilt, spin)
    q = grasp_quality(p[None], n[None], t[None], COM, RHO, MU, S)
    ref = reference_quality(p, n, t, COM, RHO, MU, S, np.array([[0, 1, 2]]))
    _assert_matches(q, q > FC_EPS, ref, f"{where}{offset:+g} spin {spin}")
    val, fc = triplet_decisions(contact_data(p, n, t, COM, RHO, MU, S), np.array([[0, 1, 2]]), 0.1)
    assert fc[0] == (ref[0] > FC_EPS)
    if abs(ref[0]) > 1e-5:
        assert fc[0] == lp_force_closure(contact_wrenches(p, n, t, COM, RHO, MU, S).reshape(-1, 6))


def test_boundary_cases_are_not_vacuous():
    """Just inside the FC boundary Q is small but positive; past it, and at the straddle edge, 0."""
    def q(tilt):
        return grasp_quality(*(x[None] for x in _tilted_triangle(tilt, 0.3)), COM, RHO, MU, S)[0]

    edge = _fc_boundary_tilt(0.3)
    assert 1e-3 > q(edge - 1e-4) > q(edge - 1e-6) > FC_EPS
    assert q(edge + 1e-7) == 0.0 and q(_boundary_tilt(0.3)) == 0.0 and edge < _boundary_tilt(0.3) - 1e-3


def test_duplicate_and_collinear_contacts_are_not_fc():
    p = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, 0.0], [20.0, 0.0, 0.0], [10.0, 0.0, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    t = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    cd = contact_data(p, n, t, np.zeros(3), 25.0, MU, S)
    tris = np.array([[0, 1, 2], [0, 1, 3], [1, 2, 3]])
    assert np.all(triplet_quality(cd, tris) == 0.0)
    assert enumerate_fcgs(cd, 0.0, workers=1, count_fc=True).n_fc == 0
    assert len(enumerate_fcgs(cd, 0.0, workers=1).quality) == 0


def test_cad_box_grid_matches_qhull(cad_box_contacts, cad_box_mesh):
    """The CAD-symmetric cube (origin exactly on many hull boundaries), every triplet."""
    c = cad_box_contacts
    args = (c.points, c.normals, c.tangents, cad_box_mesh.com, cad_box_mesh.rho, MU, S)
    cd = contact_data(*args)
    tris = np.array(list(itertools.combinations(range(len(c)), 3)), dtype=np.int64)
    tris = tris[:: max(1, len(tris) // 3000)]
    ref = reference_quality(*args, tris)
    q = triplet_quality(cd, tris)
    _assert_matches(q, q > FC_EPS, ref, "cad box")
    val, fc = triplet_decisions(cd, tris, 0.03)
    assert np.array_equal(fc, ref > FC_EPS) and np.array_equal(fc & (val > 0.03), ref > 0.03)


# ----------------------------------------------------------------------------- the pair scan
def _near_collinear_contacts(rng) -> tuple:
    """20 contacts close to one line (offsets 1e-9..1e-3 mm), normals within a few degrees of it."""
    x = np.linspace(-20.0, 20.0, 20)
    off = 10.0 ** rng.uniform(-9, -3, size=(20, 2)) * rng.choice([-1.0, 1.0], size=(20, 2))
    p = np.column_stack([x, off])
    n = rng.normal(size=(20, 3))
    n[:, 0] *= 0.05
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t = np.cross(n, rng.normal(size=3))
    return p, n, t / np.linalg.norm(t, axis=1, keepdims=True)


@pytest.mark.parametrize("case", ["bottle", "sphere", "box", "near_collinear"])
def test_pair_scan_keeps_every_triplet_the_prefilter_keeps(parts, case):
    """pair_scan is a vectorised, looser copy of prefilter: it may keep more, never fewer."""
    if case == "near_collinear":
        p, n, t = _near_collinear_contacts(np.random.default_rng(7))
        cd = contact_data(p, n, t, np.zeros(3), 30.0, MU, S)
    else:
        cd = parts[case].cd
    ru, fv, _, _, _, sin_a = pack(cd)
    nc = ru.shape[0]
    rt, ut = np.ascontiguousarray(ru[:, 0].T), np.ascontiguousarray(ru[:, 1].T)
    s3 = np.zeros((16, 3))
    for span in [(1.0, 0.0, 0.0), (30.0, 40.0, 5.0)]:
        lim = K.scan_limits(sin_a, span)
        ok = np.zeros(nc, dtype=np.bool_)
        kept_scan = kept_pre = 0
        for i in range(nc):
            for j in range(i + 1, nc):
                K.pair_scan(i, j, rt, ut, lim, ok)
                for k in range(j + 1, nc):
                    passes = K.prefilter(np.array([i, j, k]), ru, fv, sin_a, span, s3) >= -K._PREFILTER_SLACK
                    assert ok[k] or not passes, f"scan drops ({i}, {j}, {k}) that the prefilter keeps"
                    kept_scan += bool(ok[k])
                    kept_pre += passes
        assert kept_pre > 0 or case == "near_collinear"
        assert kept_scan >= kept_pre


# ----------------------------------------------------------------------------- the enumeration
def test_enumeration_with_gripper_limits_equals_brute_force(parts):
    part = parts["banana"]
    n = 28
    sub = Part(part.mesh, n, seed=3)
    tris = np.array(list(itertools.combinations(range(n), 3)), dtype=np.int64)
    ref = sub.reference(tris)
    p = sub.contacts.points
    edges = np.stack([np.linalg.norm(p[tris[:, a]] - p[tris[:, b]], axis=1) for a, b in ((0, 1), (1, 2), (0, 2))])
    lo, hi = np.quantile(edges.min(axis=0), 0.2), np.quantile(edges.max(axis=0), 0.8)
    inside = (edges.max(axis=0) <= hi) & (edges.min(axis=0) >= lo)
    for q_keep, count_fc in itertools.product((0.1, 0.02), (True, False)):
        en = enumerate_fcgs(sub.cd, q_keep, max_span_mm=hi, min_spacing_mm=lo, rho=sub.mesh.rho, workers=2,
                            count_fc=count_fc)
        want = tris[inside & (ref > q_keep)]
        assert np.array_equal(en.triplets.astype(np.int64), want)
        assert np.abs(en.quality - ref[inside & (ref > q_keep)]).max(initial=0.0) <= Q_TOL
        assert en.n_fc == (int((inside & (ref > FC_EPS)).sum()) if count_fc else None)
        assert en.n_triplets == len(tris)
    assert 0 < (inside & (ref > 0.02)).sum() < (ref > 0.02).sum()  # the limits really cut


@pytest.mark.parametrize("name", ["sphere", "bottle"])
def test_workers_and_buffers_do_not_change_results(name, monkeypatch):
    """Byte-identical enumerations for 1, 2 and 3 workers over several blocks, and with output
    buffers so small that every block resumes many times (engine.quality._CHUNK)."""
    mesh = _primitive("sphere") if name == "sphere" else load_part(EXAMPLES / "bottle.stl")
    part = Part(mesh, 130)
    assert len(triplet_blocks(130)) >= 2
    runs = [enumerate_fcgs(part.cd, 0.1, workers=w, count_fc=True) for w in (1, 2, 3)]
    monkeypatch.setattr(quality, "_CHUNK", 1)
    runs.append(enumerate_fcgs(part.cd, 0.1, workers=2, count_fc=True))
    runs.append(enumerate_fcgs(part.cd, 0.1, workers=2))  # pruned, small buffers
    for en in runs[1:]:
        assert en.triplets.tobytes() == runs[0].triplets.tobytes()
        assert en.quality.tobytes() == runs[0].quality.tobytes()
        assert en.n_fc in (runs[0].n_fc, None) and en.n_triplets == runs[0].n_triplets
    assert len(runs[0].quality) > 0
    progress = []
    enumerate_fcgs(part.cd, 0.1, workers=2, progress=lambda d, t: progress.append((d, t)))
    assert progress[-1] == (runs[0].n_triplets, runs[0].n_triplets) and progress == sorted(progress)


# ----------------------------------------------------------------------------- invariants
@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1))
def test_q_invariant_under_relabeling_and_rigid_motion(parts, seed):
    """Q does not depend on the order of a triplet's contacts nor on the part's pose (docs/design.md §6)."""
    rng = np.random.default_rng(seed)
    part = parts["sphere" if seed % 2 else "phone_handset"]
    tris = _random_triplets(N_CONTACTS, 300, seed)
    c = part.contacts
    base = triplet_quality(part.cd, tris)
    perm = np.array([rng.permutation(3) for _ in range(len(tris))])
    permuted = np.take_along_axis(tris, perm, axis=1)
    q_perm = triplet_quality(part.cd, permuted)
    rot = Rotation.random(random_state=seed % (2**32 - 1)).as_matrix()
    shift = rng.uniform(-100.0, 100.0, size=3)
    cd_moved = contact_data(c.points @ rot.T + shift, c.normals @ rot.T, c.tangents @ rot.T,
                            part.mesh.com @ rot.T + shift, part.mesh.rho, MU, S)
    q_moved = triplet_quality(cd_moved, tris)
    assert (base > FC_EPS).any()
    for other in (q_perm, q_moved):  # Q = 0 when not FC, so this also pins the FC flags up to 1e-9
        assert np.abs(other - base).max() <= Q_TOL


def test_reference_twins_agree_on_a_clear_grasp():
    """Sanity of the twins themselves on one symmetric, clearly force-closure grasp."""
    p, n, t = _tilted_triangle(0.0, 0.0)
    w = contact_wrenches(p, n, t, p.mean(axis=0), 30.0, MU, S).reshape(-1, 6)
    q = grasp_quality(p[None], n[None], t[None], p.mean(axis=0), 30.0, MU, S)[0]
    assert q > 0.05 and lp_force_closure(w) and abs(q - qhull_quality(w)) <= Q_TOL


# ----------------------------------------------------------------------------- the compiled module
def test_the_kernel_is_the_compiled_extension():
    """engine._qkernel is the C extension `pip install .` builds (no Python fallback exists), running
    its fastest copy for this CPU with the 5-sided copy for s = 5 (engine/_qlayout.h)."""
    assert K.__file__.endswith(tuple(importlib.machinery.EXTENSION_SUFFIXES)), K.__file__
    assert K._kernel() == K._kernels()[-1] and K._kernel().endswith("/s5")
    assert set(K._kernels()) <= {"baseline", "baseline/s5", "avx2", "avx2/s5"}


@pytest.fixture
def select():
    """Run one test on a chosen compiled copy (K._select), restoring the choice after."""
    before = K._kernel()
    yield K._select
    K._select(before)


@pytest.mark.parametrize("name,sides,count_fc", [("sphere", 5, True), ("sphere", 5, False), ("bottle", 5, True),
                                                 ("box", 5, False), ("phone_handset", 4, False),
                                                 ("banana", 6, True)])
def test_every_compiled_copy_gives_the_same_bits(parts, select, name, sides, count_fc):
    """The kernel compiled for the baseline and for AVX2, for any pyramid and for 5 sides
    (engine/_qlayout.h): byte-identical enumerations, decisions and Q, since none contracts into
    fused multiply-adds. Without AVX2 on this CPU the baseline copies alone are compared."""
    mesh = parts[name].mesh
    c = sample_contacts(mesh, 90 if name == "sphere" else 120, 1)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, sides)
    tris = _random_triplets(len(c), 3000, seed=2)
    runs = {}
    for which in K._kernels():
        select(which)
        en = enumerate_fcgs(cd, 0.05, workers=2, count_fc=count_fc)
        val, fc = triplet_decisions(cd, tris, 0.1)
        runs[which] = (en.triplets.tobytes(), en.quality.tobytes(), en.n_fc, val.tobytes(), fc.tobytes(),
                       kept_decisions(cd, tris, 0.1).tobytes())
    first = runs[K._kernels()[0]]
    assert len(runs) >= 2 and all(r == first for r in runs.values()), {k: r == first for k, r in runs.items()}
    assert len(first[1]) > 0


def test_the_kernel_releases_the_gil(parts):
    """While one thread runs a long _decide_block, another runs Python: the main thread gets on
    well before the kernel call ends (a kernel holding the GIL would block it to the end)."""
    part = Part(parts["sphere"].mesh, 160)
    packed, s = pack(part.cd), part.cd.tips.shape[1]
    n = len(part.contacts)
    out_tri, out_q = np.empty((n * n * n // 6, 3), dtype=np.int32), np.empty(n * n * n // 6)
    started, times = threading.Event(), {}

    def kernel():
        started.set()
        times["start"] = time.perf_counter()
        K._decide_block(0, n, 1, *packed, (1.0, 0.0, 0.0), 0.0, True, out_tri, out_q, *quality._block_scratch(s))
        times["end"] = time.perf_counter()

    worker = threading.Thread(target=kernel)
    worker.start()
    started.wait()
    time.sleep(0.001)  # lets the worker enter the kernel (it releases the GIL there)
    times["main"] = time.perf_counter()
    worker.join()
    assert times["end"] - times["start"] > 0.05, "the call is too short to tell"
    assert times["main"] - times["start"] < 0.5 * (times["end"] - times["start"])


def test_bad_arguments_raise_instead_of_reading_out_of_bounds(parts):
    """The module checks dtype, layout, shapes and indices: a clear exception, never a crash."""
    cd = parts["box"].cd
    ru, fv, ft, ck, cos_a, sin_a = pack(cd)
    s3, ss, tri = quality._block_scratch(cd.tips.shape[1])
    n = ru.shape[0]
    with pytest.raises(ValueError, match="sorted"):
        kept_decisions(cd, np.array([[0, 1, n]]), 0.1)
    with pytest.raises(ValueError):
        triplet_quality(cd, np.array([[0, 1, -1]]))
    with pytest.raises(ValueError):
        K._decide_many(np.zeros((2, 3), dtype=np.int64), 0.1, ru, fv, ft, ck, cos_a, sin_a, s3, ss, tri,
                       np.zeros(3), np.zeros(2, dtype=np.bool_))  # out_vals of the wrong length
    with pytest.raises((TypeError, ValueError)):
        K._decide_many(np.zeros((2, 3), dtype=np.int32), 0.1, ru, fv, ft, ck, cos_a, sin_a, s3, ss, tri,
                       np.zeros(2), np.zeros(2, dtype=np.bool_))  # int32 triplets
    with pytest.raises((TypeError, ValueError)):
        K._poly_poly(np.array([0, 1, 2]), np.asfortranarray(np.repeat(ru, 2, axis=2))[:, :, ::2], fv, 0)
    with pytest.raises(ValueError):
        K._decide_block(0, n, 1, ru, fv, ft, ck, cos_a, sin_a, (1.0, 0.0, 0.0), 0.1, False,
                        np.empty((n - 1, 3), dtype=np.int32), np.empty(n - 1), s3, ss, tri)  # cap < n
    with pytest.raises(ValueError):
        K._decide_block(0, n + 1, 1, ru, fv, ft, ck, cos_a, sin_a, (1.0, 0.0, 0.0), 0.1, False,
                        np.empty((n, 3), dtype=np.int32), np.empty(n), s3, ss, tri)  # block past n
    with pytest.raises(ValueError):
        K._pev_one(np.array([0, 1, 2]), ru, fv, ft, ck, cos_a, s3, 6, 0, 0)  # no role assignment 6
    with pytest.raises((TypeError, ValueError)):
        K.triplet_q(np.array([0, 1, 2]), ru, fv, ft, ck, cos_a, 0.1, s3, ss, True)  # tri without its scratch
    bad = tri.copy()
    bad[K.HINTS] = 10 ** 6
    with pytest.raises(ValueError):
        K.triplet_q(bad, ru, fv, ft, ck, cos_a, 0.1, s3, ss, True)  # a remembered candidate out of range
    ro = s3.copy()
    ro.flags.writeable = False
    with pytest.raises((TypeError, ValueError)):
        K._geometry(np.array([0, 1, 2]), ru, ro)  # read-only scratch
    big = np.zeros(48 + 20 * cd.tips.shape[1])  # scratch s3 and ss overlapping in memory
    with pytest.raises(ValueError, match="shares memory"):
        K._e3_one(np.array([0, 1, 2]), ru, fv, ft, ck, big[:48].reshape(16, 3), big[40:40 + ss.size].reshape(ss.shape),
                  0, 0, 0)
