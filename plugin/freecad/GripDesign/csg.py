"""Rebuild a gripdesign CSG tree (design.json "cad") as editable FreeCAD Part features.

A tree (format in docs/freecad.md) names primitives with their placements and sizes, in
the gripper frame, mm.  ``build`` turns it into a feature tree: a box becomes a
``Part::Box``, a cylinder a ``Part::Cylinder`` (exact, not faceted), an extrusion a
``Part::Extrusion`` of its outline (lines and arcs), a convex polyhedron a ``Part::Feature``
with planar polygon faces; a fuse becomes ``Part::MultiFuse`` and a cut ``Part::Cut`` (both
refined, so coplanar faces merge into one), a carve a ``Part::Cut`` of the pad by the parts.
Changing a primitive (a Length, a Radius) and recomputing updates the solid.  Only the
root feature gets the gripper placement; everything below it is in the gripper frame and
hidden (a boolean shows its inputs as its children in the tree).
"""
from GripDesign import GripDesignError
from GripDesign import transforms


def _vec(p):
    import FreeCAD

    return FreeCAD.Vector(*[float(c) for c in (list(p) + [0.0, 0.0])[:3]])


def polyhedron_shape(vertices, faces):
    """A closed Part solid from a convex polyhedron: vertices [[x, y, z]], faces [[i, j, k, ...]]
    (counter-clockwise seen from outside)."""
    import Part

    pts = [_vec(v) for v in vertices]
    shell = Part.Shell([Part.Face(Part.makePolygon([pts[i] for i in face] + [pts[face[0]]])) for face in faces])
    solid = Part.Solid(shell)
    if solid.Volume < 0:
        solid.reverse()
    return solid


def outline_wire(outline):
    """A closed Part wire (z = 0) from line and arc segments {"line": [a, b]} / {"arc": [a, m, b]}."""
    import Part

    edges = []
    for seg in outline:
        if "line" in seg:
            a, b = (_vec(p) for p in seg["line"])
            edges.append(Part.LineSegment(a, b).toShape())
        elif "arc" in seg:
            a, m, b = (_vec(p) for p in seg["arc"])
            edges.append(Part.Arc(a, m, b).toShape())
        else:
            raise GripDesignError("design.json cad: an outline segment is neither a line nor an arc")
    wire = Part.Wire(Part.__sortEdges__(edges))
    if not wire.isClosed():
        raise GripDesignError("design.json cad: an extrusion outline is not closed")
    return wire


class Builder:
    """Adds the features of CSG trees to a document.

    carve_tool(carve entry, FreeCAD.Placement of its transform) -> a document object standing
    for that part there (an App::Link to the part's solid, or the export's piece of it near
    the pad), or None when the part leaves the base as it is.
    Every object made is listed in .made (in creation order).
    """

    def __init__(self, doc, carve_tool):
        self.doc, self.carve_tool, self.made = doc, carve_tool, []

    def _add(self, kind, node, label):
        obj = self.doc.addObject(kind, "GripDesignCsg")
        obj.Label = "%s %s" % (label, node.get("name", kind.split("::")[-1]))
        self.made.append(obj)
        return obj

    def build(self, node, label):
        """The root feature of `node` (placements relative to the gripper frame)."""
        for key in ("box", "cylinder", "polyhedron", "extrusion", "fuse", "cut", "carve"):
            if key in node:
                return getattr(self, "_" + key)(node, label)
        raise GripDesignError("design.json cad: a node has no known primitive or operation (%s)"
                              % ", ".join(sorted(node)))

    def _placement(self, node):
        return transforms.placement(node.get("placement"), "design.json cad placement of %s" % node.get("name"))

    def _box(self, node, label):
        obj = self._add("Part::Box", node, label)
        obj.Length, obj.Width, obj.Height = (float(v) for v in node["box"])
        obj.Placement = self._placement(node)
        return obj

    def _cylinder(self, node, label):
        obj = self._add("Part::Cylinder", node, label)
        obj.Radius, obj.Height = (float(v) for v in node["cylinder"])
        obj.Placement = self._placement(node)
        return obj

    def _polyhedron(self, node, label):
        obj = self._add("Part::Feature", node, label)
        obj.Shape = polyhedron_shape(node["polyhedron"]["vertices"], node["polyhedron"]["faces"])
        return obj

    def _extrusion(self, node, label):
        import FreeCAD

        spec = node["extrusion"]
        profile = self._add("Part::Feature", {"name": node.get("name", "") + " outline"}, label)
        profile.Shape = outline_wire(spec["outline"])
        profile.Placement = self._placement(node)
        obj = self._add("Part::Extrusion", node, label)
        obj.Base = profile
        obj.DirMode = "Custom"
        obj.Dir = profile.Placement.Rotation.multVec(FreeCAD.Vector(0, 0, 1))
        obj.LengthFwd = float(spec["height"])
        obj.Solid = True
        return obj

    def _fuse(self, node, label):
        shapes = [self.build(n, label) for n in node["fuse"]]
        if len(shapes) == 1:
            return shapes[0]
        obj = self._add("Part::MultiFuse", node, label)
        obj.Shapes = shapes
        obj.Refine = True
        return obj

    def _tool(self, objs, node, label):
        if len(objs) == 1:
            return objs[0]
        obj = self._add("Part::MultiFuse", {"name": node.get("name", "") + " tools"}, label)
        obj.Shapes = objs
        return obj

    def _cut(self, node, label):
        base, *tools = node["cut"]
        obj = self._add("Part::Cut", node, label)
        obj.Base = self.build(base, label)
        obj.Tool = self._tool([self.build(n, label) for n in tools], node, label)
        obj.Refine = True
        return obj

    def _carve(self, node, label):
        """((base - part 1) - part 2) - ...: each cut meets only the pad's region (a fused tool
        of whole parts would cost a boolean of the parts with each other)."""
        obj = self.build(node["carve"], label)
        for e in node.get("parts") or []:
            where = transforms.placement(e.get("transform"), "carve transform of part %s" % e.get("part"))
            tool = self.carve_tool(e, where)
            if tool is None:
                continue
            self.made.append(tool)
            cut = self._add("Part::Cut", {"name": "%s by %s" % (node.get("name", "carve"), e["part"])}, label)
            cut.Base, cut.Tool, cut.Refine = obj, tool, True
            obj = cut
        return obj


def hide(objs):
    """Hide objects (the inputs of the booleans) in the 3D view."""
    for obj in objs:
        obj.Visibility = False
