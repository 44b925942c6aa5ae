"""`gripdesign solve` and `gripdesign designs`: the common-design search and its results."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer
from rich.markup import escape
from rich.table import Table

from gripdesign.plugin.common import Bar, JsonOpt, ProjectOpt, out_console, print_json, user_errors

# the solve's progress steps (workflows/solve.py, engine/solutions.py) as the bar names them: the search's
# rounds count pivot grasps decided, verification its witness rounds, partial designs their subsets
_SEARCH = "pivot grasps decided"
STEPS = {"load": "reading and indexing the parts' labelings: parts",
         "reduce": f"round 1/3, pairwise reduction: {_SEARCH}", "greedy": f"round 2/3, greedy chains: {_SEARCH}",
         "exhaustive": f"round 3/3, exhaustive search: {_SEARCH}", "done": f"search done: {_SEARCH}",
         "designs": "designs (non-maximum suppression)", "verify": "verifying: witness rounds",
         "subsets": "partial designs: part subsets searched"}


def register(app: typer.Typer) -> None:
    """Add the commands to the main app (called by plugin/cli.py)."""
    app.command("solve")(solve)
    app.command("designs")(designs)


@user_errors
def solve(
    parts: Optional[str] = typer.Option(None, "--parts", help="Comma-separated part names (default: all parts)."),
    top: int = typer.Option(10, "--top", "-k", help="How many designs to list."),
    eps_d: Optional[float] = typer.Option(None, "--eps-d", help="Edge-length tolerance in % (default: the "
                                                                "project's eps_d_pct)."),
    eps_gamma: Optional[float] = typer.Option(None, "--eps-gamma", help="Triangle-angle tolerance in degrees."),
    eps_phi: Optional[float] = typer.Option(None, "--eps-phi", help="Normal-to-plane angle tolerance in degrees."),
    eps_theta: Optional[float] = typer.Option(None, "--eps-theta", help="In-plane normal angle tolerance in "
                                                                        "degrees (circular)."),
    simulate: int = typer.Option(0, "--simulate", help="Then export and check the best K buildable designs in "
                                                       "MuJoCo and rank them by it (the sim extra).", metavar="K"),
    project: Optional[Path] = ProjectOpt,
    as_json: bool = JsonOpt,
):
    """Find the gripper designs common to the parts, verify them on every part, rank and store them.

    The best verified designs are checked against every template the project allows
    (gripper.templates, in each template's sizes, smallest first): designs some template
    builds rank first, and the "buildable" column says which template and size builds each
    (or, for each template, the first check that fails). `gripdesign export ID` then uses
    the first template that builds the design. gripper.check_top (8) and
    gripper.buildable_wanted (3) in gripdesign.toml bound how many designs are checked.

    Example:  gripdesign solve --parts bracket,housing --top 5 --eps-d 5

    Ranked by physics:  gripdesign solve --simulate 3
    """
    from gripdesign.engine.errors import GripError
    from gripdesign.store.catalog import Project
    from gripdesign.workflows.solve import SolveRequest
    from gripdesign.workflows.solve import solve as run

    if simulate:
        from gripdesign.workflows.simulate import require_engine

        if simulate < 0:
            raise GripError(f"--simulate must be at least 1, got {simulate}")
        require_engine()
    names = None if parts is None else tuple(n for n in parts.split(",") if n.strip())
    req = SolveRequest(parts=names, top=top, eps_d_pct=eps_d, eps_gamma_deg=eps_gamma, eps_phi_deg=eps_phi,
                       eps_theta_deg=eps_theta)
    with Bar("solving", quiet=as_json) as bar:
        def progress(step: str, done: int, total: int) -> None:
            bar.step(STEPS.get(step, step), done, total)

        res = run(project, req, progress=progress, message=bar.note)
    if simulate:
        from gripdesign.plugin.cli_simulate import print_ranking, stage
        from gripdesign.store.designs import summary
        from gripdesign.workflows.simulate import simulate_top

        with Bar("simulating", quiet=as_json) as bar:
            ranked = simulate_top(project, simulate, progress=stage(bar), message=bar.note)
        with Project.open(project, read_only=True) as pr:
            res = dict(summary(pr.con, req.top), simulated=ranked)
    if as_json:
        print_json(res)
        return
    print_summary(res)
    if simulate:
        print_ranking(res["simulated"])


@user_errors
def designs(
    top: Optional[int] = typer.Option(None, "--top", "-k", help="How many designs to list (default: all)."),
    project: Optional[Path] = ProjectOpt,
    as_json: bool = JsonOpt,
):
    """List the designs of the last solve (the ids `export` takes), with their buildability.

    Example:  gripdesign designs --json
    """
    from gripdesign.engine.errors import GripError
    from gripdesign.store import designs as store
    from gripdesign.store.catalog import Project

    if top is not None and top < 1:
        raise GripError(f"--top must be at least 1, got {top}")
    with Project.open(project, read_only=True) as pr:
        res = store.summary(pr.con, top)
    if res is None:
        raise GripError("no designs yet: run `gripdesign solve` first")
    if as_json:
        print_json(res)
        return
    print_summary(res)


def _deg(x: float) -> str:
    return f"{math.degrees(x):.1f}"


def _config(f: dict) -> str:
    return (f"d {f['d']:.1f} mm, gamma {_deg(f['gamma1'])}/{_deg(f['gamma2'])}, "
            f"phi {_deg(f['phi1'])}/{_deg(f['phi2'])}/{_deg(f['phi3'])}, "
            f"theta {_deg(f['theta1'])}/{_deg(f['theta2'])}/{_deg(f['theta3'])}")


def buildable_text(verdicts) -> str:
    """The buildable column: each template that builds the design (with its size), else for
    each template its first failing check; "not checked" when solve did not check it."""
    if verdicts is None:
        return "not checked"
    built = [v["template"] + (f" {v['size']}" if v.get("size") is not None else "") for v in verdicts if v["passed"]]
    if built:
        return "yes: " + ", ".join(built)
    return "no: " + "; ".join(f"{v['template']} {v['failed'][0] if v['failed'] else '?'}" for v in verdicts)


def _physics(d: dict) -> str:
    """The design's physics checks (one line per template simulated): holds, or the parts that fail."""
    lines = []
    for s in d.get("simulations", []):
        bad = [p["part"] for p in s["parts"] if not p["holds"]]
        lines.append(f"{s['template']}: " + ("holds" if not bad else "fails " + ", ".join(bad)))
    return "\n".join(lines) or "-"


def _table(rows: list[dict], title: str) -> Table:
    t = Table("id", "worst Q", "buildable", "configuration (deg, mm)",
              escape("parts: grasp [contacts] stored Q -> verified Q"), "physics (MuJoCo)", title=title,
              title_justify="left")
    for d in rows:
        per = "\n".join(f"{p['part']}: {p['grasp_id']} {p['contacts']} {p['q']:.3f} -> {p['verified_q']:.3f}"
                        for p in d["parts"])
        t.add_row(str(d["id"]), f"{d['worst_q']:.4f}", escape(buildable_text(d.get("buildable"))),
                  _config(d["features"]), escape(per), escape(_physics(d)))
    return t


def print_summary(res: dict) -> None:
    """The rich rendering of designs.summary()."""
    n = len(res["parts"])
    if res["designs"]:
        out_console.print(_table(res["designs"], f"designs common to all {n} parts ({', '.join(res['parts'])})"))
        out_console.print(f"{res['n_taking']:,} pivot grasps take part; best design: {res['designs'][0]['id']} "
                          "(use `gripdesign export ID`)", markup=False)
        _buildable_note(res)
        return
    out_console.print(f"no design covers all {n} parts ({', '.join(res['parts'])}).", markup=False)
    if res["partial"]:
        out_console.print(_table(res["partial"], "best partial designs (each covers the parts listed)"))
    if res["cover"]:
        how = ("exact" if res["cover_exact"] else
               f"greedy: at most {res['cover_ratio_bound']:.2f} x the fewest, and no fewer than "
               f"{res['cover_lower_bound']} exist")
        out_console.print(f"smallest set of designs covering every part ({len(res['cover'])}, {how}): "
                          + ", ".join(str(i) for i in res["cover"]), markup=False)
    else:
        out_console.print("no set of designs covers every part: some part has no verified grasp.", markup=False)


def _buildable_note(res: dict) -> None:
    """One line on how many checked designs each allowed template builds."""
    checked = res.get("buildable_checked")
    if checked is None:
        return
    counts = ", ".join(f"{t} {n}" for t, n in (res.get("buildable_counts") or {}).items())
    best = res.get("best_buildable")
    tail = f"best buildable design: {best}" if best is not None else "no checked design is buildable"
    out_console.print(f"buildability checked on the best {checked} designs: {counts or 'no templates'}; {tail}",
                      markup=False)
