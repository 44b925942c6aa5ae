"""The exact kernel at every torque scale (engine.scales) against the per-triplet Qhull oracle.

The kernel (engine._qkernel, engine._qscan) is unchanged: it works on unit edges and
r = (p - c) / L, so a length L runs it with L in place of rho, and "paper" runs it at L = 1 mm
and multiplies Q by sqrt(1 + mu^2) (docs/torque-scales.md). The oracle builds each scale's
wrenches from its definition (tests/reference.py: torque / L with unit edges; the paper's
edges u + mu (cos t1 + sin t2) and undivided torque in N mm) and takes Qhull's hull per
triplet. Checked here, per scale: identical force-closure decisions, |dQ| <= 1e-9 and identical
kept sets, for the exhaustive decisions and for the pruned path (pair scan + remembered
candidates); the pruning bound itself; the remembered candidates; byte-identical pruned vs
exhaustive enumerations; gripper limits in mm at L != rho.

Budget: 100,000 triplets through the oracle for the lengths (four L from 0.05 mm to 2 m, far
below and above the parts' rho, on four parts) and 100,000 for "paper" (the same parts),
each sent to Qhull once (module-scoped cache), ~0.5-1 ms each.
"""
from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from kernel_checks import candidate_values, first_bad
from reference import scaled_reference

from gripdesign.engine import _qkernel as K
from gripdesign.engine import quality
from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.mesh import load_part
from gripdesign.engine.quality import FC_EPS, contact_data, enumerate_fcgs, kept_decisions, pack, triplet_decisions
from gripdesign.engine.scales import PAPER, RHO, TorqueScale, parse_scale, q_ceiling, scaled_quality

MU, S = 0.6, 5
Q_TOL = 1e-9
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
LENGTHS = (0.05, 1.0, 40.0, 2000.0)  # mm: torques far larger and far smaller than on "rho"
N_CONTACTS = 120
PER_LENGTH, PER_PAPER = 6_250, 25_000  # random triplets per part: 4 x 4 x 6,250 and 4 x 25,000
PARTS = ("sphere", "box", "bottle", "banana")


def _mesh(request, name):
    if name == "banana":
        return load_part(EXAMPLES / "banana.stl")
    return request.getfixturevalue({"sphere": "icosphere_mesh", "box": "box_mesh", "bottle": "bottle_mesh"}[name])


def _random_triplets(n: int, m: int, seed: int) -> np.ndarray:
    every = np.array(list(itertools.combinations(range(n), 3)), dtype=np.int64)
    return every[np.sort(np.random.default_rng(seed).choice(len(every), size=m, replace=False))]


class ScaleCase:
    """One part at one torque scale: its kernel data, sorted random triplets and the oracle's Q."""

    def __init__(self, name, mesh, scale: TorqueScale, triplets):
        self.name, self.mesh, self.scale, self.triplets = name, mesh, scale, triplets
        c = sample_contacts(mesh, N_CONTACTS, 0)
        self.contacts = c
        self.k = scale.factor(MU)
        self.cd = contact_data(c.points, c.normals, c.tangents, mesh.com, scale.length(mesh.rho), MU, S)
        setting = scale.setting if scale.kind != "rho" else "rho"
        off = scaled_reference(c.points, c.normals, c.tangents, mesh.com, mesh.rho, MU, S, setting, triplets)
        self.fc_ref = off > FC_EPS * self.k  # force closure: the unit-edge hull's offset > 1e-9
        self.q_ref = np.where(self.fc_ref, off, 0.0)

    def bounds(self) -> list[float]:
        """Kept-set bounds: midway between consecutive distinct oracle values near the 50th and 90th
        percentiles of the force-closure Q (so no Q lies within rounding of a bound), and 0."""
        u = np.unique(self.q_ref[self.fc_ref])
        out = [0.0]
        for quant in (0.5, 0.9):
            i = min(int(quant * len(u)), len(u) - 2)
            out.append(0.5 * (u[i] + u[i + 1]))
        return out


@pytest.fixture(scope="module")
def case(request):
    """case(part, scale) -> ScaleCase, built once per module."""
    cache: dict = {}

    def get(name: str, scale: TorqueScale) -> ScaleCase:
        key = (name, scale)
        if key not in cache:
            m = PER_PAPER if scale.kind == "paper" else PER_LENGTH
            seed = 10 * PARTS.index(name) + (len(LENGTHS) if scale.kind == "paper" else LENGTHS.index(scale.length_mm))
            cache[key] = ScaleCase(name, _mesh(request, name), scale, _random_triplets(N_CONTACTS, m, seed))
        return cache[key]

    return get


SCALES = [TorqueScale("length", L) for L in LENGTHS] + [PAPER]
IDS = [s.label for s in SCALES]


def _bad(case: ScaleCase, bad: np.ndarray, fast: np.ndarray, ref: np.ndarray) -> str:
    return first_bad(f"{case.name} at {case.scale.label}", case.triplets, bad, fast, ref)


def test_oracle_budget():
    assert len(PARTS) * len(LENGTHS) * PER_LENGTH >= 100_000 and len(PARTS) * PER_PAPER >= 100_000


@pytest.mark.parametrize("scale", SCALES, ids=IDS)
@pytest.mark.parametrize("name", PARTS)
def test_quality_matches_the_oracle(case, name, scale):
    """Exact Q at the scale (kernel at L, times the factor) vs Qhull on the scale's own wrenches."""
    c = case(name, scale)
    raw = quality.triplet_quality(c.cd, c.triplets)
    q = scale.scaled(raw, MU)
    assert 0 < c.fc_ref.sum() < len(q)
    fc = raw > FC_EPS
    assert np.array_equal(fc, c.fc_ref), _bad(c, fc != c.fc_ref, q, c.q_ref)
    assert np.all(q[~fc] == 0.0)
    dq = np.abs(q - c.q_ref)
    assert dq.max() <= Q_TOL, _bad(c, dq > Q_TOL, q, c.q_ref)
    # the public helper computes the same numbers from points, normals and tangents
    pts, nrm, tan = (a[c.triplets[:200]] for a in (c.contacts.points, c.contacts.normals, c.contacts.tangents))
    got = scaled_quality(pts, nrm, tan, c.mesh.com, c.mesh.rho, MU, S, scale)
    assert np.array_equal(got, q[:200])


@pytest.mark.parametrize("scale", SCALES, ids=IDS)
@pytest.mark.parametrize("name", PARTS)
def test_kept_sets_match_the_oracle(case, name, scale):
    """The enumeration's two decisions (exhaustive, and pruned: pair scan + remembered candidates)
    keep exactly the oracle's kept set at several bounds, with |dQ| <= 1e-9 on the kept."""
    c = case(name, scale)
    for q in c.bounds():
        keep_ref = c.q_ref > max(q, 0.0) if q > 0 else c.fc_ref
        assert keep_ref.sum() >= 20
        bound = scale.kernel_bound(q, MU)
        val, fc = triplet_decisions(c.cd, c.triplets, bound)
        ex = fc & (val > max(bound, FC_EPS)) & (scale.scaled(val, MU) > q)
        assert np.array_equal(ex, keep_ref), _bad(c, ex != keep_ref, scale.scaled(val, MU), c.q_ref)
        pv = kept_decisions(c.cd, c.triplets, bound)
        pr = (pv > max(bound, FC_EPS)) & (scale.scaled(pv, MU) > q)
        assert np.array_equal(pr, keep_ref), _bad(c, pr != keep_ref, scale.scaled(pv, MU), c.q_ref)
        dq = np.abs(scale.scaled(pv, MU)[pr] - c.q_ref[pr])
        assert dq.max() <= Q_TOL
        assert np.array_equal(pv[pr], val[pr])  # the kept Q is the same bits on both paths


def _cone_bound(cd, tris: np.ndarray) -> np.ndarray:
    """min over c of h_c sin(alpha - beta_c) (engine.quality, rule 2) in r = (p - c) / L units: (m,)."""
    sin_a, cos_a = math.sin(math.atan(MU)), math.cos(math.atan(MU))
    p, u = cd.r[tris], cd.u[tris]
    nrm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    out = np.full(len(tris), np.inf)
    for c in range(3):
        e = np.linalg.norm(p[:, (c + 2) % 3] - p[:, (c + 1) % 3], axis=1)
        slack = sin_a * np.linalg.norm(np.cross(nrm, u[:, c]), axis=1) - cos_a * np.abs(np.einsum("mx,mx->m", nrm, u[:, c]))
        out = np.minimum(out, slack / e)
    return out


@pytest.mark.parametrize("scale", SCALES, ids=IDS)
@pytest.mark.parametrize("name", PARTS)
def test_pruning_bound_holds_at_every_scale(case, name, scale):
    """Rule 2 (cone slack) bounds the unit-edge Q from above for any L: the proof uses
    |A| = sqrt(1 + |e x r_a|^2) >= 1 and nothing about |r| (torque arms may exceed 1)."""
    c = case(name, scale)
    bound = _cone_bound(c.cd, c.triplets)
    q_unit = c.q_ref / c.k
    fc = c.fc_ref
    if scale.length(c.mesh.rho) < 0.5 * c.mesh.rho:
        assert np.abs(c.cd.r).max() > 1.5  # torque arms beyond 1 are exercised
    assert np.all(q_unit[fc] <= bound[fc] * (1.0 + 1e-9) + 1e-12), f"{name} at {scale.label}: bound below Q"


@pytest.mark.parametrize("scale", [SCALES[0], SCALES[-2], PAPER], ids=["0.05 mm", "2000 mm", "paper"])
def test_remembered_candidates_hold_at_every_scale(case, scale):
    """Each candidate alone bounds Q from above (the remembered-candidate rule v >= Q), at torque
    arms far above and below 1, and a remembered candidate below the stop decides as the loop does."""
    c = case("box", scale)
    rows = np.concatenate([np.flatnonzero(c.fc_ref)[:40], np.flatnonzero(~c.fc_ref)[:10]])
    tris = c.triplets[rows]
    one = candidate_values(c.cd, tris)
    q_unit = c.q_ref[rows] / c.k
    fc = c.fc_ref[rows]
    assert np.all(one[fc] >= q_unit[fc, None] - Q_TOL)
    ru, fv, ft, ck, cos_a, _ = pack(c.cd)
    for r, t in enumerate(tris):
        s3, ss, tri = quality._block_scratch(S)
        tri[:3] = t
        full = K.triplet_q(tri, ru, fv, ft, ck, cos_a, -np.inf, s3, ss, False)
        pp = min(K._poly_poly(np.asarray(t, dtype=np.int64), ru, fv, p) for p in range(3))
        assert min(pp, one[r].min()) == pytest.approx(full, rel=1e-14, abs=1e-15)
        for h in np.flatnonzero(np.isfinite(one[r]) & (one[r] > FC_EPS))[:6]:
            stop = one[r, h] * (1.0 + 2e-12)
            s3, ss, tri = quality._block_scratch(S)
            tri[:3] = t
            tri[K.HINTS] = h
            assert K.triplet_q(tri, ru, fv, ft, ck, cos_a, stop, s3, ss, True) <= stop


@pytest.mark.parametrize("scale", [TorqueScale("length", 1.0), TorqueScale("length", 2000.0), PAPER],
                         ids=["1 mm", "2000 mm", "paper"])
@pytest.mark.parametrize("name", ["box", "banana"])
def test_pruned_enumeration_equals_exhaustive_at_every_scale(request, name, scale):
    """All C(120, 3) triplets: the pruned enumeration keeps byte for byte what the exhaustive one keeps."""
    mesh = _mesh(request, name)
    c = sample_contacts(mesh, N_CONTACTS, 0)
    cd = contact_data(c.points, c.normals, c.tangents, mesh.com, scale.length(mesh.rho), MU, S)
    q = {"paper": 0.3, 1.0: 0.2}.get(scale.setting, 0.0005)
    bound = scale.kernel_bound(q, MU)
    fast = enumerate_fcgs(cd, bound, rho=scale.length(mesh.rho), workers=2)
    full = enumerate_fcgs(cd, bound, rho=scale.length(mesh.rho), workers=2, count_fc=True)
    assert full.n_fc > len(full.quality) > 20
    assert fast.triplets.tobytes() == full.triplets.tobytes() and fast.quality.tobytes() == full.quality.tobytes()


def test_gripper_limits_are_in_mm_at_any_length(box_mesh, sampled_contacts):
    """max_span_mm / min_spacing_mm prune by edge lengths in mm whatever the torque length."""
    c = sampled_contacts(box_mesh, 60, 0)
    tris = np.array(list(itertools.combinations(range(60), 3)))
    p = c.points[tris]
    edges = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)
    span, spacing = float(np.quantile(edges.max(axis=1), 0.7)) + 1e-7, float(np.quantile(edges.min(axis=1), 0.2)) + 1e-7
    inside = (edges.max(axis=1) <= span) & (edges.min(axis=1) >= spacing)
    for L in (0.05, 2000.0):
        cd = contact_data(c.points, c.normals, c.tangents, box_mesh.com, L, MU, S)
        val, fc = triplet_decisions(cd, tris, FC_EPS)
        en = enumerate_fcgs(cd, FC_EPS, max_span_mm=span, min_spacing_mm=spacing, rho=L, workers=2)
        keep = inside & fc & (val > FC_EPS)
        assert keep.sum() > 0 and (fc & ~inside).sum() > 0
        assert np.array_equal(en.triplets, tris[keep].astype(np.int32))


def test_paper_q_is_the_unit_edge_q_at_1mm_times_sqrt_1_plus_mu2(case):
    """Q_paper = sqrt(1 + mu^2) Q(unit edges, L = 1 mm): the oracle on the paper's literal wrenches
    against the oracle on unit edges at L = 1 mm (the identity the kernel relies on)."""
    c = case("banana", PAPER)
    cc, tris = c.contacts, c.triplets[:3000]
    unit = scaled_reference(cc.points, cc.normals, cc.tangents, c.mesh.com, c.mesh.rho, MU, S, 1.0, tris)
    fc = unit > FC_EPS
    assert fc.sum() >= 20 and np.array_equal(fc, c.fc_ref[:3000])
    assert np.abs(c.q_ref[:3000][fc] - math.sqrt(1 + MU * MU) * unit[fc]).max() <= 1e-12


def test_parse_scale():
    assert parse_scale("rho") == RHO and parse_scale("paper") == PAPER
    assert parse_scale(25) == TorqueScale("length", 25.0) == parse_scale("25.0 mm")
    assert parse_scale(TorqueScale("length", 0.5).label) == TorqueScale("length", 0.5)
    for bad in ("Rho", "", "25", "mm", True, None, 0, -3.0, float("nan"), float("inf"), 1e7, [1]):
        with pytest.raises(ValueError):
            parse_scale(bad)
    assert TorqueScale("length", 12.5).length(80.0) == 12.5 and RHO.length(80.0) == 80.0 and PAPER.length(80.0) == 1.0
    assert PAPER.factor(0.6) == math.sqrt(1 + 0.6 * 0.6) and RHO.factor(0.6) == 1.0
    assert q_ceiling(RHO, 0.6) == 1.0 and q_ceiling(PAPER, 0.6) == PAPER.factor(0.6)


@pytest.mark.parametrize("scale", SCALES, ids=IDS)
def test_q_never_exceeds_the_ceiling(case, scale):
    c = case("sphere", scale)
    assert c.q_ref.max() <= q_ceiling(scale, MU) and c.q_ref.max() > 0
