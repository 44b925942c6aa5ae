"""The `gripdesign` command line (typer). Each command is a few lines over store/ and engine/."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path
from typing import Optional

import typer
from rich import box
from rich.table import Table
from typer.core import TyperGroup

from gripdesign.plugin.common import Bar, JsonOpt, ProjectOpt, err_console, fail, out_console, print_json, user_errors

try:  # typer >= 0.20 carries its own copy of click
    from typer._click import exceptions as _cx
except ImportError:  # older typer runs on click itself
    from click import exceptions as _cx

_NO_ARGS = getattr(_cx, "NoArgsIsHelpError", ())
_ABORT = tuple({typer.Abort, getattr(_cx, "Abort", typer.Abort)})


class OneLineErrors(TyperGroup):
    """The command group: a usage mistake (unknown option, a value of the wrong type) is reported like
    a GripError, one "error: ..." line on stderr and exit code 2, instead of click's framed panel."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except _NO_ARGS as exc:  # bare `gripdesign`: the help text, as before
            sys.stdout.write(exc.format_message() + "\n")
            sys.exit(exc.exit_code)
        except _cx.UsageError as exc:
            hint = f" (see `{exc.ctx.command_path} --help`)" if exc.ctx is not None else ""
            sys.exit(fail(exc.format_message() + hint, code=exc.exit_code).exit_code)
        except _cx.ClickException as exc:
            sys.exit(fail(exc.format_message(), code=exc.exit_code).exit_code)
        except _ABORT:
            sys.exit(fail("aborted", code=1).exit_code)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=OneLineErrors,
    name="gripdesign",
    help="Design ONE 3-finger gripper that grasps a whole family of parts.\n\n"
         "Example:  gripdesign init line-7 && cd line-7 && gripdesign add-part bracket.stl",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},
)


@app.command()
@user_errors
def init(directory: Path = typer.Argument(Path("."), help="Project folder to create (default: here).")):
    """Create a project: gripdesign.toml (every setting, commented) and the store.

    Example:  gripdesign init line-7
    """
    from gripdesign.store.catalog import Project

    pr = Project.init(directory)
    pr.close()
    out_console.print(f"created project {pr.path}  (settings: {pr.path / 'gripdesign.toml'})", markup=False)


@app.command("add-part")
@user_errors
def add_part(
    file: Path = typer.Argument(..., help="Part file: STL, OBJ, PLY, OFF, GLB/GLTF, STEP/STP."),
    name: Optional[str] = typer.Option(None, "--name", "-n", help="Part name (default: the file name)."),
    units: str = typer.Option("mm", "--units", "-u", help="Length unit of the file: mm, cm, m or in (STEP carries "
                                                          "its own)."),
    contacts: Optional[int] = typer.Option(None, "--contacts", "-c", help="Contact candidates (default: the "
                                                                          "project's contacts_per_part)."),
    mass: Optional[float] = typer.Option(None, "--mass", help="Part mass in kg: raises the bound to m a / F."),
    accel: float = typer.Option(0.0, "--accel", help="Extra acceleration in m/s^2, added to gravity (with --mass)."),
    q_min: Optional[float] = typer.Option(None, "--q-min", help="This part's bound: keep grasps with Q > Q (default: "
                                                                "the project's grasp.q_min; --mass may raise it)."),
    replace: bool = typer.Option(False, "--replace", help="Replace a part of the same name."),
    allow_open: bool = typer.Option(False, "--allow-open", help="Accept an open mesh; its centre of mass and volume "
                                                                "then come from its convex hull."),
    workers: Optional[int] = typer.Option(None, "--workers", help="Threads for the enumeration (default: all cores)."),
    count_fc: bool = typer.Option(False, "--count-fc", help="Also count the triplets in force closure (the parts "
                                                            "table's n_fc): slower, the kept grasps are the same."),
    executor: str = typer.Option("local", "--executor", help="Where the triplets are decided: local (threads here), "
                                                             "ray (RAY_ADDRESS's cluster, else an embedded Ray) or "
                                                             "ray=ADDRESS (a running cluster: auto, HOST:PORT or "
                                                             "ray://HOST:PORT). Ray needs the ray extra; the shards "
                                                             "are the same either way."),
    project: Optional[Path] = ProjectOpt,
    as_json: bool = JsonOpt,
):
    """Load a part, decide every contact triplet exactly and store its FCGS.

    Example:  gripdesign add-part housing.stl --units mm --mass 0.4

    A lower bound for one part:  gripdesign add-part carton.stl --q-min 0.05

    On a Ray cluster:  gripdesign add-part housing.stl --executor ray=auto
    """
    from gripdesign.workflows.parts import AddRequest
    from gripdesign.workflows.parts import add_part as run

    req = AddRequest(file=file, name=name, units=units, contacts=contacts, mass=mass, accel=accel, replace=replace,
                     allow_open=allow_open, workers=workers, executor=executor, count_fc=count_fc, q_min=q_min)
    with Bar(f"deciding triplets of {file.name}", quiet=as_json) as bar:
        res = run(project, req, progress=bar.update, message=bar.note)
    if as_json:
        print_json(res)
        return
    _print_part_summary(res)


def _fc_text(n_fc, short: bool = False) -> str:
    """The force-closure count, or why there is none."""
    if n_fc is not None:
        return f"{n_fc:,}"
    return "-" if short else "not counted (add-part --count-fc counts it)"


def _count_text(n: int) -> str:
    """A count for a narrow table column: exact below 100,000, else in k or M to 3 figures."""
    if n < 100_000:
        return f"{n:,}"
    return f"{n / 1e3:.0f}k" if n < 999_500 else f"{n / 1e6:.3g}M"


def _best_text(res: dict) -> str:
    """best Q, with the contacts reaching it when known."""
    if res["best_q"] is None:
        return "-"
    who = "" if not res.get("best_contacts") else "  (contacts " + ", ".join(map(str, res["best_contacts"])) + ")"
    return f"{res['best_q']:.4f}{who}"


def _print_part_summary(res: dict) -> None:
    head = "reused the stored FCGS (same file and settings)" if res["reused"] else "stored"
    out_console.print(f"{head}: part {res['name']!r} (id {res['part_id']})", markup=False)
    for r in res["repairs"]:
        out_console.print(f"  repaired: {r}", markup=False)
    rows = [("faces", f"{res['n_faces']:,}"), ("contacts", f"{res['n_contacts']:,}"),
            ("triplets decided", f"{res['n_triplets']:,}"), ("force closure", _fc_text(res["n_fc"])),
            (f"kept (Q > {res['q_part']:.4g})", f"{res['n_grasps']:,}"), ("best Q", _best_text(res)),
            ("torque scale", res["torque_scale"]), ("seconds", f"{res['seconds']:.2f}")]
    table = Table(show_header=False, box=None, pad_edge=False)
    for k, v in rows:
        table.add_row(f"  {k}", v)
    out_console.print(table)
    for k, line in enumerate(res.get("advice") or ()):
        out_console.print(("note: " if k == 0 else "  - ") + line, markup=False, soft_wrap=True)


@app.command("parts")
@user_errors
def parts(project: Optional[Path] = ProjectOpt, as_json: bool = JsonOpt):
    """List the project's parts with their FCGS figures.

    Example:  gripdesign parts --json
    """
    from gripdesign.workflows.parts import list_parts

    rows = list_parts(project, message=lambda t: err_console.print(t, markup=False, soft_wrap=True))
    if as_json:
        print_json({"parts": rows})
        return
    if not rows:
        out_console.print("no parts yet: add one with `gripdesign add-part FILE`")
        return
    counted = any(r["n_fc"] is not None for r in rows)  # the FC column only when some part has it
    heads = ["id", "name", "contacts"] + (["FC"] if counted else []) + ["kept", "best Q", "q_part", "scale", "s"]
    table = Table(*heads, box=box.SIMPLE_HEAD, pad_edge=False, padding=(0, 1))
    for r in rows:
        best = "-" if r["best_q"] is None else f"{r['best_q']:.4f}"
        fc = [_count_text(r["n_fc"]) if r["n_fc"] is not None else _fc_text(None, short=True)] if counted else []
        table.add_row(str(r["part_id"]), r["name"], f"{r['n_contacts']:,}", *fc, _count_text(r["n_grasps"]), best,
                      f"{r['q_part']:.3g}", r["torque_scale"], f"{r['seconds']:.1f}")
    for c in table.columns[2:]:
        c.justify, c.no_wrap = "right", True
    table.columns[1].overflow = "fold"  # a long name folds; the figures stay whole
    out_console.print(table)
    few = [r["name"] for r in rows if r["advice"]]
    if few:
        out_console.print(f"note: {', '.join(few)} keep{'s' if len(few) == 1 else ''} fewer than 10 grasps: "
                          "`gripdesign parts --json` gives the ways out", markup=False, soft_wrap=True)


@app.command("remove-part")
@user_errors
def remove_part(name: str = typer.Argument(..., help="Name of the part to remove."),
                project: Optional[Path] = ProjectOpt, as_json: bool = JsonOpt):
    """Remove a part and its stored FCGS.

    Example:  gripdesign remove-part bracket
    """
    from gripdesign.workflows.parts import remove_part as run

    row = run(project, name, message=lambda t: err_console.print(t, markup=False))
    if as_json:
        print_json({"removed": row["name"], "part_id": row["part_id"]})
        return
    out_console.print(f"removed part {row['name']!r} (id {row['part_id']})", markup=False)


# Faces written in their own modules register their commands here.
for _mod in ("gripdesign.plugin.cli_solve", "gripdesign.plugin.cli_export", "gripdesign.plugin.cli_simulate",
             "gripdesign.plugin.cli_demo", "gripdesign.plugin.cli_check", "gripdesign.plugin.freecad_install"):
    if importlib.util.find_spec(_mod) is not None:
        _m = importlib.import_module(_mod)
        if hasattr(_m, "register"):
            _m.register(app)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
