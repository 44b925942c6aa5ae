"""`gripdesign demo`: the paper's experiment in one command."""
from __future__ import annotations

from pathlib import Path

import typer
from rich import box
from rich.table import Table

from gripdesign.plugin.common import Bar, JsonOpt, err_console, out_console, print_json, user_errors


def register(app: typer.Typer) -> None:
    @app.command("demo")
    @user_errors
    def demo(out: Path = typer.Option(Path("gripdesign-demo"), "--out", "-o",
                                      help="Folder for the demo's project/ and export/ (a previous demo there "
                                           "is replaced)."),
             contacts: int = typer.Option(400, "--contacts", "-c", help="Contacts per part (paper: 400)."),
             scale: str = typer.Option("rho", "--scale", help="Torque scale: rho (the default scale, compact parts) "
                                                             "or paper (the paper's own wrench, real-size parts)."),
             as_json: bool = JsonOpt):
        """Run Sintov & Shapiro's experiment: handset, bottle, banana -> one common gripper.

        Creates a project in OUT/project, adds the three example parts with the paper's settings
        (400 contacts, mu 0.6, 5-sided pyramids, Q > 0.1), solves, reports how many of the best
        designs each gripper template builds, exports the best buildable design to OUT/export
        and prints the figures beside the paper's. --scale paper runs it on the paper's own
        torque scale (N and N mm) with the parts at their real size (a 213 mm handset, a 0.5 l
        bottle, a 190 mm banana).

        Example:  gripdesign demo --out /tmp/demo

        On the paper's scale:  gripdesign demo --scale paper --out /tmp/demo-paper
        """
        from gripdesign.workflows.demo import run_demo

        with Bar("demo", quiet=as_json) as bar:
            def progress(stage, done, total):
                if bar.progress is not None:
                    bar.progress.update(bar.task, description=stage, completed=done, total=total)
            rep = run_demo(out, contacts=contacts, progress=progress, message=bar.note, scale=scale)
        if as_json:
            print_json(rep)
            return
        _report(rep)


def _report(rep: dict) -> None:
    say = lambda text: out_console.print(text, markup=False)  # noqa: E731
    table = Table("part", "contacts", "triplets", "FC", "kept", "best Q", "s", box=box.SIMPLE_HEAD,
                  pad_edge=False, padding=(0, 1), title=f"torque scale {rep['torque_scale']}, kept: Q > 0.1")
    for c in table.columns[1:]:
        c.justify = "right"
    for p in rep["parts"]:
        best = "-" if p["best_q"] is None else f"{p['best_q']:.3f}"
        fc = "-" if p["n_fc"] is None else f"{p['n_fc']:,}"
        table.add_row(p["name"], f"{p['n_contacts']:,}", f"{p['n_triplets']:,}", fc,
                      f"{p['n_grasps']:,}", best, f"{p['seconds']:.1f}")
    out_console.print(table)
    paper = rep["paper"]
    best = "-" if rep["best_worst_q"] is None else f"{rep['best_worst_q']:.3f}"
    say(f"designs covering all three parts: {rep['designs']} (paper: {paper['solutions']} solutions); "
        f"best worst-part Q {best} (paper: {paper['best_q']})")
    say(f"  note: {rep['q_note']}")
    if not rep["designs"]:
        say(f"  no design covers all parts: {rep['partial']} partial designs; smallest cover {rep['cover']}")
    b = rep.get("buildable") or {}
    if b.get("checked"):
        counts = ", ".join(f"{t} {n}" for t, n in (b.get("counts") or {}).items())
        say(f"buildable among the best {b['checked']} designs checked: {counts}")
    say(f"total {rep['seconds']:.1f} s: add-part {rep['add_seconds']:.1f} s, solve {rep['solve_seconds'] or 0:.1f} s "
        f"(paper: {paper['hours']:g} hours in MATLAB)")
    say(f"project: {rep['project']}")
    if rep["export"]:
        ex = rep["export"]
        size = f" size {ex['size']}" if ex.get("size") is not None else ""
        say(f"design {ex['design_id']} exported (template {ex['template']}{size}) to {ex['folder']}:")
        say("  " + " ".join(ex["files"]))
        if ex["failed_checks"]:
            err_console.print("  export checks that failed: " + "; ".join(ex["failed_checks"]), markup=False)
    sim = rep.get("simulation")
    if sim and "skipped" in sim:
        say(f"physics check skipped: {sim['skipped']}")
    elif sim:
        from gripdesign.plugin.cli_simulate import print_simulation

        print_simulation(sim)
