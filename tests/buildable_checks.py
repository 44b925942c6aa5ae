"""Shared checks of buildability: solve's stored verdicts against what export does."""
from __future__ import annotations

import re
import shutil
from pathlib import Path

from typer.testing import CliRunner

from cli_checks import error_line
from gripdesign.workflows import buildable
from gripdesign.store.catalog import Project
from gripdesign.store.designs import buildable_verdicts, load_design
from gripdesign.workflows.solve import SolveRequest, solve
from gripdesign.store.templates import project_toml


def cli(*args):
    """`gripdesign ARGS` in-process (progress off, wide console)."""
    from gripdesign.plugin.cli import app

    return CliRunner().invoke(app, [str(a) for a in args], env={"GRIPDESIGN_PROGRESS": "0", "COLUMNS": "200"})


def set_gripper_keys(proj, **values) -> None:
    """Set [gripper] keys of proj's gripdesign.toml (replacing a key's line, else adding it
    under the section header), as a user edits the file."""
    toml = Path(proj) / "gripdesign.toml"
    text = toml.read_text(encoding="utf-8")
    for key, value in values.items():
        line = f"{key} = {value!r}"
        text, n = re.subn(rf"^{key} = .*$", line, text, flags=re.M)
        if not n:
            text = text.replace("[gripper]\n", f"[gripper]\n{line}\n", 1)
    toml.write_text(text, encoding="utf-8")


def fully_checked_copy(project, target):
    """(copy of project at target, summary) solved again with every complete design checked."""
    shutil.copytree(project, target)
    set_gripper_keys(target, check_top=10_000, buildable_wanted=10_000)
    return target, solve(target, SolveRequest())


def _load(proj, design_id):
    with Project.open(proj, read_only=True) as pr:
        design = load_design(pr, design_id)
        return design, {pg.part: pr.mesh(pg.part_id) for pg in design.parts}


def assert_solve_and_export_agree(proj, tmp_path, export_all: bool = True):
    """For every checked design and every allowed template: export's verdict is the stored
    one, `export --template T` succeeds iff it passed, and a refusal names its first failing
    check; a design no template builds is refused without --template naming each template."""
    from gripdesign.workflows.export import export_stored_design

    with Project.open(proj, read_only=True) as pr:
        stored = buildable_verdicts(pr.con)
        settings, loads = pr.settings, buildable.part_loads(pr.settings, pr.parts())
        best = min((i for i, v in stored.items() if any(x["passed"] for x in v)), default=None)
    assert stored
    for design_id, verdicts in stored.items():
        design, meshes = _load(proj, design_id)
        again = buildable.judge_templates(design, meshes, settings, loads, project_toml(proj))
        assert [j.verdict.as_dict() for j in again] == verdicts, design_id
        for v in verdicts:
            if not export_all and not v["passed"]:
                continue
            out = tmp_path / f"d{design_id}_{v['template']}"
            if v["passed"]:
                doc, _ = export_stored_design(proj, design_id, template=v["template"], out=out)
                assert doc["passed"] and doc["template"]["size"] == v["size"]
            else:
                res = cli("export", design_id, "-p", proj, "--template", v["template"], "--out", out)
                line = error_line(res, f"export refused, {v['template']}", v["failed"][0] + ":")
                assert v["reasons"][0] in line and not out.exists()
        if not any(v["passed"] for v in verdicts):
            res = cli("export", design_id, "-p", proj, "--out", tmp_path / f"d{design_id}")
            words = [f"{v['template']}" for v in verdicts] + [v["failed"][0] for v in verdicts]
            line = error_line(res, "no allowed template builds it", *words)
            assert (f"the best buildable design is {best}" if best else "no checked design") in line


def check_call(proj) -> tuple:
    """(args, kwargs) of the workflows.buildable.check_designs call of one solve of proj (its
    designs, meshes, settings; tick and the check helpers left out)."""
    got, original = {}, buildable.check_designs

    def grab(*a, **k):
        got["call"] = (a, {key: v for key, v in k.items() if key not in ("tick", "pool")})
        return original(*a, **k)

    buildable.check_designs = grab
    try:
        solve(proj, SolveRequest())
    finally:
        buildable.check_designs = original
    return got["call"]
