"""`gripdesign check [--repair]`: verify the store, remove crash debris."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gripdesign.plugin.common import JsonOpt, ProjectOpt, err_console, out_console, print_json, user_errors


def register(app: typer.Typer) -> None:
    @app.command("check")
    @user_errors
    def check(repair: bool = typer.Option(False, "--repair", help="Delete debris and drop damaged parts."),
              project: Optional[Path] = ProjectOpt, as_json: bool = JsonOpt):
        """Verify the project: catalog vs shard files, checksums, row counts, debris.

        Exit code 0 when sound (or repaired), 1 when problems remain.

        Example:  gripdesign check --repair
        """
        from gripdesign.workflows.check import check_project

        rep = check_project(project, repair=repair, message=lambda t: err_console.print(t, markup=False))
        if as_json:
            print_json(rep)
        else:
            for line in rep["problems"]:
                out_console.print(f"problem: {line}", markup=False)
            for line in rep["debris"]:
                out_console.print(f"debris: {line}", markup=False)
            for line in rep["repaired"]:
                out_console.print(f"repaired: {line}", markup=False)
            for line in rep.get("remaining", []):
                out_console.print(f"still: {line}", markup=False)
            if rep["ok"] and not rep["problems"] and not rep["debris"]:
                out_console.print("project is sound")
            elif rep["ok"]:
                out_console.print("project is sound now")
            elif not repair:
                out_console.print("run `gripdesign check --repair` to remove debris and damaged parts")
        if not rep["ok"]:
            raise typer.Exit(code=1)
