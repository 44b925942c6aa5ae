"""Slow, obviously-right twins of the fast paths in the buildability checks (docs/gripper.md,
"Performance"): each fast path must give the same bits, or the same verdict, as its twin.

- engine.axisgrid.nelder_mead against scipy.optimize.minimize(method="Nelder-Mead") with the
  pose search's options and a stable ordering of ties, on the pose search's own objectives
  and on objectives with plateaus (ties in the simplex ordering);
- the compiled polish (engine/_polish.c) against engine.axisgrid.nelder_mead on both objectives;
- the polish's value-only free-direction objective against the full one: the same angle;
- the whole pose search (compiled polish) with scipy's polish instead, on random designs of 1 to 6 parts, for
  120-deg jaws and for free directions: the same candidate rows, bit for bit;
- the free-direction grid's windowed argmax (engine.axisgrid._grid_window) against the whole
  spin grid, on random, axis-parallel, opposing and repeated normals: the same indices and
  worst angles, bit for bit;
- engine.collide.Swept (a sweep's planes and vertices without its hull) against the exact
  hull of the swept piece: the hull lies inside its planes, and whenever a proof on it says
  "apart" (against convex and concave parts, at gaps down to 1e-6 mm), the exact boolean of
  the hull finds no overlap.
- engine.collide.depth_bound against depth_into (the probe's boolean) on random probes about
  convex and concave parts: never below it.
- engine.gripper._pad_thickness (only the parts a depth bound leaves go through the probe's
  boolean) against the one-bound-for-all rule and against every part's boolean: the same bits.
- engine.palm.flange_phase_for (stops at the first free phase) and flange_bolts_covered against
  the min over every phase and the per-bolt slide frames: the same phase and bolts.
- engine.collide._first_of_each (Convex's plane dedupe) against np.unique(axis=0, return_index=True).
- engine.axisgrid.free_grid and _rank against the per-row np.r_ and Python sort they replace, bit
  for bit; collide.Triangles.moved's box against a fresh Triangles of the moved mesh.
(engine.buildable.judge with every prefilter, Swept and depth_bound included, on against every one off is
tests/test_collide_prefilter.py's twin.)
"""
from __future__ import annotations

import math

import manifold3d as m3
import numpy as np
import pytest
import scipy.optimize._optimize as scipy_optimize
from scipy.optimize import minimize

from gripdesign.engine import _polish, axisgrid, collide, pose as pose_mod
from test_collide_prefilter import _parts, _place, _random_piece

OPTIONS = {"xatol": 1e-9, "fatol": 1e-12, "maxiter": 4000}


class _StableNumpy:
    """numpy, with argsort stable: scipy's Nelder-Mead orders its simplex with np.argsort, whose
    order of ties depends on the CPU (numpy's AVX-512 and AVX2 sorts are not stable); the polish
    orders ties by a stable sort, the same on every machine."""

    def __getattr__(self, name):
        return getattr(np, name)

    @staticmethod
    def argsort(a, *args, **kwargs):
        return np.argsort(a, kind="stable")


def _scipy_polish(func, x0):
    """scipy.optimize.minimize's Nelder-Mead with its simplex ordered by a stable sort."""
    saved, scipy_optimize.np = scipy_optimize.np, _StableNumpy()
    try:
        return minimize(func, x0, method="Nelder-Mead", options=OPTIONS).x
    finally:
        scipy_optimize.np = saved


def _unit(rng, shape):
    v = rng.normal(size=shape)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@pytest.mark.parametrize("seed", range(4))
def test_nelder_mead_is_scipys_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    for trial in range(25):
        m = int(rng.integers(1, 7))
        inward = _unit(rng, (m, 3, 3))
        per_finger = [[tuple(map(float, u)) for u in inward[:, k]] for k in range(3)]
        side = int(rng.choice([1, -1]))
        x0 = np.r_[0.0 if trial % 3 == 0 else rng.uniform(0, 0.8), rng.uniform(0, 6.3), rng.uniform(0, 6.3)]
        offsets = [float(v) for v in rng.uniform(0, 6.3, 3)]
        cases = [(lambda y: axisgrid._free_worst(y, side, inward, per_finger)[0], x0[:2]),
                 (lambda y: axisgrid._objective(y, side, per_finger, offsets), x0),
                 (lambda y: math.floor(4 * (y[0] - 0.3) ** 2 + 3 * abs(y[1] - 1)), x0[:2]),  # plateaus
                 (lambda y: round((y[0] - 1) ** 2 + (y[1] + 2) ** 2 + y[2] ** 2, 2), x0),  # ties
                 (lambda y: 0.0, x0)]  # every vertex ties
        for func, x in cases:
            assert axisgrid.nelder_mead(func, x).tobytes() == _scipy_polish(func, x).tobytes()


def _polish_cases(rng, trials):
    """(side, inward (m,3,3), per_finger, x0 (3,), offsets) of random, repeated, in-plane and
    axis-parallel contact normals, 1 to _polish.MAXM parts."""
    for trial in range(trials):
        m = int(rng.integers(1, _polish.MAXM + 1))
        inward = _unit(rng, (m, 3, 3))
        kind = trial % 5
        if kind == 1:  # near-identical and identical parts
            inward = inward[:1] + (1e-9 if trial % 2 else 0.0) * rng.normal(size=(m, 3, 3))
            inward /= np.linalg.norm(inward, axis=-1, keepdims=True)
        elif kind == 2:  # every normal in the triangle's plane
            inward[..., 2] = 0.0
            inward /= np.linalg.norm(inward, axis=-1, keepdims=True)
        elif kind == 3:  # a normal along the axis at tilt 0 (no in-plane direction)
            inward[0, 0] = (0.0, 0.0, 1.0)
        per_finger = [[tuple(map(float, u)) for u in inward[:, k]] for k in range(3)]
        x0 = np.r_[0.0 if trial % 3 == 0 else rng.uniform(0, 0.8), rng.uniform(0, 6.3), rng.uniform(0, 6.3)]
        yield int(rng.choice([1, -1])), inward, per_finger, x0, [float(v) for v in rng.uniform(0, 6.3, 3)]


@pytest.mark.parametrize("seed", range(4))
def test_the_compiled_polish_is_nelder_mead_bit_for_bit(seed):
    """engine/_polish.c against engine.neldermead.nelder_mead on the pose search's two
    objectives (free directions: the value-only _free_worst; 120-deg jaws: _objective)."""
    rng = np.random.default_rng(100 + seed)
    for side, inward, per_finger, x0, offsets in _polish_cases(rng, 150):
        free = axisgrid.nelder_mead(lambda y: axisgrid._free_worst(y, side, inward, per_finger, True)[0], x0[:2])
        assert axisgrid._polish_of(x0[:2], side, per_finger, None).tobytes() == free.tobytes()
        jaws = axisgrid.nelder_mead(lambda y: axisgrid._objective(y, side, per_finger, offsets), x0)
        assert axisgrid._polish_of(x0, side, per_finger, offsets).tobytes() == jaws.tobytes()


def test_the_compiled_polish_leaves_more_parts_to_python():
    per_finger = [[(0.0, 0.0, 1.0)] * (_polish.MAXM + 1)] * 3
    assert axisgrid._polish_of(np.zeros(2), 1, per_finger, None) is None
    with pytest.raises(ValueError, match="parts"):
        _polish.free((0.0, 0.0), 1, [0.0] * 9 * (_polish.MAXM + 1), _polish.MAXM + 1)


def test_the_polishs_value_only_objective_is_the_full_one():
    rng = np.random.default_rng(3)
    for _ in range(400):
        m = int(rng.integers(1, 5))
        inward = _unit(rng, (m, 3, 3))
        per_finger = [[tuple(map(float, u)) for u in inward[:, k]] for k in range(3)]
        y, side = [float(rng.uniform(0, 0.8)), float(rng.uniform(0, 6.3))], int(rng.choice([1, -1]))
        assert (axisgrid._free_worst(y, side, inward, per_finger, True)[0]
                == axisgrid._free_worst(y, side, inward, per_finger)[0])


@pytest.mark.parametrize("free", [False, True])
def test_pose_search_with_scipys_polish_gives_the_same_rows(free, monkeypatch):
    rng = np.random.default_rng(7 + free)
    runs = []
    for _ in range(12):
        m = int(rng.integers(1, 7))
        base = rng.normal(size=(3, 3)) * 15.0
        pts = base[None] + rng.normal(size=(m, 3, 3))
        nrm = _unit(rng, (3, 3))[None] + 0.3 * rng.normal(size=(m, 3, 3))
        nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
        verts = [np.vstack([p, p[rng.integers(0, 3, 12)] + rng.normal(size=(12, 3))]) for p in pts]
        runs.append((pts, nrm, verts))
    fast = [pose_mod.pose_search(p, n, v, 0.5, math.pi / 2, free) for p, n, v in runs]
    monkeypatch.setattr(axisgrid, "nelder_mead", _scipy_polish)
    monkeypatch.setattr(axisgrid, "COMPILED_POLISH", False)
    slow = [pose_mod.pose_search(p, n, v, 0.5, math.pi / 2, free) for p, n, v in runs]
    for a, b in zip(fast, slow):
        assert len(a.rows) == len(b.rows)
        for ra, rb in zip(a.rows, b.rows):
            assert ra[0] == rb[0] and ra[3] == rb[3] and np.asarray(ra[1]).tobytes() == np.asarray(rb[1]).tobytes()
            assert (ra[2] is None and rb[2] is None) or np.array_equal(ra[2], rb[2])


def _part(name):
    """(Manifold, its hull's vertices (V,3), its collide.Triangles) of a test part."""
    part = _parts()[name]
    verts = collide.vertices(part)
    return part, collide.vertices(part.hull()), collide.Triangles(verts[np.asarray(part.to_mesh64().tri_verts,
                                                                                    dtype=np.int64)])


def _full_grid_free(ua, ub):
    cos = axisgrid._min_over_parts(ua, ub, np.zeros(1))[:, :, 0, :]
    idx = np.argmax(cos, axis=2)
    least = np.take_along_axis(cos, idx[..., None], axis=2)[..., 0].min(axis=1)
    return np.arccos(np.clip(least, -1.0, 1.0)), idx


@pytest.mark.parametrize("seed", range(3))
def test_the_windowed_free_grid_is_the_whole_grid(seed):
    rng = np.random.default_rng(seed)
    windowed = 0
    for trial in range(30):
        m = int(rng.integers(1, 7))
        inward = _unit(rng, (m, 3, 3))
        kind = trial % 5
        if kind == 1:  # near-identical parts
            inward = inward[:1] + 1e-7 * rng.normal(size=(m, 3, 3))
        elif kind == 2:  # a normal along the grid's axis (no in-plane direction)
            inward[0, 0] = [0.0, 0.0, 1.0]
        elif kind == 3:  # opposing normals on one finger
            inward[-1, 1] = -inward[0, 1]
        elif kind == 4:  # on the spin grid exactly
            t = np.radians(rng.integers(0, 360, (m, 3)).astype(float))
            inward = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], axis=-1)
        tilt, azim, axes = axisgrid._grid_axes(int(rng.choice([1, -1])))
        ua, ub = axisgrid._components(inward, axes)
        fast, slow = axisgrid._grid_free(ua, ub), _full_grid_free(ua, ub)
        assert fast[0].tobytes() == slow[0].tobytes() and np.array_equal(fast[1], slow[1])
        windowed += int((~np.isnan(axisgrid._grid_window(ua, ub)[0])).sum())
    assert windowed > 1000  # most rows are decided by the window


def _exact_sweep(piece, a, b):
    return m3.Manifold.batch_hull([piece.translate(list(map(float, a))), piece.translate(list(map(float, b)))])


@pytest.mark.parametrize("name", ["sphere", "concave", "cylinder"])
def test_a_swept_bound_holds_the_sweep_and_proves_only_what_the_boolean_agrees(name):
    part, hull_verts, mesh = _part(name)
    rng = np.random.default_rng(11)
    proven = 0
    for trial in range(120):
        piece = _random_piece(rng)
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        a, b = rng.normal(0.0, 1.0, 3) * (trial % 2), d * rng.uniform(0.5, 40.0)
        gap = [2.0, 0.3, 1e-3, 1e-6, 0.0, -0.5][trial % 6]
        # the sweep placed near the part, then its piece moved back by the same shift
        exact = _place(_exact_sweep(piece, a, b), part, rng, gap)
        shift = np.asarray(exact.bounding_box()[:3]) - np.asarray(_exact_sweep(piece, a, b).bounding_box()[:3])
        piece = piece.translate(list(map(float, shift)))
        exact = _exact_sweep(piece, a, b)
        bound = collide.Swept(collide.Convex(piece), a, b)
        hull = collide.vertices(exact)
        assert ((hull @ bound.normals.T - bound.offsets) <= 1e-9).all()  # the sweep lies in its planes
        for tris in (None, mesh):
            if collide.swept_apart([collide.Convex(piece)], a, b, hull_verts, tris):
                proven += 1
                assert collide.overlap(exact, part) == 0.0
    assert proven >= 20  # the bound decides many of these without the hull


@pytest.mark.parametrize("name", ["sphere", "concave", "cylinder"])
def test_the_depth_bound_is_never_below_the_probes_boolean(name):
    from gripdesign.engine.fingers import pad_disc

    part, hull_verts, mesh = _part(name)
    rng = np.random.default_rng(5)
    decided = 0
    for _ in range(150):
        normal = _unit(rng, 3)
        centre = rng.uniform(-18.0, 18.0, 3)
        radius, length = float(rng.uniform(1.0, 8.0)), float(rng.choice([5.0, 50.0]))
        bound = collide.depth_bound(mesh, hull_verts, centre, normal, radius, length)
        depth = collide.depth_into(pad_disc(centre, normal, radius, length), part, centre, normal)
        assert depth <= bound
        decided += bound < length
    assert decided >= 30


def _slow_pad_thickness(spec, centres, normals, radii, rel, seen):
    """engine.gripper._pad_thickness as it was: one bound over every part, else every part's boolean."""
    from gripdesign.engine.fingers import pad_disc
    from gripdesign.engine.gripper import PAD_PROBE, _thickness_need

    out = np.empty(3)
    for k in range(3):
        reach = max(float(radii[k]), math.hypot(spec.beam_width, spec.beam_thickness) / 2) + spec.clearance
        bound = max(collide.depth_bound(t, h, centres[k], normals[k], reach, PAD_PROBE) for h, t in seen[k])
        if bound < PAD_PROBE and _thickness_need(spec, bound) <= spec.pad_thickness:
            out[k] = min(spec.pad_thickness, spec.pad_thickness_max)
            continue
        probe = pad_disc(centres[k], normals[k], reach, PAD_PROBE)
        depth = max(collide.depth_into(probe, p, centres[k], normals[k]) for p in rel[k])
        out[k] = min(max(_thickness_need(spec, depth), spec.pad_thickness), spec.pad_thickness_max)
    return out


@pytest.mark.parametrize("size", ["6", "8", "12", "16"])
def test_pad_thickness_measuring_only_the_parts_a_bound_leaves_is_the_all_parts_measure(size):
    """A part whose depth bound needs no more than the least thickness is not measured: the same
    thicknesses as the one-bound-for-all rule with every part's boolean behind it, and as every
    part's boolean alone, on three parts (convex and concave) in random places about three pads."""
    from gripdesign.engine.gripper import _pad_thickness
    from gripdesign.store.templates import template_series

    spec = template_series(None, "palm3", size)[0].spec
    base = [_part(n) for n in ("sphere", "concave", "cylinder")]
    rng = np.random.default_rng(int(size))
    kinds = set()
    for _ in range(40):
        shifts = rng.uniform(-40.0, 40.0, (3, 3, 3))  # per finger, per part
        centres, normals = rng.uniform(-10.0, 10.0, (3, 3)), _unit(rng, (3, 3))
        radii = rng.uniform(spec.pad_radius, spec.pad_radius_max, 3)
        rel = [[p.translate(list(map(float, s))) for (p, _, _), s in zip(base, shifts[k])] for k in range(3)]
        seen = [[(h + s, t.moved(s)) for (_, h, t), s in zip(base, shifts[k])] for k in range(3)]
        fast = _pad_thickness(spec, centres, normals, radii, rel, seen)
        assert fast.tobytes() == _slow_pad_thickness(spec, centres, normals, radii, rel, seen).tobytes()
        assert fast.tobytes() == _pad_thickness(spec, centres, normals, radii, rel, None).tobytes()
        kinds.update(float(x) for x in fast)
    assert len(kinds) >= 2  # both the least thickness and grown ones occur


def _slow_flange_bolts_covered(spec, slides, phase):
    """engine.palm.flange_bolts_covered as it was: each slide's frame computed per bolt."""
    p, out = spec.palm, []
    for i in range(p.flange_bolts):
        a = phase + 2 * math.pi * i / p.flange_bolts
        xy = p.flange_pcd / 2 * np.array([math.cos(a), math.sin(a)])
        for s in slides:
            c = s.footprint.mean(axis=0)
            u = (s.footprint[1] - s.footprint[0]) / np.linalg.norm(s.footprint[1] - s.footprint[0])
            v = np.array([-u[1], u[0]])
            half = np.linalg.norm([s.footprint[1] - s.footprint[0], s.footprint[2] - s.footprint[1]], axis=1) / 2
            d = np.abs([(xy - c) @ u, (xy - c) @ v]) - half
            if np.linalg.norm(np.maximum(d, 0.0)) < p.flange_counterbore / 2:
                out.append(i + 1)
                break
    return out


@pytest.mark.parametrize("size", ["6", "12"])
def test_flange_phase_stopping_at_the_first_free_phase_is_the_min_over_every_phase(size):
    """engine.palm.flange_phase_for stops at the first phase with no bolt covered: the same phase as
    min over all 18 phases (first of the fewest), and flange_bolts_covered the same bolts as its
    twin, on random slide footprints, from none covered to several covered at every phase."""
    from types import SimpleNamespace

    from gripdesign.engine import palm
    from gripdesign.store.templates import template_series

    spec = template_series(None, "palm3", size)[0].spec
    rng = np.random.default_rng(7)
    r = spec.palm.flange_pcd / 2
    counts = set()
    for _ in range(200):
        slides = []
        for _ in range(int(rng.integers(1, 4))):
            ang, centre = rng.uniform(0, 2 * math.pi), rng.uniform(-r, r, 2)
            u, hl, hw = np.array([math.cos(ang), math.sin(ang)]), rng.uniform(2, r), rng.uniform(1, r / 2)
            v = np.array([-u[1], u[0]])
            foot = np.array([centre - hl * u - hw * v, centre + hl * u - hw * v, centre + hl * u + hw * v,
                             centre - hl * u + hw * v])
            slides.append(SimpleNamespace(footprint=foot))
        phases = [math.pi / 4 + 2 * math.pi / spec.palm.flange_bolts * j / 18 for j in range(18)]
        for a in phases:
            assert palm.flange_bolts_covered(spec, slides, a) == _slow_flange_bolts_covered(spec, slides, a)
        slow = min(phases, key=lambda a: len(_slow_flange_bolts_covered(spec, slides, a)))
        assert palm.flange_phase_for(spec, slides) == slow
        counts.add(min(len(_slow_flange_bolts_covered(spec, slides, a)) for a in phases))
    assert 0 in counts and max(counts) >= 1


def test_the_convex_pieces_planes_keep_the_first_of_each_as_numpys_unique():
    """collide._first_of_each (Convex's coplanar-triangle dedupe) against np.unique(axis=0,
    return_index=True), on the rounded planes of random boxes, cylinders and hulls (rotated,
    axis-aligned: signed zeros and repeated planes), and on rows with -0.0 against 0.0."""
    rng = np.random.default_rng(11)
    repeated = 0
    for _ in range(150):
        piece = _random_piece(rng) if rng.random() < 0.7 else m3.Manifold.cube(list(rng.uniform(1, 9, 3)))
        mesh = piece.to_mesh64()
        verts = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
        tri = verts[np.asarray(mesh.tri_verts, dtype=np.int64)]
        n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        n /= np.linalg.norm(n, axis=1)[:, None]
        rows = np.round(np.column_stack([n, np.einsum("fc,fc->f", n, tri[:, 0])]), 9)
        slow = np.sort(np.unique(rows, axis=0, return_index=True)[1])
        assert collide._first_of_each(rows) == slow.tolist()
        repeated += len(slow) < len(rows)
    assert repeated >= 50
    signed = np.array([[0.0, 1.0], [-0.0, 1.0], [1.0, -0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 2.0]])
    assert collide._first_of_each(signed) == np.sort(np.unique(signed, axis=0, return_index=True)[1]).tolist()


def _slow_free_grid(inward, alpha, grids):
    """engine.axisgrid.free_grid as it was: each row's x by np.r_, each margin by float()."""
    rows = []
    for side in (1, -1):
        tilt, azim, ua, ub, value, idx = grids[side]
        keep = np.flatnonzero(value < alpha)
        if keep.size == 0:
            continue
        theta = axisgrid._best_directions(ua[keep], ub[keep], axisgrid._SPINS[idx[keep]])
        cos = ua[keep] * np.cos(theta)[:, None, :] + ub[keep] * np.sin(theta)[:, None, :]
        worst = np.arccos(np.clip(cos.min(axis=(1, 2)), -1.0, 1.0))
        rows += [(alpha - float(worst[j]), tilt[e], side, np.r_[tilt[e], azim[e], theta[j]])
                 for j, e in enumerate(keep)]
    rows.sort(key=lambda r: (-round(r[0], 9), r[1]))
    return [(side, x, None, margin) for margin, _, side, x in rows]


def _slow_rank(rows):
    """pose_search's ranking as it was: Python's round on each numpy score, a stable sorted()."""
    score = [round(r[3] - pose_mod.TILT_COST * r[1][0], 9) for r in rows]
    return [rows[i] for i in sorted(range(len(rows)), key=lambda i: -score[i])]


def _same_rows(a, b):
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra[0] == rb[0] and ra[2] is rb[2] and ra[3] == rb[3] and type(ra[3]) is type(rb[3])
        assert np.asarray(ra[1]).tobytes() == np.asarray(rb[1]).tobytes()


@pytest.mark.parametrize("seed", range(3))
def test_the_free_grid_rows_and_their_ranking_are_the_old_ones_bit_for_bit(seed):
    """engine.axisgrid.free_grid (x rows stacked at once) and _rank (numpy's rounding and stable
    argsort) against the per-row np.r_ / Python sorted() they replace, on random designs of
    1 to 5 parts with friction from tight to loose (few to hundreds of grid rows), and on
    rows built to tie (the same margin and tilt: the given order must stay)."""
    rng = np.random.default_rng(seed)
    sizes = []
    for _ in range(12):
        m = int(rng.integers(1, 6))
        inward = _unit(rng, (m, 3, 3))
        inward[:, :, 2] = np.abs(inward[:, :, 2]) * rng.choice([0.0, 1.0])  # some flat, some tilted
        inward = inward / np.linalg.norm(inward, axis=-1, keepdims=True)
        grids = {side: axisgrid.free_side_grid(side, inward) for side in (1, -1)}
        alpha = math.atan(float(rng.uniform(0.3, 3.0)))
        fast, slow = axisgrid.free_grid(inward, alpha, grids), _slow_free_grid(inward, alpha, grids)
        _same_rows(fast, slow)
        sides = [(1, np.r_[float(rng.uniform(0, 0.5)), 0.0, 0.0], None, alpha - 0.1)] * 2
        _same_rows(pose_mod._rank(sides + fast), _slow_rank(sides + slow))
        sizes.append(len(fast))
    tie = [(1, np.r_[0.2, 0.0, 0.0], None, 0.3), (-1, np.r_[0.2, 1.0, 0.0], None, 0.3),
           (1, np.r_[0.0, 0.0, 0.0], None, 0.3 - pose_mod.TILT_COST * 0.2), (1, np.r_[0.3, 0.0, 0.0], None, 0.5)]
    _same_rows(pose_mod._rank(tie), _slow_rank(tie))
    assert max(sizes) >= 50 and min(sizes) <= 5


@pytest.mark.parametrize("name", ["sphere", "concave", "cylinder"])
def test_a_moved_meshs_box_is_the_box_of_the_moved_mesh(name):
    """collide.Triangles.moved moves the whole mesh's box instead of reducing the moved
    triangles' boxes again: the same bits as a fresh Triangles of the moved triangles, for
    shifts from 1e-12 mm to 1e4 mm (where the rounding of x + s matters)."""
    _, _, mesh = _part(name)
    rng = np.random.default_rng(3)
    for _ in range(200):
        shift = rng.normal(size=3) * 10.0 ** rng.uniform(-12, 4, 3)
        fast, slow = mesh.moved(shift), collide.Triangles(mesh.tris + shift)
        for a in ("tris", "lo", "hi", "box_lo", "box_hi"):
            assert getattr(fast, a).tobytes() == getattr(slow, a).tobytes()
        mesh = fast if rng.random() < 0.3 else mesh  # moved copies moved again
