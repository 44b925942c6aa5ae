"""GripDesign headless API: gripdesign from a FreeCAD script or freecadcmd.

    import FreeCAD
    from GripDesign import api
    names = api.add_parts(doc, [doc.Box, doc.Cut], "/path/to/project")
    result = api.solve("/path/to/project")           # the `solve --json` object
    best = result["designs"][0]["id"]
    objs = api.insert_design(doc, "/path/to/project", best, names[0])

Every call runs the ``gripdesign`` CLI as a subprocess (see GripDesign.runner
for how the executable is found); failures raise GripDesignError with one
clear line.  The GUI commands call the same functions with a QProcess runner.

Frames and units: FreeCAD works in mm, as gripdesign does.  A part is sent in
its object's local frame (the shape without the object Placement), so the
part frame of design.json is the object's local frame; fingers are placed in
the document with P_part_global * T^-1 (see GripDesign.transforms).
"""
import json
import os
import re
import shutil
import tempfile
import unicodedata

from GripDesign import GripDesignError
from GripDesign import runner as _runner
from GripDesign import transforms

#: Linear tessellation deflection (mm, absolute) used when a solid is sent as STL.
DEFAULT_DEFLECTION = 0.1
#: Angular tessellation deflection (rad) used when a solid is sent as STL.
DEFAULT_ANGULAR_DEFLECTION = 0.5
#: The nine feature names of a configuration (docs/design.md §6 order; rad, mm for d).
FEATURE_NAMES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
#: Properties stamped on a solid sent as a part (group "GripDesign").
PART_PROPERTY = "GripDesignPart"
PROJECT_PROPERTY = "GripDesignProject"
_NAME_MAX = 64


# ---------------------------------------------------------------- names, project

def part_name(label):
    """A plain file name from an object label: [A-Za-z0-9._-], at most 64 chars.

    'Bracket #2 (left)' -> 'Bracket_2_left', 'Überteil' -> 'Uberteil' (accents
    dropped); an empty result becomes 'part'.
    """
    ascii_label = unicodedata.normalize("NFKD", str(label)).encode("ascii", "ignore").decode("ascii")
    name = re.sub(r"[^A-Za-z0-9._-]+", "_", ascii_label).strip("._-")
    name = name[:_NAME_MAX].rstrip("._-")
    return name or "part"


def project_dir(project):
    """Absolute path of an existing gripdesign project folder, or GripDesignError."""
    if not project:
        raise GripDesignError("no gripdesign project chosen (GripDesign > Project)")
    path = os.path.abspath(os.path.expanduser(str(project)))
    if not os.path.isfile(os.path.join(path, "gripdesign.toml")):
        raise GripDesignError("not a gripdesign project (no gripdesign.toml): " + path)
    return path


def init_project(project, runner=None):
    """Create a project with ``gripdesign init DIR``; returns its absolute path."""
    path = os.path.abspath(os.path.expanduser(str(project)))
    _runner.run_cli(["init", path], "Creating project " + path, runner)
    return project_dir(path)


# ---------------------------------------------------------------- solids out

def _object(doc, obj):
    if isinstance(obj, str):
        found = doc.getObject(obj) or next(iter(doc.getObjectsByLabel(obj)), None)
        if found is None:
            raise GripDesignError("no object named '%s' in document %s" % (obj, doc.Name))
        return found
    return obj


def local_solid(obj):
    """The object's single solid in its own frame (object Placement removed).

    Raises GripDesignError when the object has no shape, no solid or several.
    """
    import FreeCAD

    shape = getattr(obj, "Shape", None)
    if shape is None or shape.isNull():
        raise GripDesignError("'%s' has no shape" % obj.Label)
    local = shape.copy()
    local.Placement = FreeCAD.Placement()
    solids = local.Solids
    if len(solids) != 1:
        raise GripDesignError("'%s' has %d solids; a part must be exactly one solid (fuse them first)"
                              % (obj.Label, len(solids)))
    return solids[0]


def export_part(obj, path, deflection=DEFAULT_DEFLECTION, angular_deflection=DEFAULT_ANGULAR_DEFLECTION):
    """Write obj's solid, in its local frame, to path (.stl tessellated, .step exact).

    STL: MeshPart.meshFromShape with LinearDeflection=deflection (mm, absolute)
    and AngularDeflection (rad); Mesh::Feature objects are written as they are.
    STEP: Shape.exportStep (mm).
    """
    import FreeCAD

    ext = os.path.splitext(path)[1].lower()
    if obj.isDerivedFrom("Mesh::Feature"):
        if ext != ".stl":
            raise GripDesignError("'%s' is a mesh; it can only be sent as STL" % obj.Label)
        mesh = obj.Mesh.copy()
        mesh.Placement = FreeCAD.Placement()
        mesh.write(path)
        return path
    solid = local_solid(obj)
    if ext == ".stl":
        import MeshPart

        mesh = MeshPart.meshFromShape(Shape=solid, LinearDeflection=float(deflection),
                                      AngularDeflection=float(angular_deflection), Relative=False)
        if mesh.CountFacets == 0:
            raise GripDesignError("'%s' tessellated to an empty mesh" % obj.Label)
        mesh.write(path)
    elif ext in (".step", ".stp"):
        solid.exportStep(path)
    else:
        raise GripDesignError("unsupported part format '%s' (use stl or step)" % ext)
    return path


def _stamp(obj, name, project):
    for prop, value, doc in ((PART_PROPERTY, name, "gripdesign part name of this solid"),
                             (PROJECT_PROPERTY, project, "gripdesign project folder")):
        if prop not in obj.PropertiesList:
            obj.addProperty("App::PropertyString", prop, "GripDesign", doc)
        setattr(obj, prop, value)


def add_parts(doc, objects, project, deflection=DEFAULT_DEFLECTION,
              angular_deflection=DEFAULT_ANGULAR_DEFLECTION, file_format="stl",
              contacts=None, replace=False, extra_args=(), runner=None):
    """Add solids of doc to the project as parts; returns their part names.

    objects: document objects (or their names/labels), each one solid.  Each
    is written in its local frame (STL at ``deflection`` mm, or STEP) to a
    temporary folder and sent with ``gripdesign add-part FILE -p PROJECT
    --name NAME --json`` (+ ``--contacts N``, ``--replace``, extra_args).
    Names come from the labels (``part_name``), made unique within the call.
    Each object gets string properties GripDesignPart / GripDesignProject so
    insert_design can find it again.
    """
    project = project_dir(project)
    if file_format not in ("stl", "step"):
        raise GripDesignError("file_format must be 'stl' or 'step', not %r" % (file_format,))
    objs = [_object(doc, o) for o in objects]
    if not objs:
        raise GripDesignError("no solids selected")
    names, taken = [], set()
    with tempfile.TemporaryDirectory(prefix="gripdesign-freecad-") as tmp:
        files = []  # write (and so validate) every solid before adding any
        for obj in objs:
            name = _unique(part_name(obj.Label), taken)
            path = export_part(obj, os.path.join(tmp, name + "." + file_format), deflection, angular_deflection)
            files.append((obj, name, path))
        for i, (obj, name, path) in enumerate(files, 1):
            args = ["add-part", path, "-p", project, "--name", name, "--json"]
            if contacts:
                args += ["--contacts", str(int(contacts))]
            if replace:
                args.append("--replace")
            done = _runner.run_cli(args + list(extra_args),
                                   "Adding part %d of %d: %s" % (i, len(objs), name), runner)
            info = _runner.parse_json(done, "gripdesign add-part")
            stored = info.get("name") if isinstance(info, dict) else None
            name = stored if isinstance(stored, str) and stored else name
            _stamp(obj, name, project)
            names.append(name)
    return names


def _unique(name, taken):
    out, k = name, 2
    while out in taken:
        out, k = "%s_%d" % (name, k), k + 1
    taken.add(out)
    return out


# ---------------------------------------------------------------- solve

def solve(project, extra_args=(), runner=None):
    """Run ``gripdesign solve -p PROJECT --json`` and return its object.

    Keys (CLI contract): ``designs`` ranked best first (the buildable ones first),
    each {id, worst_q, features{nine}, parts: [{part, grasp_id, contacts, q,
    verified_q}], buildable: [{template, size, passed, failed, margin_deg}] or
    None when not checked}, ``templates`` (the project's, in order),
    ``partial`` and ``cover`` when no design covers every part.
    """
    project = project_dir(project)
    done = _runner.run_cli(["solve", "-p", project, "--json"] + list(extra_args),
                           "Solving " + os.path.basename(project), runner)
    result = _runner.parse_json(done, "gripdesign solve")
    if not isinstance(result, dict) or not isinstance(result.get("designs"), list):
        raise GripDesignError("gripdesign solve printed JSON without a 'designs' list")
    return result


# ---------------------------------------------------------------- designs in

def first_buildable(design):
    """The first template (in the project's order) that solve found builds `design` (a
    design dict of solve()), or None (not checked, or no template builds it)."""
    for verdict in (design or {}).get("buildable") or []:
        if verdict.get("passed"):
            return verdict.get("template")
    return None


def buildable_text(design):
    """The designs panel's buildability cell: the templates (and sizes) that build the
    design, else each template's first failing check; '-' when solve did not check it."""
    verdicts = (design or {}).get("buildable")
    if verdicts is None:
        return "-"
    built = ["%s %s" % (v["template"], v["size"]) if v.get("size") else v["template"]
             for v in verdicts if v.get("passed")]
    if built:
        return ", ".join(built)
    return "no: " + "; ".join("%s %s" % (v["template"], (v.get("failed") or ["?"])[0]) for v in verdicts)


def export_design(project, design_id, out_dir, force=False, runner=None, template=None):
    """``gripdesign export ID -p PROJECT --out OUT [--template T] [--force]``; returns
    design.json as a dict. Without template the CLI takes the first template the project
    allows that builds the design."""
    project = project_dir(project)
    args = ["export", str(int(design_id)), "-p", project, "--out", out_dir] + (["--force"] if force else [])
    if template:
        args += ["--template", str(template)]
    _runner.run_cli(args, "Exporting design %s" % design_id, runner)
    path = os.path.join(out_dir, "design.json")
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as exc:
        raise GripDesignError("cannot read %s: %s" % (path, exc)) from None
    if not isinstance(data, dict) or not isinstance(data.get("parts"), list) or not data.get("fingers"):
        raise GripDesignError("%s lacks 'parts' or 'fingers'" % path)
    return data


def find_part_object(doc, part):
    """(object, part name) for a part given as a document object or a part name.

    A name is looked up in the GripDesignPart property set by add_parts, then
    among sanitised labels.
    """
    if not isinstance(part, str):
        name = getattr(part, PART_PROPERTY, "") or part_name(part.Label)
        return part, name
    for obj in doc.Objects:
        if getattr(obj, PART_PROPERTY, None) == part:
            return obj, part
    for obj in doc.Objects:
        if part_name(obj.Label) == part and getattr(obj, "Shape", None) is not None:
            return obj, part
    raise GripDesignError("no object in document %s is part '%s' (add it with add_parts first)"
                          % (doc.Name, part))


def finger_solid(path):
    """Part solid of a finger STL (mm, its own frame): Mesh -> sewn shell -> solid."""
    import Mesh
    import Part

    if not os.path.isfile(path):
        raise GripDesignError("finger file missing: " + path)
    mesh = Mesh.Mesh(path)
    if mesh.CountFacets == 0:
        raise GripDesignError("finger file has no triangles: " + path)
    shell = Part.Shape()
    shell.makeShapeFromMesh(mesh.Topology, 0.01)
    solid = Part.makeSolid(shell)
    if solid.Volume < 0:
        solid.reverse()
    return solid


def _finger_entries(data, folder):
    """[(stl path, finger->gripper rows or None)] from design.json 'fingers'.

    An entry is a file name (the STL is in the gripper frame, closed pose) or
    {stl|file|name, transform} where transform maps the finger STL's frame to
    the gripper frame.
    """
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


def _add_props(obj, props):
    for group, name, kind, value, doc in props:
        if value is None:
            continue
        if name not in obj.PropertiesList:
            obj.addProperty(kind, name, group, doc)
        setattr(obj, name, value)


def _design_props(design_id, name, design, data, entry, project):
    worst = design.get("worst_q") if design else None
    if worst is None:
        worst = data.get("worst_q")
    if worst is None:
        worst = min(float(p["verified_q"]) for p in data["parts"])
    feats = (design or {}).get("features") or data.get("features") or data.get("configuration") or {}
    props = [
        ("GripDesign", "DesignId", "App::PropertyInteger", int(design_id), "gripdesign design id"),
        ("GripDesign", "PartName", "App::PropertyString", name, "part the gripper is placed around"),
        ("GripDesign", "Project", "App::PropertyString", project, "gripdesign project folder"),
        ("GripDesign", "WorstQ", "App::PropertyFloat", float(worst), "worst verified Ferrari-Canny Q over all parts"),
        ("GripDesign", "VerifiedQ", "App::PropertyFloat", float(entry["verified_q"]),
         "verified Q on this part"),
    ]
    tmpl = data.get("template")
    if isinstance(tmpl, dict) and tmpl.get("name"):
        props.append(("GripDesign", "Template", "App::PropertyString", str(tmpl["name"]), "gripper template"))
        if tmpl.get("size") is not None:
            props.append(("GripDesign", "TemplateSize", "App::PropertyString", str(tmpl["size"]), "template size"))
    if isinstance(feats, dict):
        for f in FEATURE_NAMES:
            if f in feats:
                unit = "mm" if f == "d" else "rad"
                props.append(("Features", f, "App::PropertyFloat", float(feats[f]),
                              "configuration feature %s (%s)" % (f, unit)))
    return props


def _contacts_of(design, name, entry):
    for p in (design or {}).get("parts", []):
        if p.get("part") == name and isinstance(p.get("contacts"), list):
            return p["contacts"]
    return entry.get("contacts") if isinstance(entry.get("contacts"), list) else []


def insert_design(doc, project, design_id, part, design=None, out_dir=None, force=False, runner=None,
                  template=None):
    """Insert design ``design_id``'s fingers around ``part``; returns created objects.

    part: the part's document object or its part name.  design: the design's
    dict from solve() (adds worst_q/features when design.json lacks them, and
    names the template that builds it).  template: the gripper template to
    export with; default the design's first buildable template (first_buildable),
    else the CLI's choice (the first that builds it).  out_dir: where
    ``gripdesign export`` writes (new, empty or a previous export); default a
    temporary folder removed afterwards.  force: pass ``--force`` (export even
    when no template passes its checks).
    Returns [group, finger_1, finger_2, finger_3]: an App::DocumentObjectGroup
    per design holding one Part::Feature solid per finger, each placed at
    P_part_global * T^-1 (* the finger's own transform, if design.json gives
    one), all carrying the design's numbers as properties.
    """
    project = project_dir(project)
    obj, name = find_part_object(doc, part)
    tmp = None
    if out_dir is None:
        tmp = tempfile.mkdtemp(prefix="gripdesign-design-")
        out_dir = os.path.join(tmp, "design_%d" % int(design_id))
    try:
        data = export_design(project, design_id, out_dir, force, runner, template or first_buildable(design))
        return _build(doc, project, int(design_id), obj, name, design, data, out_dir)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def _build(doc, project, design_id, obj, name, design, data, folder):
    entry = next((p for p in data["parts"] if p.get("part") == name), None)
    if entry is None:
        known = ", ".join(str(p.get("part")) for p in data["parts"])
        raise GripDesignError("design %d has no part '%s' (it has: %s)" % (design_id, name, known))
    grip = transforms.gripper_placement(obj.getGlobalPlacement(), entry.get("transform"))
    fingers = _finger_entries(data, folder)
    shapes = [finger_solid(path) for path, _ in fingers]  # read all before touching the document
    props = _design_props(design_id, name, design, data, entry, project)
    contacts = _contacts_of(design, name, entry)
    group = doc.addObject("App::DocumentObjectGroup", "GripDesignDesign%d" % design_id)
    group.Label = "GripDesign design %d on %s" % (design_id, name)
    _add_props(group, props + [("GripDesign", "GripperPlacement", "App::PropertyPlacement", grip,
                                "gripper frame (mounting face centre, +z approach) in the document")])
    created = [group]
    for k, ((path, rows), shape) in enumerate(zip(fingers, shapes), 1):
        finger = doc.addObject("Part::Feature", "GripDesignFinger")
        finger.Label = "Design %d finger %d" % (design_id, k)
        finger.Shape = shape
        local = transforms.placement(rows, "finger %d transform" % k) if rows is not None else None
        finger.Placement = grip.multiply(local) if local is not None else grip
        contact = contacts[k - 1] if len(contacts) >= k else None
        _add_props(finger, props + [
            ("GripDesign", "FingerIndex", "App::PropertyInteger", k, "finger k takes contact k"),
            ("GripDesign", "ContactId", "App::PropertyInteger",
             int(contact) if contact is not None else None, "contact id on this part"),
            ("GripDesign", "SourceFile", "App::PropertyString", os.path.basename(path), "finger STL"),
        ])
        group.addObject(finger)
        created.append(finger)
    doc.recompute()
    return created
