"""Locking: the project's writer lock and opening the DuckDB catalog while another process holds it.

One process writes (under an flock on <project>/.gripdesign.lock, dropped by the kernel when its
holder dies) and the catalog file is held only for a write's transaction, so readers wait at most
for that moment (GRIPDESIGN_LOCK_WAIT seconds, default 600).
"""
from __future__ import annotations

import contextlib
import fcntl
import os
import re
import time
from pathlib import Path

import duckdb

from gripdesign.engine.errors import GripError

LOCK_NAME = ".gripdesign.lock"


LOCK_WAIT_S = float(os.environ.get("GRIPDESIGN_LOCK_WAIT", "600"))


def _lock_wait_s() -> float:
    """Seconds to wait for the project lock or the catalog (GRIPDESIGN_LOCK_WAIT, read at each call)."""
    try:
        return max(0.0, float(os.environ.get("GRIPDESIGN_LOCK_WAIT", LOCK_WAIT_S)))
    except ValueError:
        return LOCK_WAIT_S


@contextlib.contextmanager
def project_lock(path: Path, message=None):
    """Exclusive writer lock on the project; calls message(text) once if it has to wait.

    Waits up to GRIPDESIGN_LOCK_WAIT seconds (default 600), then raises GripError
    "project busy". The lock is an flock on <project>/.gripdesign.lock: the kernel
    drops it when its holder dies, so a killed writer never leaves it held.
    """
    try:
        fh = open(path / LOCK_NAME, "a+")
    except OSError as exc:
        raise GripError(f"cannot open the project lock {LOCK_NAME} ({exc.strerror or exc})", path) from None
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if message is not None:
                message(f"waiting for another gripdesign process to finish writing {path} ...")
            deadline = time.monotonic() + _lock_wait_s()
            while True:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise GripError("project busy: another gripdesign process holds the lock "
                                        f"(waited {_lock_wait_s():g} s; GRIPDESIGN_LOCK_WAIT sets the wait)",
                                        path) from None
                    time.sleep(0.1)
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def duckdb_threads() -> int:
    """DuckDB worker threads for every connection gripdesign opens: the cores this process may use."""
    from gripdesign.engine.executors import usable_cores

    return usable_cores()


_HELD_BY = re.compile(r"Conflicting lock is held in (.*?) \(PID (\d+)\)")


def connect(db: Path, read_only: bool, message=None) -> duckdb.DuckDBPyConnection:
    """duckdb.connect, waiting (up to GRIPDESIGN_LOCK_WAIT s) while another process holds the file.

    DuckDB lets one process write or several read; a writer holds the file only for
    its transaction (see Project.commit_staged), so waits are short. message(text) is
    called once when the wait passes a second.
    """
    start = time.monotonic()
    told = False
    while True:
        try:
            return duckdb.connect(str(db), read_only=read_only)
        except duckdb.IOException as exc:
            text = str(exc).splitlines()[0]
            if "lock" not in text.lower():
                raise GripError(f"cannot open catalog ({text})", db) from None
            held = _HELD_BY.search(text)
            who = f"PID {held.group(2)} ({Path(held.group(1)).name})" if held else "another process"
            waited = time.monotonic() - start
            if waited > _lock_wait_s():
                raise GripError(f"project busy: the catalog is held by {who} (waited {waited:.0f} s; "
                                "GRIPDESIGN_LOCK_WAIT sets the wait)", db) from None
            if message is not None and not told and waited > 1.0:
                message(f"waiting for {who} to release the catalog {db} ...")
                told = True
            time.sleep(0.05)
        except duckdb.Error as exc:
            raise GripError(f"cannot open catalog ({str(exc).splitlines()[0]})", db) from None
