"""`gripdesign simulate`: a thin typer face over workflows.simulate, and the tables export, solve and demo print."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from gripdesign.plugin.common import Bar, JsonOpt, ProjectOpt, out_console, print_json, user_errors

SIMULATE_HELP = (
    "Check in MuJoCo that a design's exported fingers hold every part.\n\n"
    "Exports the design (as `export` does, into --out or <project>/exports/design_<ID>), reads the files back, "
    "and per part: opens the fingers around it at its grasp pose, closes them with the template's actuators, "
    "releases it under gravity with the gripper pointing down, turns the gripper sideways and up, and shakes "
    "it along each axis. A part holds when it stays within the settings simulate.slip_mm and slip_deg of the "
    "fingers throughout. Writes sim_<part>.png (the grasp after the shake) and sim_<part>.xml (the MuJoCo model) "
    "beside the export, adds \"simulation\" to design.json and stores the results (`designs` shows them). "
    "Needs the sim extra: pip install 'gripdesign\\[sim]'.\n\n"
    "Example:  gripdesign simulate 1 --template palm3 --out jaws/"
)


def _num(x, fmt: str) -> str:
    return "-" if x is None else format(x, fmt)


def print_simulation(block: dict) -> None:
    """The human summary of a simulation block (workflows.simulate.simulate_folder)."""
    say = lambda text: out_console.print(text, markup=False)  # noqa: E731
    act = block["actuator"]
    forces = ", ".join(f"{f:.1f}" for f in act["set_forces_n"])
    say(f"design {block['design_id']} ({block['template']}, {act['kind']} fingers, set forces {forces} N) in "
        f"{block['engine']}: {'HOLDS every part' if block['holds'] else 'does NOT hold every part'} "
        f"(limits {block['thresholds']['slip_mm']:g} mm, {block['thresholds']['slip_deg']:g} deg)")
    table = Table("part", "mass kg", "result", "slip mm", "slip deg", "least force ratio", "s", box=None,
                  pad_edge=False)
    for p in block["parts"]:
        result = "holds" if p["holds"] else f"fails: {p['failed_phase']}"
        table.add_row(f"  {p['part']}", f"{p['mass_kg']:.3f}", result, f"{p['slip_mm']:.2f}", f"{p['slip_deg']:.2f}",
                      f"{p['min_force_ratio']:.2f}", f"{p['seconds']:.1f}")
    out_console.print(table)
    for p in block["parts"]:
        if not p["holds"]:
            say(f"  {p['part']}: {p['reason']}")
    dec = block["decomposition"]
    say(f"  {block['seconds']:.1f} s: convex pieces {dec.get('seconds', 0):.1f} s (kept in <project>/cache/pieces), "
        f"the sequence {sum(p['seconds'] for p in block['parts']):.1f} s")
    say("  wrote " + " ".join(x for p in block["parts"] for x in (p["image"], p["model"]))
        + f" in {block['folder']} ({block['parts'][0]['renderer'] if block['parts'] else ''})")


def print_phases(block: dict) -> None:
    """Per phase and part: slip mm / deg since the release, least force ratio, contact at the end."""
    if not block["parts"]:
        return
    table = Table("phase", *[p["part"] for p in block["parts"]], box=None, pad_edge=False,
                  title="  slip mm / deg since the release, least force ratio (r), per phase", title_justify="left")
    for i, ph in enumerate(block["parts"][0]["phases"]):
        cells = []
        for p in block["parts"]:
            x = p["phases"][i]
            if not x["simulated"]:
                cells.append("dropped")
                continue
            cells.append(f"{x['slip_mm']:.2f} / {x['slip_deg']:.2f}  r {x['min_force_ratio']:.2f}"
                         + ("" if x["held"] else "  off"))
        table.add_row(f"  {ph['name']}", *cells)
    out_console.print(table)


def print_ranking(res: dict) -> None:
    """The `solve --simulate K` ranking (workflows.simulate.simulate_top)."""
    table = Table("rank", "design", "template", "result", "worst slip / limit", "parts", box=None, pad_edge=False,
                  title="designs ranked by the physics check", title_justify="left")
    by_id = {r["design_id"]: r for r in res["simulated"]}
    for i, design_id in enumerate(res["ranking"], start=1):
        r = by_id[design_id]
        parts = ", ".join(f"{p['part']} {'ok' if p['holds'] else 'fails'}" for p in r["parts"])
        table.add_row(str(i), str(design_id), r["template"], "holds" if r["holds"] else "fails",
                      _num(r["score"], ".2f") if r["score"] is not None else "dropped", parts)
    out_console.print(table)
    if res["not_buildable"]:
        out_console.print("not buildable with any template: " + ", ".join(map(str, res["not_buildable"])),
                          markup=False)


def simulate(
    design_id: int = typer.Argument(..., help="Design id, as listed by `gripdesign solve`."),
    template: Optional[str] = typer.Option(None, "--template", "-t",
                                           help="Gripper template (default: the first of the project's "
                                                "gripper.templates that builds the design)."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Export folder (created; must be new, empty or a "
                                                                 "previous export)."),
    project: Optional[Path] = ProjectOpt,
    as_json: bool = JsonOpt,
):
    from gripdesign.workflows.simulate import SimulateRequest, simulate_design

    with Bar("simulating", quiet=as_json) as bar:
        block = simulate_design(project, SimulateRequest(design_id, template, out), progress=stage(bar),
                                message=bar.note)
    if as_json:
        print_json(block)
        return
    print_simulation(block)
    print_phases(block)


def run_folder(project, folder: Path, quiet: bool) -> dict:
    """workflows.simulate.simulate_folder with a progress bar (export --simulate)."""
    from gripdesign.workflows.simulate import simulate_folder

    with Bar("simulating", quiet=quiet) as bar:
        return simulate_folder(project, folder, progress=stage(bar), message=bar.note)


def stage(bar: Bar):
    def progress(stage: str, done: int, total: int) -> None:
        if bar.progress is not None:
            bar.progress.update(bar.task, description=stage, completed=done, total=total)
        else:
            bar.update(done, total)
    return progress


def register(app: typer.Typer) -> None:
    """Add `simulate` to the gripdesign app (called by plugin/cli.py)."""
    app.command("simulate", help=SIMULATE_HELP)(user_errors(simulate))
