"""Executors for the triplet enumeration: local threads (the default, embedded) or Ray tasks; the one
executors module (engine.quality and engine.bestq run their blocks through one of these).

``--executor`` values (add-part):

- ``local``: ThreadExecutor, ``--workers`` threads in this process (default).
- ``ray``: Ray tasks. If this process is already connected to Ray, that session is used; else,
  if ``RAY_ADDRESS`` is set, that cluster is joined (Ray's own convention, e.g. under
  ``ray job submit``); else a private Ray is started on this machine with ``--workers`` CPUs
  (default: all cores), no dashboard, and shut down at exit.
- ``ray=ADDRESS``: join an existing cluster: ``auto`` (the cluster started on this machine by
  ``ray start``), ``HOST:PORT`` (its GCS port, 6379 by default) or ``ray://HOST:PORT`` (Ray Client,
  10001 by default). The cluster is left running at exit; this process only disconnects.

Every executor runs the same blocks (engine.quality.triplet_blocks: they depend on the number of
contacts alone) through the same function, and results come back in block order, so the shards
are byte-identical whichever executor ran them. Remote nodes must be able to import gripdesign
(the same version installed on every node; README "Running on a Ray cluster").
"""
from __future__ import annotations

import contextlib
import dataclasses
import itertools
import logging
import os
import socket
from collections import deque
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from gripdesign.engine.errors import GripError

__all__ = ["CONNECT_TIMEOUT_S", "RayExecutor", "ThreadExecutor", "make_executor", "parse_executor"]
CONNECT_TIMEOUT_S = 5.0  # a cluster address that accepts no TCP connection in this time is refused
_USE = "use local, ray or ray=ADDRESS with ADDRESS auto, HOST:PORT or ray://HOST:PORT"
_INSTALL = "the ray executor needs the ray extra: pip install 'gripdesign[ray]'"
_RAY_FAILURES = (ConnectionError, RuntimeError, TimeoutError, ValueError)  # what ray.init raises when it cannot


def usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the OS has one, else the core count)."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


class ThreadExecutor:
    """The default, embedded executor: ``workers`` threads in this process (the kernel releases the GIL).

    The executor protocol enumerate_blocks needs: run(fn, shared, items, window) yields
    fn(shared, item) for each item, in item order, with at most ``window`` items in flight.
    """

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def run(self, fn, shared, items, window: int):
        items = list(items)
        with ThreadPoolExecutor(max_workers=self.workers) as pool:
            pending = deque(pool.submit(fn, shared, it) for it in items[:window])
            for k in range(len(items)):
                got = pending.popleft().result()
                if k + window < len(items):
                    pending.append(pool.submit(fn, shared, items[k + window]))
                yield got


def parse_executor(spec: str, path=None) -> tuple[str, str | None]:
    """("local", None) | ("ray", None) | ("ray", ADDRESS) from an --executor value; GripError otherwise.

    ADDRESS is passed to ray.init(address=...) as given: "auto", "HOST:PORT" or "ray://HOST:PORT".
    """
    if spec in ("local", "ray"):
        return spec, None
    if not isinstance(spec, str) or not spec.startswith("ray="):
        raise GripError(f"unknown --executor {spec!r} ({_USE})", path)
    address = spec[len("ray="):]
    if address != "auto":
        _host_port(address, f"--executor {spec!r}", path)
    return "ray", address


def _host_port(address: str, what: str, path=None) -> tuple[str, int]:
    """(host, port) of a "HOST:PORT" or "ray://HOST:PORT" address; GripError naming what otherwise."""
    rest = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = rest.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host  # [IPv6]:PORT
    ok = (sep and host and port.isdigit() and 0 < int(port) < 65536
          and not any(c.isspace() or c in "/@?#" for c in host))
    if not ok:
        raise GripError(f"{what}: {address!r} is not a Ray address ({_USE})", path)
    return host, int(port)


@contextlib.contextmanager
def make_executor(spec: str, workers: int | None = None, path=None, message=None, parsed=None):
    """The executor an --executor value names, as a context manager (Ray is connected inside it only).
    ``parsed``: parse_executor(spec) when the caller has checked the value already.

    workers: threads of the local executor, CPUs of an embedded Ray (default: all cores; a
    cluster's size is its own); message(text) gets one note naming the Ray cluster used.
    """
    kind, address = parsed if parsed is not None else parse_executor(spec, path)
    if kind == "local":
        yield ThreadExecutor(workers)
        return
    ray = _import_ray(path)
    with _ray_session(ray, address, workers, spec, path) as where:
        executor = RayExecutor(ray, where, spec, path)
        if message is not None:
            message(f"ray: {executor.workers} CPU{'s' if executor.workers != 1 else ''} ({where})")
        yield executor


def _import_ray(path=None):
    try:
        import ray
    except ImportError:
        raise GripError(_INSTALL, path) from None
    return ray


@contextlib.contextmanager
def _ray_session(ray, address: str | None, workers: int | None, spec: str, path=None):
    """Connect this process to Ray for the with-block; yields a few words naming the cluster."""
    if ray.is_initialized():  # a caller that runs inside its own Ray session keeps it
        yield "this process's Ray session"
        return
    env = os.environ.get("RAY_ADDRESS", "").strip()
    if address is None and not env:
        try:
            ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, include_dashboard=False,
                     log_to_driver=False, logging_level=logging.WARNING)
        except _RAY_FAILURES as exc:
            raise GripError(f"--executor 'ray': cannot start an embedded Ray ({_first_line(exc)})", path) from None
        where = "embedded"
    else:
        where = address or f"{env} from RAY_ADDRESS"
        _connect(ray, address or env, f"--executor {spec!r}" if address else f"RAY_ADDRESS={env!r}", path)
    try:
        yield where
    finally:
        ray.shutdown()  # stops an embedded Ray; only disconnects from a cluster, which keeps running


def _connect(ray, address: str, what: str, path=None) -> None:
    """ray.init(address=...) after a short reachability check (Ray itself retries a dead address for long).

    what: the option or variable that named the address, for the error line.
    """
    if address != "auto":
        host, port = _host_port(address, what, path)
        try:
            socket.create_connection((host, port), timeout=CONNECT_TIMEOUT_S).close()
        except OSError as exc:
            raise GripError(f"{what}: cannot reach the Ray cluster at {address} "
                            f"({exc.strerror or exc.__class__.__name__})", path) from None
    try:
        ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
    except _RAY_FAILURES as exc:
        raise GripError(f"{what}: cannot connect to the Ray cluster at {address} ({_first_line(exc)})",
                        path) from None


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [exc.__class__.__name__])[0]


class RayExecutor:
    """The executor protocol of ThreadExecutor over Ray tasks.

    run(fn, shared, items, window) puts ``shared`` in the object store once, runs fn(shared, item)
    as one Ray task per item with at most ``window`` in flight, and yields the results in item
    order. ``workers`` is the cluster's CPU count (enumerate_blocks sizes the window from it).
    """

    def __init__(self, ray, where: str = "", spec: str = "ray", path=None):
        self._ray, self.where, self._spec, self._path = ray, where, spec, path
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))

    def run(self, fn, shared, items, window: int):
        ray = self._ray
        task = ray.remote(num_cpus=1)(_call)
        boxed = [ray.put(shared)]  # in a list: the task gets the reference, not the MB-sized value
        items = iter(items)
        pending = deque(task.remote(fn, boxed, it) for it in itertools.islice(items, max(1, window)))
        try:
            while pending:
                got = self._get(pending.popleft())
                pending.extend(task.remote(fn, boxed, it) for it in itertools.islice(items, 1))
                yield got
        finally:
            for ref in pending:  # a consumer that stops early (an error, ^C) leaves nothing running
                ray.cancel(ref)

    def _get(self, ref):
        """The task's result, its arrays writable like the local executor's (Ray hands them out read-only)."""
        try:
            return _writable(self._ray.get(ref))
        except self._ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, (ImportError, ModuleNotFoundError)):
                raise GripError(f"--executor {self._spec!r}: the Ray workers ({self.where}) cannot import "
                                f"gripdesign ({cause}); install gripdesign on every node", self._path) from None
            raise


_SHARED: dict = {}  # in a Ray worker process: the last shared value, made writable (one copy per process)


def _call(fn, boxed: list, item):
    """One Ray task: fn(shared, item), shared fetched once per worker process from boxed = [ObjectRef].

    Ray hands numpy arrays out of its object store read-only; the compiled kernel is called on
    writable copies, exactly the arrays (and the compiled code) of the local executor.
    """
    key = boxed[0].hex()
    if key not in _SHARED:
        import ray

        _SHARED.clear()
        _SHARED[key] = _writable(ray.get(boxed[0]))
    return fn(_SHARED[key], item)


def _writable(value):
    """value with every read-only numpy array in it (in tuples, lists, dataclass fields) a writable copy."""
    if isinstance(value, np.ndarray):
        return value if value.flags.writeable else value.copy()
    if isinstance(value, (tuple, list)):
        return type(value)(_writable(v) for v in value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.replace(value, **{f.name: _writable(getattr(value, f.name))
                                             for f in dataclasses.fields(value) if f.init})
    return value
