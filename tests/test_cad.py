"""The gripper as CAD primitives (engine/cad.py; design.json "cad"), checked against the solids.

Each CSG tree is evaluated back into a manifold3d solid (engine.cad.evaluate) and compared
with the solid the exporter writes: the same finger within float64 rounding (the trees use
the exporter's segment counts), the palm within its outline's arc discretisation. The exact
outline of the palm (lines and arcs) is compared with a brute-force hull of a densely sampled
circle, and the polyhedra with scipy's hull.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull

from export_cases import cylinder, design_of, moved, prism, sphere
from gripdesign.engine import cad
from gripdesign.engine.fingers import to_manifold
from gripdesign.engine.palm import centric_body, palm_csg, palm_plate
from gripdesign.workflows.writers import build_gripper, cad_document
from gripdesign.store.templates import load_template

MU = 0.6


def _parts(meshes) -> dict:
    return {name: to_manifold(np.asarray(m.vertices), np.asarray(m.faces), name) for name, m in meshes.items()}


def _same_solid(a, b, rel: float) -> None:
    """Equal volumes and a symmetric difference below rel of the volume."""
    vol = b.volume()
    assert a.volume() == pytest.approx(vol, rel=rel)
    assert (a - b).volume() + (b - a).volume() <= rel * vol


@pytest.fixture(scope="module", params=["centric3", "palm3"])
def built(request):
    """A build of each template on two similar round parts (the second in another frame)."""
    template = load_template(request.param)
    design, meshes = design_of([cylinder("a"), moved(prism("b", inradius=19.5), 5)])
    build = build_gripper(design, meshes, template, MU)
    assert all(c["ok"] for c in build.checks.values()), [k for k, c in build.checks.items() if not c["ok"]]
    return template, build, meshes


def test_each_finger_tree_is_the_finger(built):
    template, build, meshes = built
    parts = _parts(meshes)
    carving = [f.csg["fuse"][1] for f in build.fingers if "carve" in f.csg["fuse"][1]]
    assert carving and all({e["part"] for e in c["parts"]} <= set(meshes) for c in carving)
    assert all(c["carve"]["name"] == "pad" for c in carving)  # the pad, carved by the parts it meets
    for f in build.fingers:
        tree = f.csg
        assert json.loads(json.dumps(tree)) == tree  # JSON-ready
        names = [leaf["name"] for leaf in cad.leaves(tree)]
        assert names[0] == "mount block" and names[-1] == "pad" and "neck" in names
        assert names.count("bolt hole 1") == 1 and len([n for n in names if n.startswith("bolt")]) == \
            template.spec.bolt_count
        _same_solid(cad.evaluate(tree, parts), f.solid, 1e-9)


def test_the_body_trees_are_the_body(built):
    template, build, meshes = built
    doc = cad_document(build, template.spec)
    kinds = [b["kind"] for b in doc["body"]]
    if template.kind == "palm":
        assert kinds == ["palm", "slide", "slide", "slide"]
        palm = cad.evaluate(doc["body"][0]["csg"], {})
        _same_solid(palm, build.palm, 2e-3)  # exact arcs (96 chords here) vs the 96-gon hull of the plate
        outline = doc["body"][0]["csg"]["cut"][0]["fuse"][0]["extrusion"]["outline"]
        assert outline and all(("arc" in seg) != ("line" in seg) for seg in outline)
        for slide, node in zip(build.slides, doc["body"][1:]):
            _same_solid(cad.evaluate(node["csg"], {}), slide.solid, 1e-9)
    else:
        assert kinds == ["base jaw", "base jaw", "base jaw", "housing"]
        assert [b.get("finger") for b in doc["body"]] == [1, 2, 3, None]  # a base jaw carries its finger
        jaws = [cad.evaluate(b["csg"], {}) for b in doc["body"][:3]]
        housing = cad.evaluate(doc["body"][3]["csg"], {})
        for f, jaw in zip(build.fingers, jaws):
            lo, hi = np.asarray(jaw.bounding_box()).reshape(2, 3)
            assert hi[2] == pytest.approx(0.0, abs=1e-9)  # the jaw face is the mounting face
            under = f.jaw_frame[:3, 3]  # the mount block's underside centre sits on its jaw
            assert np.allclose((lo + hi)[:2] / 2, under[:2], atol=1e-9)
            assert (jaw ^ f.solid).volume() < 1e-6 and (jaw ^ housing).volume() < 1e-6
        assert np.asarray(housing.bounding_box())[5] == pytest.approx(-template.spec.block_height)


def test_carve_pieces_carve_as_the_whole_parts():
    # the pad faces the mean of a cylinder's and a ball's contact normals: both parts cut into it
    design, meshes = design_of([cylinder("a"), moved(sphere("ball", radius=20), 3)])
    build = build_gripper(design, meshes, load_template("centric3"), MU)
    parts = _parts(meshes)
    removed = 0.0
    for f in build.fingers:
        pieces = cad.carve_pieces(f.csg, parts)
        assert pieces and all(e["part"] in parts for e, _ in pieces)
        pad = cad.evaluate(f.csg["fuse"][1]["carve"], {})
        by_parts, by_pieces = pad, pad
        for e, piece in pieces:
            whole = parts[e["part"]].transform(np.asarray(e["transform"])[:3, :4])
            assert piece.volume() < 0.05 * whole.volume()  # a small piece near the pad
            by_parts, by_pieces = by_parts - whole, by_pieces - piece
        _same_solid(by_pieces, by_parts, 1e-9)
        removed += pad.volume() - by_parts.volume()
    assert removed > 1.0  # mm^3: the spheres really carve the pads


def test_palm_tree_without_slides_is_a_disc_plate():
    spec = load_template("palm3").spec
    openings = np.array([[math.cos(a), math.sin(a), 0.0] for a in np.radians([90, 210, 330])])
    tree = palm_csg(spec, openings)
    assert "cylinder" in tree["cut"][0]["fuse"][0]
    # the plate and spigot are 96-gons in palm_plate and 48-gons here (evaluate's one cylinder count)
    _same_solid(cad.evaluate(tree, {}), palm_plate(spec, openings), 4e-3)


def test_centric_body_without_fingers_is_the_housing():
    spec = load_template("centric3").spec
    (housing,) = centric_body(spec, [])
    assert housing["kind"] == "housing" and housing["csg"]["cylinder"][1] > 0


def _check_outline(radius, points):
    outline = cad.disc_hull_outline(radius, points)
    ends = [np.asarray(s["line"] if "line" in s else s["arc"])[[0, -1]] for s in outline]
    for (_, b), (a, _) in zip(ends, ends[1:] + ends[:1]):
        assert np.allclose(a, b, atol=1e-9)  # closed, each segment starting where the last ended
    for s in outline:
        if "arc" in s:
            for p in s["arc"]:
                assert np.linalg.norm(p) == pytest.approx(radius, rel=1e-12)
    poly = cad.outline_polygon(outline, 20000)
    ring = radius * np.c_[np.cos(np.linspace(0, 2 * np.pi, 20000, endpoint=False)),
                          np.sin(np.linspace(0, 2 * np.pi, 20000, endpoint=False))]
    twin = ConvexHull(np.vstack([ring, np.asarray(points, dtype=np.float64).reshape(-1, 2)]))
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    assert area > 0  # counter-clockwise
    assert area == pytest.approx(twin.volume, rel=1e-6)
    for p in np.asarray(points, dtype=np.float64).reshape(-1, 2):  # every point on or inside it
        assert (twin.equations[:, :2] @ p + twin.equations[:, 2]).max() < 1e-6


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.integers(min_value=0, max_value=10_000), st.integers(min_value=1, max_value=12))
def test_disc_hull_outline_is_the_hull_of_disc_and_points(seed, n):
    rng = np.random.default_rng(seed)
    radius = float(rng.uniform(5, 40))
    points = rng.normal(scale=radius * rng.uniform(0.3, 2.0), size=(n, 2))
    _check_outline(radius, points)


def test_disc_hull_outline_edge_cases():
    _check_outline(10.0, np.zeros((0, 2)))  # the circle alone: two arcs
    assert len(cad.disc_hull_outline(10.0, [[1.0, 2.0]])) == 2  # a point inside changes nothing
    _check_outline(10.0, [[30.0, 0.0], [30.0, 0.0], [0.0, 10.0]])  # repeated point, a point on the circle
    _check_outline(10.0, [[20.0, -20.0], [20.0, 20.0], [-20.0, 20.0], [-20.0, -20.0]])  # no arc left
    assert all("line" in s for s in cad.disc_hull_outline(10.0, [[20, -20], [20, 20], [-20, 20], [-20, -20]]))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(st.integers(min_value=0, max_value=10_000))
def test_polyhedron_faces_are_planar_outward_and_close(seed):
    rng = np.random.default_rng(seed)
    ring = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    pts = np.vstack([rng.normal(size=(8, 3)) * 5, np.c_[3 * np.cos(ring), 3 * np.sin(ring), np.full(24, 30.0)]])
    node = cad.polyhedron_node("piece", pts)
    verts = np.asarray(node["polyhedron"]["vertices"])
    faces = node["polyhedron"]["faces"]
    centre = verts.mean(axis=0)
    volume, edges = 0.0, set()
    for face in faces:
        p = verts[face]
        normal = sum(np.cross(p[i], p[(i + 1) % len(p)]) for i in range(len(p)))  # Newell: area-weighted
        unit = normal / np.linalg.norm(normal)
        assert np.abs((p - p[0]) @ unit).max() < 1e-9  # planar
        assert (p[0] - centre) @ unit > 0  # counter-clockwise seen from outside
        volume += p[0] @ normal / 6.0
        edges |= {tuple(sorted((face[i], face[(i + 1) % len(face)]))) for i in range(len(face))}
    assert len(verts) - len(edges) + len(faces) == 2  # Euler: a closed polyhedron
    assert volume == pytest.approx(ConvexHull(pts).volume, rel=1e-9)
    ring_face = [f for f in faces if np.allclose(verts[f][:, 2], 30.0)]
    assert len(ring_face) == 1 and len(ring_face[0]) == 24  # the 24 coplanar triangles merged into one face
