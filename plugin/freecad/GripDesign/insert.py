"""Insert an exported design (a ``gripdesign export`` folder) into a FreeCAD document.

One group per design ("GripDesign design 3 on Bracket", App::DocumentObjectGroup) holds the
three fingers and a sub-group with the gripper body (the palm and its slides, or a centric
gripper's housing and base jaws).  Each solid is rebuilt from design.json "cad" as an
editable feature tree (GripDesign.csg) and placed at the gripper placement P_part * T^-1;
each finger (and a centric gripper's base jaw under it) is shown closed on the part it is
inserted around: moved from its nominal pose by that part's stroke along its closing
direction (design.json parts[].finger_stroke_mm, jaws[].closing_direction).  A pad is
carved by the parts it was carved by at export: the part solid of the document
when it holds one (an App::Link, so editing the part re-carves the pad), else the part's
mesh from the export.  A finger whose rebuild fails, or whose volume differs from its
exported STL's by more than VOLUME_TOL, is replaced by its STL as a refined solid (coplanar
triangles merged into planar faces), and its Geometry property says why.
"""
import os

from GripDesign import GripDesignError
from GripDesign import csg as _csg
from GripDesign import properties, transforms

#: Largest relative volume difference between a rebuilt finger and its exported STL.
VOLUME_TOL = 0.005
#: Colours in the GUI (r, g, b in 0..1): fingers 1..3, palm or housing, slides or base jaws.
FINGER_COLOURS = ((0.90, 0.55, 0.16), (0.35, 0.70, 0.35), (0.67, 0.39, 0.78))
BODY_COLOURS = {"palm": (0.59, 0.59, 0.59), "housing": (0.43, 0.43, 0.45), "slide": (0.27, 0.29, 0.33),
                "base jaw": (0.27, 0.29, 0.33)}


def mesh_solid(path, refine=True):
    """Part solid of a closed STL (mm): Mesh -> sewn shell -> solid, coplanar faces merged
    (removeSplitter) when refine."""
    import Mesh
    import Part

    if not os.path.isfile(path):
        raise GripDesignError("file missing from the export: " + path)
    mesh = Mesh.Mesh(path)
    if mesh.CountFacets == 0:
        raise GripDesignError("no triangles in " + path)
    shell = Part.Shape()
    shell.makeShapeFromMesh(mesh.Topology, 0.01)
    solid = Part.makeSolid(shell)
    if solid.Volume < 0:
        solid.reverse()
    if refine:
        refined = solid.removeSplitter()
        if refined.isValid() and len(refined.Solids) == 1:
            solid = refined.Solids[0]
    return solid


class CarveTools:
    """The objects that stand for the parts carving a pad (csg.Builder's carve_tool): an
    App::Link to the part's solid in the document (placed by the carve's transform), else the
    export's piece of the part near the pad (carve_<k>_<part>.stl, already in the gripper frame)."""

    def __init__(self, doc, folder, find_part):
        self.doc, self.folder, self.find_part = doc, folder, find_part

    def source(self, name):
        """The document object holding part `name` as one solid, or None."""
        try:
            obj, _ = self.find_part(self.doc, name)
        except GripDesignError:
            return None
        if obj.isDerivedFrom("Mesh::Feature") or getattr(obj, "Shape", None) is None:
            return None
        return obj if len(obj.Shape.Solids) == 1 else None

    def __call__(self, entry, plc):
        name = entry["part"]
        obj = self.source(name)
        if obj is not None:
            tool = self.doc.addObject("App::Link", "GripDesignCarve")
            tool.LinkedObject = obj
            tool.Label = "carve by %s" % obj.Label
            tool.Placement = plc
            return tool
        if "mesh" not in entry:
            raise GripDesignError("design.json names no piece of part '%s' to carve with, and the document has no "
                                  "solid of it" % name)
        if entry["mesh"] is None:  # nothing of the part is near the pad
            return None
        tool = self.doc.addObject("Part::Feature", "GripDesignCarve")
        tool.Shape = mesh_solid(os.path.join(self.folder, entry["mesh"]), refine=False)
        tool.Label = "carve by %s (exported piece)" % name
        return tool


def _finger_entries(data, folder):
    """[(stl path, finger->gripper rows or None)] from design.json 'fingers' (a file name, or
    {stl|file|name, transform} with transform finger STL frame -> gripper frame)."""
    out = []
    for i, entry in enumerate(data["fingers"], 1):
        rows = None
        if isinstance(entry, dict):
            rows = entry.get("transform")
            entry = entry.get("stl") or entry.get("file") or entry.get("name")
        if not isinstance(entry, str):
            raise GripDesignError("design.json finger %d has no file name" % i)
        out.append((os.path.join(folder, entry), rows))
    return out


def _contacts_of(design, name, entry):
    for p in (design or {}).get("parts", []):
        if p.get("part") == name and isinstance(p.get("contacts"), list):
            return p["contacts"]
    return entry.get("contacts") if isinstance(entry.get("contacts"), list) else []


def _stroke(entry, k):
    strokes = entry.get("finger_stroke_mm") or []
    return float(strokes[k - 1]) if len(strokes) >= k else None


def _colour(obj, rgb):
    """Colour a solid in the GUI (after the recompute: a boolean's view takes its inputs' colours)."""
    view = getattr(obj, "ViewObject", None)
    if view is not None and hasattr(view, "ShapeColor"):
        view.ShapeColor = rgb
        view.DiffuseColor = [rgb]


def build_errors():
    """The exceptions a malformed or unbuildable CAD tree raises while it is built."""
    import FreeCAD
    import Part

    return (GripDesignError, KeyError, TypeError, ValueError, IndexError, Part.OCCError, FreeCAD.Base.FreeCADError)


class _Solid:
    """One solid being inserted: its root feature and the objects made for it. A tree that
    cannot be built leaves nothing behind and raises GripDesignError naming why."""

    def __init__(self, builder, node, label, grip):
        start = len(builder.made)
        try:
            self.root = builder.build(node, label)
        except build_errors() as exc:
            for obj in reversed(builder.made[start:]):
                builder.doc.removeObject(obj.Name)
            del builder.made[start:]
            why = exc.message if isinstance(exc, GripDesignError) else "%s: %s" % (type(exc).__name__, exc)
            raise GripDesignError("%s cannot be built from design.json cad (%s)" % (label, why)) from None
        self.made = builder.made[start:]
        self.root.Placement = grip.multiply(self.root.Placement)
        self.root.Label = label
        _csg.hide([o for o in self.made if o is not self.root])

    def problem(self, stl_volume):
        """Why the rebuilt solid is unusable (after recompute), or None."""
        if "Invalid" in self.root.State or "Error" in self.root.State:
            return "FreeCAD could not compute it (%s)" % ", ".join(self.root.State)
        shape = self.root.Shape
        if shape.isNull() or not shape.isValid() or len(shape.Solids) != 1:
            return "its shape is not one valid solid"
        if stl_volume is not None and abs(shape.Volume / stl_volume - 1.0) > VOLUME_TOL:
            return "its volume %.1f mm^3 differs from the STL's %.1f mm^3" % (shape.Volume, stl_volume)
        return None

    def remove(self, doc):
        for obj in reversed(self.made):
            doc.removeObject(obj.Name)


def _stl_volume(path):
    import Mesh

    return Mesh.Mesh(path).Volume if os.path.isfile(path) else None


def closed_placements(grip, data, entry):
    """[placement of finger k closed on the part of `entry`]: grip * a shift of the part's
    stroke for finger k (mm) along finger k's closing direction (gripper frame); grip when
    design.json gives no strokes."""
    import FreeCAD

    strokes = entry.get("finger_stroke_mm") or []
    jaws = data.get("jaws") or []
    out = []
    for k in range(len(data["fingers"])):
        d = jaws[k].get("closing_direction") if k < len(jaws) else None
        if k < len(strokes) and d:
            shift = FreeCAD.Vector(*[float(strokes[k]) * float(c) for c in d])
            out.append(grip.multiply(FreeCAD.Placement(shift, FreeCAD.Rotation())))
        else:
            out.append(grip)
    return out


def _fingers(doc, data, folder, closed, tools, label):
    """[(object, geometry note)] for each finger: rebuilt from its CAD tree when design.json has
    one and the rebuild is sound, else its STL as a refined solid; closed: each finger's
    placement (closed_placements)."""
    trees = (data.get("cad") or {}).get("fingers") or []
    entries = _finger_entries(data, folder)
    built, failed = [], {}
    for k, (path, rows) in enumerate(entries):
        solid = None
        if k < len(trees) and rows is None:
            try:
                solid = _Solid(_csg.Builder(doc, tools), trees[k], "%s finger %d" % (label, k + 1), closed[k])
            except GripDesignError as exc:
                failed[k] = exc.message
        built.append(solid)
    if any(built):
        doc.recompute()
    out = []
    for k, ((path, rows), solid) in enumerate(zip(entries, built)):
        note = "primitives (design.json cad)"
        why = failed.get(k) or (solid.problem(_stl_volume(path)) if solid is not None else None)
        if solid is not None and why is None:
            out.append((solid.root, note))
            continue
        if solid is not None:
            solid.remove(doc)
        if why is not None:
            note = "refined STL mesh: the primitive rebuild failed, " + why
        elif k < len(trees):
            note = "refined STL mesh (the finger has its own transform)"
        else:
            note = "refined STL mesh (design.json has no cad tree)"
        obj = doc.addObject("Part::Feature", "GripDesignFinger")
        obj.Label = "%s finger %d" % (label, k + 1)
        obj.Shape = mesh_solid(path)
        local = transforms.placement(rows, "finger %d transform" % (k + 1)) if rows is not None else None
        obj.Placement = closed[k].multiply(local) if local is not None else closed[k]
        out.append((obj, note))
    return out


def _body(doc, data, grip, closed, tools, label):
    """The gripper body group (None when design.json has no cad body) and its solids; a piece
    that moves with a finger (a base jaw: "finger" k) gets that finger's closed placement."""
    pieces = (data.get("cad") or {}).get("body") or []
    if not pieces:
        return None, []
    tmpl = data.get("template") if isinstance(data.get("template"), dict) else {}
    group = doc.addObject("App::DocumentObjectGroup", "GripDesignGripper")
    size = " size %s" % tmpl["size"] if tmpl.get("size") is not None else ""
    group.Label = "%s gripper (%s%s)" % (label, tmpl.get("name", "template"), size)
    solids = []
    for piece in pieces:
        k = piece.get("finger")
        at = closed[k - 1] if isinstance(k, int) and 1 <= k <= len(closed) else grip
        solid = _Solid(_csg.Builder(doc, tools), piece["csg"], "%s %s" % (label, piece.get("name", "piece")), at)
        properties.add_props(solid.root, [("GripDesign", "Piece", "App::PropertyString", str(piece.get("kind", "")),
                                           "what this solid of the gripper is")])
        group.addObject(solid.root)
        solids.append(solid.root)
    return group, solids


def insert_export(doc, project, design_id, obj, name, design, data, folder, find_part):
    """Build design `design_id` (design.json `data`, exported to `folder`) around part object
    `obj` named `name`; returns [group, finger_1, finger_2, finger_3] (module docstring). On
    any failure the objects made so far are removed again (the document is left as it was)."""
    before = {o.Name for o in doc.Objects}
    try:
        return _insert(doc, project, design_id, obj, name, design, data, folder, find_part)
    except BaseException:
        for o in reversed(doc.Objects):
            if o.Name not in before and doc.getObject(o.Name) is not None:
                doc.removeObject(o.Name)
        raise


def _insert(doc, project, design_id, obj, name, design, data, folder, find_part):
    entry = next((p for p in data["parts"] if p.get("part") == name), None)
    if entry is None:
        known = ", ".join(str(p.get("part")) for p in data["parts"])
        raise GripDesignError("design %d has no part '%s' (it has: %s)" % (design_id, name, known))
    grip = transforms.gripper_placement(obj.getGlobalPlacement(), entry.get("transform"))
    for path, _ in _finger_entries(data, folder):  # every file there before touching the document
        if not os.path.isfile(path):
            raise GripDesignError("finger file missing: " + path)
    props = properties.design_props(design_id, name, design, data, entry, project)
    contacts = _contacts_of(design, name, entry)
    label = "Design %d" % design_id
    tools = CarveTools(doc, folder, find_part)
    group = doc.addObject("App::DocumentObjectGroup", "GripDesignDesign%d" % design_id)
    group.Label = "GripDesign design %d on %s" % (design_id, name)
    properties.add_props(group, props + [("GripDesign", "GripperPlacement", "App::PropertyPlacement", grip,
                                          "gripper frame (mounting face centre, +z approach) in the document")])
    closed = closed_placements(grip, data, entry)
    fingers = _fingers(doc, data, folder, closed, tools, label)
    for k, ((finger, note), (path, _)) in enumerate(zip(fingers, _finger_entries(data, folder)), 1):
        contact = contacts[k - 1] if len(contacts) >= k else None
        properties.add_props(finger, props + [
            ("GripDesign", "FingerIndex", "App::PropertyInteger", k, "finger k takes contact k"),
            ("GripDesign", "ContactId", "App::PropertyInteger", int(contact) if contact is not None else None,
             "contact id on this part"),
            ("GripDesign", "SourceFile", "App::PropertyString", os.path.basename(path), "finger STL"),
            ("GripDesign", "Geometry", "App::PropertyString", note, "how the solid was made"),
            ("GripDesign", "StrokeMm", "App::PropertyFloat", _stroke(entry, k),
             "how far this finger is moved past its nominal pose to close on the part (mm)"),
        ])
        group.addObject(finger)
    body, solids = _body(doc, data, grip, closed, tools, label)
    if body is not None:
        group.addObject(body)
    doc.recompute()
    for k, (finger, _) in enumerate(fingers):
        _colour(finger, FINGER_COLOURS[k % 3])
    for solid in solids:
        _colour(solid, BODY_COLOURS.get(solid.Piece, BODY_COLOURS["palm"]))
    return [group] + [f for f, _ in fingers]
