"""engine.features.grasp_rows (the fast row builder add-part uses) against its slow twins.

The twins are canonical_features() and labelings() (whole arrays, every step spelled out) and
the FCGS / labelings tables workflows.parts built from them before grasp_rows existed (here, in
_twin_tables). The fast path must give the same bits: labels, features, lengths, grid keys and
the arrow tables, on random and adversarial triplets (exactly symmetric contacts, so tied edge
lengths and the lexicographic rule; near-isosceles triangles; every pass size boundary).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

from gripdesign.engine.features import PASS, canonical_features, grasp_rows, labelings
from gripdesign.engine.grid import cell_indices
from gripdesign.store import schema
from gripdesign.workflows.parts import _table, chunk_tables
from gripdesign.store.settings import Settings


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _twin_tables(contacts, settings, triplets, quality, first_id):
    """workflows.parts.chunk_tables as it was: canonical_features, labelings, cell_indices on whole arrays."""
    labels, feats = canonical_features(contacts.points, contacts.normals, triplets)
    grasp_ids = np.arange(first_id, first_id + len(labels), dtype=np.int64)
    tol = settings.tolerances
    fcgs = _table(schema.FCGS_SCHEMA, grasp_ids, None, labels, quality, feats, None, cell_indices(feats, tol))
    gi, perm, lab, lfeat, lengths = labelings(contacts.points, contacts.normals, triplets, settings.label_margin,
                                              canonical=(labels, feats))
    ltab = _table(schema.LABELS_SCHEMA, grasp_ids[gi], perm, lab, quality[gi], lfeat, lengths, cell_indices(lfeat, tol))
    return fcgs, ltab


def _triplets(n: int, m: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, n, size=(2 * m, 3)), axis=1)
    t = t[(t[:, 0] < t[:, 1]) & (t[:, 1] < t[:, 2])]
    return t[:m]


def _check(points, normals, tris, margin):
    fast = grasp_rows(points, normals, tris, margin, keys=lambda f: cell_indices(f, Settings().tolerances))
    lab, feats = canonical_features(points, normals, tris)
    gi, perm, llab, lfeat, lengths = labelings(points, normals, tris, margin, canonical=(lab, feats))
    assert _same(fast.labels, lab) and _same(fast.features, feats)
    for got, want in ((fast.grasp, gi), (fast.perm, perm), (fast.lab, llab), (fast.lfeat, lfeat),
                      (fast.lengths, lengths)):
        assert _same(got, want)
    assert _same(fast.keys, cell_indices(lfeat, Settings().tolerances))
    assert np.array_equal(fast.canonical, np.flatnonzero(perm == 0)) and len(fast.canonical) == len(tris)
    return fast


@pytest.mark.parametrize("name", ["sphere", "box", "bottle", "lumpy"])
@pytest.mark.parametrize("size", [0, 1, 7, PASS - 1, PASS, PASS + 1, 2 * PASS + 333])
def test_grasp_rows_equal_the_twins(part_meshes, sampled_contacts, name, size):
    c = sampled_contacts(part_meshes[name], 150, 0)
    tris = _triplets(150, size, seed=size)
    assert len(tris) == size
    _check(c.points, c.normals, tris, 0.1)


@pytest.mark.parametrize("margin", [0.0, 0.04, 0.5])
def test_grasp_rows_at_other_margins(part_meshes, sampled_contacts, margin):
    c = sampled_contacts(part_meshes["sphere"], 120, 1)
    _check(c.points, c.normals, _triplets(120, 3 * PASS + 5, seed=3), margin)


def test_grasp_rows_on_exactly_symmetric_contacts(cad_box_contacts):
    """The cube's grid contacts: many triangles with exactly equal edges (the tied path, the
    lexicographic rule, exact ties of the vector), all C(54, 3) triplets."""
    c = cad_box_contacts
    tris = np.array(list(itertools.combinations(range(len(c.points)), 3)))
    p = c.points[tris]
    tris = tris[np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1) > 1e-6]  # kept grasps never
    fast = _check(c.points, c.normals, tris, 0.1)  # have collinear contacts
    p = c.points[tris]
    edges = np.linalg.norm(p - p[:, [1, 2, 0]], axis=2)
    assert (edges[:, 0] == edges[:, 1]).sum() > 500  # real ties
    assert (fast.perm != 0).sum() > len(tris) // 3  # many admissible labelings


def test_grasp_rows_on_near_isosceles_triangles():
    """Triangles whose edges differ by about the 1e-9 tie tolerance and the 10 % margin."""
    rng = np.random.default_rng(5)
    base = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0], [50.0, 86.6025403784, 0.0]])
    pts, nrm = [], []
    for k in range(600):
        jitter = rng.choice([1e-10, 1e-9, 2e-9, 1e-3, 5.0]) * rng.normal(size=(3, 3))
        pts.append(base + jitter)
        n = rng.normal(size=(3, 3))
        nrm.append(n / np.linalg.norm(n, axis=1, keepdims=True))
    pts, nrm = np.concatenate(pts), np.concatenate(nrm)
    tris = np.arange(len(pts)).reshape(-1, 3)
    _check(pts, nrm, tris, 0.1)
    _check(pts, nrm, tris[:, ::-1].copy(), 0.1)  # the same triangles given in another order


@pytest.mark.parametrize("first_id", [0, 12345])
def test_chunk_tables_equal_the_twin_tables(part_meshes, sampled_contacts, first_id):
    c = sampled_contacts(part_meshes["lumpy"], 150, 0)
    tris = _triplets(150, 2 * PASS + 77, seed=9)
    q = np.random.default_rng(1).uniform(0.1, 0.5, len(tris))
    s = Settings()
    fast = chunk_tables(c, s, tris, q, first_id)
    twin = _twin_tables(c, s, tris, q, first_id)
    assert fast[0].equals(twin[0]) and fast[1].equals(twin[1])
    empty = chunk_tables(c, s, tris[:0], q[:0], first_id)
    assert empty[0].num_rows == empty[1].num_rows == 0 and empty[0].schema == schema.FCGS_SCHEMA
