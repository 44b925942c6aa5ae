"""Real `gripdesign` processes for the reliability tests (crash, concurrency, determinism).

``command()`` is the installed console script (``pip install -e .`` puts it on PATH
next to the interpreter); ``env(**extra)`` the environment every child gets
(progress bars off, wide lines; TEST_PAUSE=PHASE runs paused_cli.py, which injects a pause point).
``wait_for(path, proc)`` waits until a paused child has written its marker.
The time limits are generous: the machine may be shared with other work.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path


PAUSED_CLI = Path(__file__).with_name("paused_cli.py")


def command(paused: bool = False) -> list[str]:
    """argv prefix of the `gripdesign` console script (the one next to this interpreter first), or of
    paused_cli.py (the same CLI with a pause point injected) when ``paused``."""
    if paused:
        return [sys.executable, str(PAUSED_CLI)]
    here = Path(sys.executable).parent / "gripdesign"
    if here.is_file():
        return [str(here)]
    found = shutil.which("gripdesign")
    assert found, "the gripdesign console script is not installed (pip install -e .)"
    return [found]


def env(**extra: str) -> dict[str, str]:
    out = {k: v for k, v in os.environ.items() if not k.startswith("GRIPDESIGN_")}
    out.update(GRIPDESIGN_PROGRESS="0", COLUMNS="200")
    out.update({k: str(v) for k, v in extra.items()})
    return out


def start(*args, stderr: Path | None = None, **extra) -> subprocess.Popen:
    """Start `gripdesign ARGS` with env(**extra); stdout is captured as text, stderr too, or written
    to the file ``stderr`` (so a test can watch it while the child runs)."""
    err = subprocess.PIPE if stderr is None else open(stderr, "w")
    try:
        return subprocess.Popen(command("TEST_PAUSE" in extra) + [str(a) for a in args], env=env(**extra), stdout=subprocess.PIPE,
                                stderr=err, text=True)
    finally:
        if stderr is not None:
            err.close()


def wait_for_text(path: Path, text: str, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    """Wait until the file path (a child's stderr) holds text."""
    deadline = time.monotonic() + timeout

    def said() -> str:
        return path.read_text() if path.exists() else ""

    while text not in said():
        if (proc.poll() is not None and text not in said()) or time.monotonic() > deadline:
            proc.kill()
            proc.wait()
            raise AssertionError(f"{text!r} never appeared; the child said:\n{path.read_text()}")
        time.sleep(0.02)


def run(*args, timeout: float = 300.0, **extra) -> subprocess.CompletedProcess:
    return subprocess.run(command("TEST_PAUSE" in extra) + [str(a) for a in args], env=env(**extra), capture_output=True, text=True,
                          timeout=timeout)


def wait_for(marker: Path, proc: subprocess.Popen, timeout: float = 300.0) -> None:
    """Wait until marker exists; fail with the child's output if it exits first or time runs out."""
    deadline = time.monotonic() + timeout
    while not marker.exists():
        if proc.poll() is not None:
            out, err = proc.communicate()
            raise AssertionError(f"child exited with {proc.returncode} before pausing:\n{out}\n{err}")
        if time.monotonic() > deadline:
            proc.kill()
            out, err = proc.communicate()
            raise AssertionError(f"child did not pause within {timeout} s:\n{out}\n{err}")
        time.sleep(0.02)


def finish(proc: subprocess.Popen, timeout: float = 300.0) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err
