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


def one_line(text: str) -> str:
    """text with every control character (newline, tab, escape ...) written as a Python escape."""
    return "".join(ch if ch.isprintable() or ch == " " else repr(ch)[1:-1] for ch in str(text))


def fail(message: str, code: int = 2) -> "typer.Exit":
    """Print one clear error line (control characters escaped) and return the Exit(code) to raise."""
    err_console.print(f"error: {one_line(message)}", markup=False, soft_wrap=True, highlight=False)
    return typer.Exit(code=code)


def user_errors(fn):
    """Turn GripError (a user mistake) into one line on stderr and exit code 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except GripError as exc:
            raise fail(str(exc)) from None
        except KeyboardInterrupt:
            err_console.print("interrupted; no half-written part is visible (`gripdesign check --repair` "
                              "removes any leftover files)")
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
    """Progress on stderr: a rich bar, or with quiet (--json) plain lines "progress: LABEL 12/40 (30%)"
    every 5 % that scripts and the FreeCAD workbench can read; nothing when GRIPDESIGN_PROGRESS=0."""

    def __init__(self, label: str, quiet: bool = False):
        self.silent = os.environ.get("GRIPDESIGN_PROGRESS") == "0"
        self.quiet = quiet or self.silent
        self.label = label
        self.progress: Optional[Progress] = None
        self.task = None
        self._last = -1

    def __enter__(self):
        if not self.quiet:
            self.progress = Progress(TextColumn("{task.description}", markup=False), BarColumn(), MofNCompleteColumn(),
                                     TimeElapsedColumn(), TimeRemainingColumn(), console=err_console, transient=True)
            self.progress.__enter__()
            self.task = self.progress.add_task(self.label, total=None)
        return self

    def update(self, done: int, total: int) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=done, total=total)
        elif not self.silent and total:
            pct = int(100 * done / total)
            if pct // 5 != self._last // 5 or (done == total and self._last != pct):
                self._last = pct
                sys.stderr.write(f"progress: {self.label} {done}/{total} ({pct}%)\n")
                sys.stderr.flush()

    def step(self, label: str, done: int, total: int) -> None:
        """Show ``label done/total``: a new label restarts the bar (and its ETA); quiet, a line per 5 %
        or per new label."""
        if label != self.label:
            self.label, self._last = label, -1
            if self.progress is not None:
                self.progress.reset(self.task, total=total, completed=done, description=label)
        self.update(done, total)

    def note(self, text: str) -> None:
        """A one-line note on stderr (shown even when the bar is hidden: it may say why we wait)."""
        if self.progress is not None:
            self.progress.console.print(one_line(text), markup=False, soft_wrap=True)
        else:
            err_console.print(one_line(text), markup=False, soft_wrap=True)

    def __exit__(self, *exc):
        if self.progress is not None:
            self.progress.__exit__(*exc)
