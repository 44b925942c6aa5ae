"""The numbers an inserted design carries as FreeCAD properties (docs/freecad.md has the table).

``design_props`` reads them from the solve result's design dict and the export's
design.json: the design's id, part and Q values, the configuration, the template with its
kind and size, the buildability verdict and every check, and the physics check's result when
design.json has one (key "simulation"; nothing is shown otherwise).
"""
import json

#: The nine feature names of a configuration (angles rad, d mm).
FEATURE_NAMES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")
#: Keys of design.json "simulation" read as its overall verdict (the first one present that is a bool).
SIMULATION_VERDICT_KEYS = ("holds", "held", "passed", "ok")
_SIM_LINES_MAX = 200


def add_props(obj, props):
    """Add and set (group, name, type, value, doc) properties; a None value is skipped."""
    for group, name, kind, value, doc in props:
        if value is None:
            continue
        if name not in obj.PropertiesList:
            obj.addProperty(kind, name, group, doc)
        setattr(obj, name, value)


def design_props(design_id, name, design, data, entry, project):
    """The group's and fingers' properties: [(group, name, type, value, doc)]."""
    worst = design.get("worst_q") if design else None
    if worst is None:
        worst = data.get("worst_q")
    if worst is None:
        worst = min(float(p["verified_q"]) for p in data["parts"])
    props = [
        ("GripDesign", "DesignId", "App::PropertyInteger", int(design_id), "gripdesign design id"),
        ("GripDesign", "PartName", "App::PropertyString", name, "part the gripper is placed around"),
        ("GripDesign", "Project", "App::PropertyString", project, "gripdesign project folder"),
        ("GripDesign", "WorstQ", "App::PropertyFloat", float(worst), "worst verified Ferrari-Canny Q over all parts"),
        ("GripDesign", "VerifiedQ", "App::PropertyFloat", float(entry["verified_q"]), "verified Q on this part"),
    ]
    props += _template_props(data.get("template"))
    feats = (design or {}).get("features") or data.get("features") or data.get("configuration") or {}
    if isinstance(feats, dict):
        for f in FEATURE_NAMES:
            if f in feats:
                props.append(("Features", f, "App::PropertyFloat", float(feats[f]),
                              "configuration feature %s (%s)" % (f, "mm" if f == "d" else "rad")))
    return props + _buildable_props(data) + simulation_props(data.get("simulation"))


def _template_props(tmpl):
    if not isinstance(tmpl, dict) or not tmpl.get("name"):
        return []
    size = tmpl.get("size")
    return [("GripDesign", "Template", "App::PropertyString", str(tmpl["name"]), "gripper template"),
            ("GripDesign", "TemplateKind", "App::PropertyString",
             str(tmpl["kind"]) if tmpl.get("kind") else None, "template kind: centric or palm"),
            ("GripDesign", "TemplateSize", "App::PropertyString", str(size) if size is not None else None,
             "template size (its catalogue size series)")]


def _check_line(name, check):
    ok = isinstance(check, dict) and check.get("ok")
    margin = check.get("margin_deg") if isinstance(check, dict) else None
    extra = " (margin %.1f deg)" % margin if isinstance(margin, (int, float)) else ""
    return "%s: %s%s" % (name, "ok" if ok else "FAILED", extra)


def _buildable_props(data):
    """Buildability: the verdict (design.json "buildable", else "passed"), every check, the
    failing checks' reasons, the set forces of pneumatic slides."""
    verdict = data.get("buildable") if isinstance(data.get("buildable"), dict) else {}
    passed = verdict.get("passed", data.get("passed"))
    checks = data.get("checks") if isinstance(data.get("checks"), dict) else {}
    forces = verdict.get("forces_n")
    group = "Buildability"
    return [
        (group, "Buildable", "App::PropertyBool", bool(passed) if passed is not None else None,
         "the template (in this size) passes every check"),
        (group, "Checks", "App::PropertyStringList", [_check_line(k, v) for k, v in checks.items()] or None,
         "each buildability check and its outcome"),
        (group, "FailedChecks", "App::PropertyStringList", [str(f) for f in data.get("failed") or []] or None,
         "why a check failed (exported with --force)"),
        (group, "ClosingMarginDeg", "App::PropertyFloat",
         float(verdict["margin_deg"]) if isinstance(verdict.get("margin_deg"), (int, float)) else None,
         "closing directions: worst margin inside the friction cones (deg)"),
        (group, "SetForcesN", "App::PropertyFloatList", [float(f) for f in forces] if forces else None,
         "pneumatic slides: the set force per finger (N)"),
    ]


def _flatten(value, prefix, out):
    if len(out) >= _SIM_LINES_MAX:
        return
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(v, "%s.%s" % (prefix, k) if prefix else str(k), out)
    elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
        for i, v in enumerate(value):
            label = v.get("part") or v.get("name") or v.get("phase") or str(i + 1)
            _flatten(v, "%s[%s]" % (prefix, label), out)
    else:
        out.append("%s: %s" % (prefix, json.dumps(value) if not isinstance(value, str) else value))


def simulation_props(sim):
    """The physics check's result (design.json "simulation") as properties; [] when absent."""
    if not isinstance(sim, dict):
        return []
    verdict = next((sim[k] for k in SIMULATION_VERDICT_KEYS if isinstance(sim.get(k), bool)), None)
    lines = []
    _flatten(sim, "", lines)
    return [("Simulation", "SimulationHolds", "App::PropertyBool", verdict,
             "the physics check: every part held through every phase"),
            ("Simulation", "SimulationResults", "App::PropertyStringList", lines or None,
             "the physics check's figures (design.json simulation), one per line")]
