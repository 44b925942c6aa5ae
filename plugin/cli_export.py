"""`gripdesign export` and `gripdesign templates`: thin typer faces over workflows.writers / store.templates."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from gripdesign.plugin.common import JsonOpt, ProjectOpt, out_console, print_json, user_errors

EXPORT_HELP = (
    "Turn a solved design into fingers (STL), a USD assembly, pictures and design.json.\n\n"
    "Writes finger_1..3.stl, gripper.stl, gripper.usda, design.json and part_<name>.png into --out "
    "(default: <project>/exports/design_<ID>) through a temporary folder renamed into place. "
    "Without --template it uses the first template the project allows (gripper.templates) that builds "
    "the design, in the smallest size that builds it (--size pins one). The buildability checks (closing "
    "directions inside the friction cones, travel, pads on the contacts, set forces that balance, fingers "
    "touch the parts only at the pads, open fingers clear the approach, fingers apart, one solid each) are "
    "the ones `gripdesign solve` runs; when no template passes nothing is written unless --force, and the "
    "refusal names each template's failing checks and the best buildable design. --simulate then checks the "
    "written fingers in MuJoCo (see `gripdesign simulate --help`).\n\n"
    "Example:  gripdesign export 1 --out jaws/\n\n"
    "Example:  gripdesign export 3 --template centric3 --size 64 --simulate"
)


def _summary(doc: dict, out: Path) -> None:
    """The human summary of an export."""
    say = lambda text: out_console.print(text, markup=False)  # noqa: E731
    t = doc["template"]
    size = f" size {t['size']}" if t.get("size") is not None else ""
    say(f"design {doc['design_id']} -> {out}  (template {t['name']}{size}, worst verified Q {doc['worst_q']:.4f})")
    cm = doc["closing_margin"]
    say(f"  closing directions: worst {cm['worst_angle_deg']:.2f} deg off a contact's inward normal, "
        f"margin {cm['worst_margin_deg']:.2f} deg inside the {cm['friction_half_angle_deg']:.2f} deg friction cone")
    say("  jaw assignment: " + ", ".join(f"finger {j['finger']} on jaw {j['jaw']}" for j in doc["jaws"]))
    ap = doc["approach"]
    say(f"  approach axis tilted {ap['axis_tilt_deg']:.1f} deg from the contact triangle's normal "
        f"(pose {ap['search']['chosen'] + 1} of {ap['search']['tried']} tried); pads (radius x thickness) "
        + ", ".join(f"{j['pad_radius_mm']:g} x {j['pad_thickness_mm']:g}" for j in doc["jaws"]) + " mm")
    table = Table("part", "verified Q", "finger strokes mm", "body gap mm", "approach gap mm", box=None,
                  pad_edge=False)
    closed = doc["checks"]["closed_contact_only_at_pads"]["body_gap_mm"]
    approach = doc["checks"]["open_approach_clear"]["gap_mm"]
    for i, p in enumerate(doc["parts"]):
        table.add_row(f"  {p['part']}", f"{p['verified_q']:.4f}", " ".join(f"{s:+.2f}" for s in p["finger_stroke_mm"]),
                      f"{min(closed[i]):.2f}", f"{min(approach[i]):.2f}")
    out_console.print(table)
    say(f"  fingers apart by at least {doc['clearance']['fingers_min_gap_mm']:.2f} mm")
    forces = doc["checks"].get("forces_balance")
    if forces is not None and forces.get("forces_n") is not None:
        say("  set forces (pneumatic): " + ", ".join(f"finger {k + 1} {f:.1f} N" for k, f in enumerate(forces["forces_n"]))
            + f"; the part withstands {forces['load_capacity_n'] / 3 ** 0.5:.1f} N in any direction")
    for name, check in doc["checks"].items():
        say(f"  {'ok  ' if check['ok'] else 'FAIL'} {name}")
    if doc["failed"]:
        say("  written anyway (--force): " + "; ".join(doc["failed"]))
    files = [*doc["fingers"], *([doc["palm"]] if doc.get("palm") else []), doc["assembly"]["stl"],
             doc["assembly"]["usd"], "design.json", *[p["image"] for p in doc["parts"]]]
    say("  wrote " + " ".join(files))


def export(
    design_id: int = typer.Argument(..., help="Design id, as listed by `gripdesign solve`."),
    template: Optional[str] = typer.Option(None, "--template", "-t",
                                           help="Gripper template (default: the first of the project's "
                                                "gripper.templates that builds the design)."),
    size: Optional[str] = typer.Option(None, "--size", "-s", help="Template size (default: the size the project "
                                                                  "pins, else the smallest that builds it)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (created; must be new, empty or "
                                                                 "a previous export)."),
    force: bool = typer.Option(False, "--force", help="Write even when a check fails (design.json says which)."),
    simulate: bool = typer.Option(False, "--simulate", help="Then check the export in MuJoCo (the sim extra)."),
    project: Optional[Path] = ProjectOpt,
    as_json: bool = JsonOpt,
):
    from gripdesign.workflows.export import export_stored_design

    if simulate:
        from gripdesign.workflows.simulate import require_engine

        require_engine()
    doc, target = export_stored_design(project, design_id, template=template, out=out, force=force, size=size)
    if simulate:
        from gripdesign.plugin.cli_simulate import print_phases, print_simulation, run_folder

        doc["simulation"] = block = run_folder(project, target, as_json)
    if as_json:
        print_json(doc)
        return
    _summary(doc, target)
    if simulate:
        print_simulation(block)
        print_phases(block)


def templates(project: Optional[Path] = ProjectOpt, as_json: bool = JsonOpt):
    """List the gripper templates, their sizes, parameters, defaults and ranges (mm, deg, N).

    Inside a project (or with -p) the values include its [template.NAME] overrides, and the
    templates it allows are marked in its order of preference. Solve and export take the
    smallest size of a template that builds a design unless the project pins one
    ([template.NAME] size = "...").

    Example:  gripdesign templates --json
    """
    from gripdesign.engine.errors import GripError
    from gripdesign.store.catalog import find_project
    from gripdesign.store.settings import load_settings
    from gripdesign.store.templates import all_templates, project_templates, project_toml

    try:
        root = find_project(project)
    except GripError:
        if project is not None:
            raise
        root = None
    settings = load_settings(root) if root is not None else None
    found = all_templates(settings, project_toml(root)) if root is not None else all_templates()
    allowed = project_templates(settings, project_toml(root)) if settings is not None else []
    if as_json:
        print_json({"templates": [{"name": t.name, "kind": t.kind, "description": t.description,
                                   "sizes": list(t.sizes), "pinned_size": t.size,
                                   "allowed_rank": allowed.index(t.name) + 1 if t.name in allowed else None,
                                   "overridden": list(t.overridden), "params": t.rows()} for t in found],
                    "allowed": allowed})
        return
    for t in found:
        rank = f" [allowed #{allowed.index(t.name) + 1}]" if t.name in allowed else ""
        out_console.print(f"{t.name} ({t.kind}){rank}: {t.description}", markup=False)
        if t.sizes:
            pin = f"; pinned: {t.size}" if t.size is not None else "; solve and export take the smallest that builds"
            out_console.print(f"  sizes, smallest first: {', '.join(t.sizes)}{pin}", markup=False)
        table = Table("parameter", "value", "default", "unit", "range", "meaning", box=None, pad_edge=False)
        for r in t.rows():
            rng = " | ".join(r["choices"]) if "choices" in r else ("" if r["min"] is None else f"{r['min']:g} .. {r['max']:g}")
            table.add_row(f"  {r['name']}", _text(r["value"]), _text(r["default"]), r["unit"], rng, r["meaning"])
        out_console.print(table)


def _text(value) -> str:
    """A parameter value as the table shows it (true/false, numbers compact, names as they are)."""
    if isinstance(value, bool):
        return str(value).lower()
    return value if isinstance(value, str) else f"{value:g}"


def register(app: typer.Typer) -> None:
    """Add `export` and `templates` to the gripdesign app (called by plugin/cli.py)."""
    app.command("export", help=EXPORT_HELP)(user_errors(export))
    app.command("templates")(user_errors(templates))
