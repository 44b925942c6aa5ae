"""The numbers an inserted design carries as FreeCAD properties (docs/freecad.md has the table).

``design_props`` reads them from the solve result's design dict and the export's
design.json: the design's id, part and Q values, the configuration, the template with its
kind and size, the buildability verdict and every check, and the physics check's result when
the design was simulated with the inserted template (design.json "simulation", else the
stored result the solve result's design carries; nothing is shown otherwise).
"""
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
        for f, value in feats.items():  # the nine features in the design's order, as the CLI writes them
            props.append(("Features", f, "App::PropertyFloat", float(value),
                          "configuration feature %s (%s)" % (f, "mm" if f == "d" else "rad")))
    return props + _buildable_props(data) + simulation_props(simulation_of(data, design))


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


def _sim_part_line(p):
    """One part's physics check: "handset: holds (slip 0.12 mm, 0.30 deg; least force ratio 1.85)"."""
    figures = []
    if isinstance(p.get("slip_mm"), (int, float)) and isinstance(p.get("slip_deg"), (int, float)):
        figures.append("slip %.2f mm, %.2f deg" % (p["slip_mm"], p["slip_deg"]))
    if isinstance(p.get("min_force_ratio"), (int, float)):
        figures.append("least force ratio %.2f" % p["min_force_ratio"])
    state = "holds" if p.get("holds") else "FAILS in %s: %s" % (p.get("failed_phase") or "?", p.get("reason") or "")
    return "%s: %s%s" % (p.get("part", "?"), state, " (%s)" % "; ".join(figures) if figures else "")


def simulation_of(data, design):
    """The physics check of the inserted template: design.json "simulation" (an export folder
    `gripdesign simulate` ran on), else the stored one in the solve result's design
    (``design["simulations"]``, the latest for this template); None when not simulated."""
    name = (data.get("template") or {}).get("name") if isinstance(data.get("template"), dict) else None
    sim = data.get("simulation")
    if isinstance(sim, dict) and isinstance(sim.get("holds"), bool) and sim.get("template", name) == name:
        return sim
    stored = [s for s in (design or {}).get("simulations") or []
              if isinstance(s, dict) and s.get("template") == name and isinstance(s.get("holds"), bool)]
    return stored[-1] if stored else None


def simulation_props(sim):
    """The physics check's result as properties (docs/freecad.md); [] when not simulated."""
    if not isinstance(sim, dict) or not isinstance(sim.get("holds"), bool):
        return []
    lines = [_sim_part_line(p) for p in sim.get("parts") or [] if isinstance(p, dict)]
    act = sim.get("actuator")
    kind = act.get("kind") if isinstance(act, dict) else act
    if kind:
        lines.append("actuator: %s" % kind)
    if sim.get("engine"):
        lines.append("engine: %s" % sim["engine"])
    return [("Simulation", "SimulationHolds", "App::PropertyBool", sim["holds"],
             "the physics check: every part held through every phase"),
            ("Simulation", "SimulationTemplate", "App::PropertyString", str(sim["template"]) if sim.get("template")
             else None, "the template the physics check simulated"),
            ("Simulation", "SimulationResults", "App::PropertyStringList", lines[:_SIM_LINES_MAX] or None,
             "the physics check per part (slip, least force ratio, or where and why it failed)")]
