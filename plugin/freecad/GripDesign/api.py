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
from GripDesign import insert as _insert
from GripDesign import runner as _runner

#: Linear tessellation deflection (mm, absolute) used when a solid is sent as STL.
DEFAULT_DEFLECTION = 0.1
#: Angular tessellation deflection (rad) used when a solid is sent as STL.
DEFAULT_ANGULAR_DEFLECTION = 0.5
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


def designs(project, runner=None):
    """The designs of the project's last solve: ``gripdesign designs -p PROJECT --json``
    (the same object as solve(), without solving again)."""
    project = project_dir(project)
    done = _runner.run_cli(["designs", "-p", project, "--json"], "Listing designs of " + os.path.basename(project),
                           runner)
    result = _runner.parse_json(done, "gripdesign designs")
    if not isinstance(result, dict) or not isinstance(result.get("designs"), list):
        raise GripDesignError("gripdesign designs printed JSON without a 'designs' list")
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


def physics_text(design):
    """The designs panel's physics cell: per template simulated (`gripdesign simulate`, the
    stored results in ``design["simulations"]``), "holds" or the parts that fail; '-' when none."""
    lines = []
    for sim in (design or {}).get("simulations") or []:
        failing = [p.get("part", "?") for p in sim.get("parts") or [] if not p.get("holds")]
        lines.append("%s: %s" % (sim.get("template"), "fails " + ", ".join(failing) if failing else "holds"))
    return "; ".join(lines) or "-"


def export_design(project, design_id, out_dir, force=False, runner=None, template=None):
    """``gripdesign export ID -p PROJECT --out OUT [--template T] [--force]``; returns
    design.json as a dict. Without template the CLI takes the first template the project
    allows that builds the design."""
    project = project_dir(project)
    args = ["export", str(int(design_id)), "-p", project, "--out", out_dir] + (["--force"] if force else [])
    if template:
        args += ["--template", str(template)]
    _runner.run_cli(args, "Exporting design %s" % design_id, runner)
    return read_export(out_dir)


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


def insert_design(doc, project, design_id, part, design=None, out_dir=None, force=False, runner=None,
                  template=None):
    """Insert design ``design_id``'s gripper around ``part``; returns created objects.

    part: the part's document object or its part name.  design: the design's
    dict from solve() (adds worst_q/features when design.json lacks them, and
    names the template that builds it).  template: the gripper template to
    export with; default the design's first buildable template (first_buildable),
    else the CLI's choice (the first that builds it).  out_dir: where
    ``gripdesign export`` writes (new, empty or a previous export); default a
    temporary folder removed afterwards.  force: pass ``--force`` (export even
    when no template passes its checks).
    Returns [group, finger_1, finger_2, finger_3]: an App::DocumentObjectGroup
    per design holding the three fingers and a sub-group with the gripper body
    (palm and slides, or housing and base jaws), each solid an editable feature
    tree rebuilt from design.json "cad" (GripDesign.insert), placed at
    P_part_global * T^-1, all carrying the design's numbers as properties.
    """
    project = project_dir(project)
    find_part_object(doc, part)  # refuse an unknown part before exporting
    tmp = None
    if out_dir is None:
        tmp = tempfile.mkdtemp(prefix="gripdesign-design-")
        out_dir = os.path.join(tmp, "design_%d" % int(design_id))
    try:
        data = export_design(project, design_id, out_dir, force, runner, template or first_buildable(design))
        return insert_export(doc, out_dir, part, design=design, project=project, design_id=design_id, data=data)
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)


def read_export(folder):
    """design.json of an export folder as a dict (GripDesignError when unreadable or incomplete)."""
    path = os.path.join(folder, "design.json")
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (OSError, ValueError) as exc:
        raise GripDesignError("cannot read %s: %s" % (path, exc)) from None
    if not isinstance(data, dict) or not isinstance(data.get("parts"), list) or not data.get("fingers"):
        raise GripDesignError("%s lacks 'parts' or 'fingers'" % path)
    return data


def insert_export(doc, folder, part, design=None, project="", design_id=None, data=None):
    """Insert the design exported to ``folder`` (by ``gripdesign export``) around ``part``;
    returns [group, finger_1, finger_2, finger_3] (as insert_design, without running the CLI)."""
    data = data if data is not None else read_export(folder)
    obj, name = find_part_object(doc, part)
    design_id = int(design_id if design_id is not None else data.get("design_id", 0))
    return _insert.insert_export(doc, project, design_id, obj, name, design, data, folder, find_part_object)


def export_step(objects, path):
    """Write document objects (a design group: its fingers and gripper body) to a STEP file, as
    File > Export does; returns the path."""
    import Import

    objs = list(objects) if isinstance(objects, (list, tuple)) else [objects]
    if os.path.splitext(path)[1].lower() not in (".step", ".stp"):
        raise GripDesignError("a STEP file name ends in .step or .stp: " + path)
    Import.export(objs, path)
    if not os.path.isfile(path):
        raise GripDesignError("FreeCAD wrote no STEP file at " + path)
    return path
