"""Shared pieces of the CLI faces: the error convention, progress bars, JSON output."""
from __future__ import annotations

import functools
import json
import os
import sys
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

from gripdesign.engine.errors import GripError

err_console = Console(stderr=True, highlight=False)
out_console = Console(highlight=False)

ProjectOpt = typer.Option(None, "--project", "-p", help="Project folder (default: the one containing the cwd).",
                          file_okay=False, dir_okay=True)
JsonOpt = typer.Option(False, "--json", help="Print one JSON object instead of the table.")


def fail(message: str) -> "typer.Exit":
    """Print one clear error line and return the Exit(2) to raise."""
    err_console.print(f"error: {message}", markup=False, soft_wrap=True)
    return typer.Exit(code=2)


def user_errors(fn):
    """Turn GripError (a user mistake) into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except GripError as exc:
            raise fail(str(exc)) from None
        except KeyboardInterrupt:
            err_console.print("interrupted; the project is unchanged")
            raise typer.Exit(code=130) from None

    return wrapper


def print_json(obj) -> None:
    sys.stdout.write(json.dumps(obj, indent=2, default=_default) + "\n")


def _default(o):
    import numpy as np

    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


class Bar:
    """A rich progress bar on stderr (hidden when quiet or not a terminal and GRIPDESIGN_PROGRESS=0)."""

    def __init__(self, label: str, quiet: bool = False):
        self.quiet = quiet or os.environ.get("GRIPDESIGN_PROGRESS") == "0"
        self.label = label
        self.progress: Optional[Progress] = None
        self.task = None

    def __enter__(self):
        if not self.quiet:
            self.progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=True)
            self.progress.__enter__()
            self.task = self.progress.add_task(self.label, total=None)
        return self

    def update(self, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=done, total=total)

    def note(self, text: str) -> None:
        if self.progress is not None:
            self.progress.console.print(text, markup=False)
        elif not self.quiet:
            err_console.print(text, markup=False)

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
