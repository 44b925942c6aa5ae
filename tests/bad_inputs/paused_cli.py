"""`gripdesign` with a pause point injected: the crash and concurrency tests' seam (tests only).

Run as ``python paused_cli.py ARGS...`` with TEST_PAUSE=PHASE in the environment: the CLI runs as the
console script would, with ``hook`` passed to the workflow, so that on first reaching PHASE
("enumerate", "shards", "commit", "cleanup" of add-part; "search", "verify", "store" of solve) the process writes the
file TEST_PAUSE_FILE (if set) and sleeps up to TEST_PAUSE_S seconds (default 3600), or until the
file TEST_RESUME_FILE exists (if set): a test can kill it there or let it go on. Production code
reads none of this; it only takes the optional ``hook`` argument.
"""
from __future__ import annotations

import functools
import os
import sys
import time
from pathlib import Path


def pause_hook(phase: str, marker: str | None, resume: str | None, seconds: float):
    """hook(at): pause once, the first time ``at == phase``."""
    done = []

    def hook(at: str) -> None:
        if at != phase or done:
            return
        done.append(at)
        if marker:
            Path(marker).write_text(at)
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not (resume and Path(resume).exists()):
            time.sleep(0.05)

    return hook


def main() -> None:
    hook = pause_hook(os.environ["TEST_PAUSE"], os.environ.get("TEST_PAUSE_FILE"),
                      os.environ.get("TEST_RESUME_FILE"), float(os.environ.get("TEST_PAUSE_S", "3600")))
    from gripdesign.workflows import parts, solve

    parts.add_part = functools.partial(parts.add_part, hook=hook)
    solve.solve = functools.partial(solve.solve, hook=hook)
    from gripdesign.plugin.cli import main as cli

    sys.argv = ["gripdesign", *sys.argv[1:]]
    cli()


if __name__ == "__main__":
    main()
