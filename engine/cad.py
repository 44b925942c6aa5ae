"""The gripper as CAD primitives: one small CSG tree per solid, for rebuilding it in a CAD system.

engine.fingers builds every finger, slide and palm as a manifold3d solid; alongside, it
records the same solid as a tree of named primitives, so that a CAD system (the FreeCAD
workbench) rebuilds it as exact, editable solids: boxes and cylinders as true primitives,
the beam's hull pieces as convex polyhedra, the palm plate as its exact outline (lines and
arcs) extruded, the pad carved by the parts. docs/freecad.md describes the format and how
FreeCAD uses it. A node is a JSON-ready dict with a "name" and one of:

- "box": [lx, ly, lz] and "placement" P: the box [0, lx] x [0, ly] x [0, lz] of its own frame;
- "cylinder": [radius, height] and P: the base disc centred on the origin, the axis along +z;
- "polyhedron": {"vertices": [[x, y, z], ...], "faces": [[i, j, k, ...], ...]}: a convex
  polyhedron in the gripper frame, each face a planar polygon, counter-clockwise seen from outside;
- "extrusion": {"outline": [segment, ...], "height": h} and P: a closed outline in the z = 0
  plane of its frame extruded along +z; a segment is {"line": [a, b]} or {"arc": [a, m, b]}
  (start, a point on the arc, end; (x, y) mm);
- "fuse": [node, ...]; "cut": [base, tool, ...] (the base minus every tool);
- "carve": base node, with "parts": [{"part": name, "transform": T}]: the base minus each
  named part placed by T (part frame mm -> gripper frame mm).
P and T are 4x4 row-major nested lists (gripper frame, mm). ``evaluate`` turns a tree back into
a Manifold with the exporter's segment counts, so the tests compare it with the solid it
describes. Arrays float64, mm.
"""
from __future__ import annotations

import math

import numpy as np

CARVE_MARGIN = 1.0  # mm: a carve piece keeps what of its part lies within this of the pad's bounding box
PLANE_DIGITS = 9  # hull triangles whose planes (unit normal, offset / scale) agree to this many digits share a face


def placement(rot: np.ndarray, origin) -> list:
    """4x4 row-major nested list [R | t; 0 0 0 1] (rot (3,3), origin (3,))."""
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = origin
    return out.tolist()


def box_node(name: str, local_box, rot: np.ndarray, origin: np.ndarray) -> dict:
    """The node of an axis-aligned box Manifold given in a local frame that (rot (3,3), origin
    (3,)) maps to the gripper frame."""
    lo, hi = np.asarray(local_box.bounding_box(), dtype=np.float64).reshape(2, 3)
    return {"name": name, "box": (hi - lo).tolist(), "placement": placement(rot, rot @ lo + origin)}


def cylinder_node(name: str, radius: float, height: float, rot: np.ndarray, base: np.ndarray) -> dict:
    """A cylinder of `radius` and `height` whose base centre is `base` (3,), axis rot[:, 2]."""
    return {"name": name, "cylinder": [float(radius), float(height)], "placement": placement(rot, base)}


def polyhedron_node(name: str, points: np.ndarray) -> dict:
    """The convex hull of points (n,3) as planar polygon faces: the hull triangles of one facet
    (Qhull gives them the facet's plane, equal to PLANE_DIGITS digits) merged into one polygon."""
    from scipy.spatial import ConvexHull

    pts = np.asarray(points, dtype=np.float64)
    hull = ConvexHull(pts)
    scale = max(1.0, float(np.abs(pts).max()))
    planes = np.round(hull.equations / np.array([1.0, 1.0, 1.0, scale]), PLANE_DIGITS)
    _, group = np.unique(planes, axis=0, return_inverse=True)
    group = np.asarray(group).ravel()
    used = sorted(set(hull.simplices.ravel().tolist()))
    index = {v: k for k, v in enumerate(used)}
    faces = []
    for g in sorted(set(group.tolist()), key=lambda g: int(np.flatnonzero(group == g)[0])):
        members = np.flatnonzero(group == g)
        faces.append([index[v] for v in _ccw(pts, hull.simplices[members], hull.equations[members[0], :3])])
    return {"name": name, "polyhedron": {"vertices": pts[used].tolist(), "faces": faces}}


def _ccw(pts: np.ndarray, simplices: np.ndarray, normal: np.ndarray) -> list[int]:
    """The vertex ids of merged hull triangles, ordered counter-clockwise about the outward normal."""
    if len(simplices) == 1:  # one triangle: orient it
        a, b, c = (int(v) for v in simplices[0])
        turn = np.linalg.det(np.array([pts[b] - pts[a], pts[c] - pts[a], normal]))
        return [a, b, c] if turn > 0 else [a, c, b]
    ids = sorted(set(simplices.ravel().tolist()))
    centre = pts[ids].mean(axis=0)
    e1 = pts[ids[0]] - centre
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(normal, e1)
    rel = pts[ids] - centre
    return [ids[i] for i in np.argsort(np.arctan2(rel @ e2, rel @ e1), kind="stable")]


def extrusion_node(name: str, outline: list, height: float, z0: float) -> dict:
    """The outline (segments, z = 0 plane) extruded `height` mm up from z = z0."""
    return {"name": name, "extrusion": {"outline": outline, "height": float(height)},
            "placement": placement(np.eye(3), [0.0, 0.0, z0])}


def fuse_node(name: str, nodes: list) -> dict:
    return {"name": name, "fuse": list(nodes)}


def cut_node(name: str, base: dict, tools: list) -> dict:
    return {"name": name, "cut": [base, *tools]} if tools else base


def carve_node(name: str, base: dict, parts: list) -> dict:
    """base minus every part of parts [(part name, transform (4,4) part -> gripper)]."""
    if not parts:
        return base
    return {"name": name, "carve": base,
            "parts": [{"part": str(n), "transform": np.asarray(t, dtype=np.float64).tolist()} for n, t in parts]}


# ----------------------------------------------------------------------------- exact outlines

def disc_hull_outline(radius: float, points: np.ndarray) -> list:
    """The boundary of the convex hull of the disc |x| <= radius and points (n,2), counter-
    clockwise, as line and arc segments (module docstring), exact.

    Support function h(t) = max(radius, max_i p_i . u(t)), u(t) = (cos t, sin t): the element
    attaining it changes only where p_i . u = radius (t = phi_i +- acos(radius / |p_i|)) or
    p_i . u = p_j . u (u normal to p_i - p_j); between consecutive such angles one element
    (the circle or a point) supports the hull. Consecutive elements are joined by the segment
    of their common supporting line; the circle's pieces are arcs."""
    r = float(radius)
    pts = [np.asarray(p, dtype=np.float64) for p in np.asarray(points, dtype=np.float64).reshape(-1, 2)]
    pts = [p for p in pts if np.linalg.norm(p) > r * (1.0 + 1e-12)]
    if not pts:
        return [_arc(r, 0.0, math.pi), _arc(r, math.pi, 2.0 * math.pi)]
    runs = _support_runs(r, pts)
    out = []
    for i, (elem, t0, t1) in enumerate(runs):
        if elem < 0:
            out.append(_arc(r, t0, t1))
        nxt, n0, _ = runs[(i + 1) % len(runs)]
        a, b = _boundary(r, pts, elem, t1), _boundary(r, pts, nxt, n0)
        if np.linalg.norm(b - a) > 1e-9:
            out.append({"line": [a.tolist(), b.tolist()]})
    return out


def _support_runs(r: float, pts: list) -> list:
    """[(element, t_start, t_end)] around the circle: element -1 is the disc, i >= 0 point i;
    t_end of one run is t_start of the next (mod 2 pi), t_end > t_start."""
    cuts = []
    for i, p in enumerate(pts):
        phi, half = math.atan2(p[1], p[0]), math.acos(r / np.linalg.norm(p))
        cuts += [phi - half, phi + half]
        for q in pts[i + 1:]:
            d = p - q
            if np.linalg.norm(d) > 1e-12:
                base = math.atan2(d[1], d[0])
                cuts += [base + math.pi / 2, base - math.pi / 2]
    cuts = sorted({round(c % (2 * math.pi), 12) for c in cuts})
    spans = list(zip(cuts, cuts[1:] + [cuts[0] + 2 * math.pi]))
    runs = []
    for t0, t1 in spans:
        mid = (t0 + t1) / 2
        u = np.array([math.cos(mid), math.sin(mid)])
        vals = [float(p @ u) for p in pts]
        elem = -1 if r >= max(vals) else int(np.argmax(vals))
        if runs and runs[-1][0] == elem:
            runs[-1] = (elem, runs[-1][1], t1)
        else:
            runs.append((elem, t0, t1))
    if len(runs) > 1 and runs[0][0] == runs[-1][0]:
        runs[0] = (runs[0][0], runs[-1][1] - 2 * math.pi, runs[0][2])
        runs.pop()
    return runs


def _boundary(r: float, pts: list, elem: int, t: float) -> np.ndarray:
    return r * np.array([math.cos(t), math.sin(t)]) if elem < 0 else pts[elem]


def _arc(r: float, t0: float, t1: float) -> dict:
    at = lambda t: [r * math.cos(t), r * math.sin(t)]  # noqa: E731
    return {"arc": [at(t0), at((t0 + t1) / 2), at(t1)]}


# ----------------------------------------------------------------------------- back to a solid

def outline_polygon(outline: list, segments: int) -> np.ndarray:
    """(n,2) the outline as a polygon, each arc split into ceil(angle / 2 pi x segments) chords."""
    out = []
    for seg in outline:
        if "line" in seg:
            out.append(seg["line"][0])
            continue
        a, m, b = (np.asarray(p, dtype=np.float64) for p in seg["arc"])
        centre, r = _circle(a, m, b)
        t0 = math.atan2(*(a - centre)[::-1])
        sweep = (math.atan2(*(b - centre)[::-1]) - t0) % (2 * math.pi)
        turn = (m - a)[0] * (b - m)[1] - (m - a)[1] * (b - m)[0]
        if turn < 0:
            sweep -= 2 * math.pi
        n = max(1, math.ceil(abs(sweep) / (2 * math.pi) * segments))
        out += [(centre + r * np.array([math.cos(t0 + sweep * k / n), math.sin(t0 + sweep * k / n)])).tolist()
                for k in range(n)]
    return np.asarray(out, dtype=np.float64)


def _circle(a: np.ndarray, m: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the circle through three points (2,)."""
    mat = 2.0 * np.array([m - a, b - a])
    rhs = np.array([m @ m - a @ a, b @ b - a @ a])
    centre = np.linalg.solve(mat, rhs)
    return centre, float(np.linalg.norm(a - centre))


def evaluate(node: dict, parts: dict, segments: int = 48, arc_segments: int = 96):
    """The Manifold a tree describes (parts: {part name: Manifold in its part frame});
    cylinders get `segments` chords, outline arcs arc_segments per full turn."""
    from gripdesign.engine.fingers import cylinder, manifold_module

    m3 = manifold_module()
    at = lambda solid: solid.transform(np.ascontiguousarray(np.asarray(node["placement"])[:3, :4]))  # noqa: E731
    if "box" in node:
        return at(m3.Manifold.cube(node["box"]))
    if "cylinder" in node:
        r, h = node["cylinder"]
        return at(cylinder(h, r, segments))
    if "polyhedron" in node:
        return m3.Manifold.hull_points(np.ascontiguousarray(node["polyhedron"]["vertices"], dtype=np.float64))
    if "extrusion" in node:
        ring = outline_polygon(node["extrusion"]["outline"], arc_segments)
        return at(m3.Manifold.extrude(m3.CrossSection([ring]), node["extrusion"]["height"]))
    if "fuse" in node:
        return m3.Manifold.batch_boolean([evaluate(n, parts, segments, arc_segments) for n in node["fuse"]],
                                         m3.OpType.Add)
    if "cut" in node:
        base, *tools = [evaluate(n, parts, segments, arc_segments) for n in node["cut"]]
        return base - m3.Manifold.batch_boolean(tools, m3.OpType.Add)
    solid = evaluate(node["carve"], parts, segments, arc_segments)
    for entry in node["parts"]:
        solid = solid - parts[entry["part"]].transform(np.ascontiguousarray(np.asarray(entry["transform"])[:3, :4]))
    return solid


def carve_pieces(tree: dict, parts: dict) -> list[tuple[dict, object]]:
    """[(carve entry, piece)] for every carve of a tree: the entry's part (parts: {name:
    Manifold in its part frame}) placed by its transform and cut down to the carved base's
    bounding box grown by CARVE_MARGIN. The base lies inside that box, so base minus the piece
    is base minus the part; a CAD system carves with the small piece instead of the whole part."""
    from gripdesign.engine.fingers import manifold_module

    m3 = manifold_module()
    out = []
    for node in _nodes(tree):
        if "carve" not in node:
            continue
        lo, hi = np.asarray(evaluate(node["carve"], parts).bounding_box(), dtype=np.float64).reshape(2, 3)
        box = m3.Manifold.cube((hi - lo + 2 * CARVE_MARGIN).tolist()).translate((lo - CARVE_MARGIN).tolist())
        for entry in node["parts"]:
            placed = parts[entry["part"]].transform(np.ascontiguousarray(np.asarray(entry["transform"])[:3, :4]))
            out.append((entry, placed ^ box))
    return out


def _nodes(node: dict) -> list[dict]:
    """Every node of a tree, depth first."""
    kids = node.get("fuse") or node.get("cut") or ([node["carve"]] if "carve" in node else [])
    return [node] + [n for kid in kids for n in _nodes(kid)]


def leaves(node: dict) -> list[dict]:
    """The primitive nodes of a tree, depth first."""
    for key in ("fuse", "cut"):
        if key in node:
            return [leaf for n in node[key] for leaf in leaves(n)]
    if "carve" in node:
        return leaves(node["carve"])
    return [node]
