"""The Ray executor (issue 8): `add-part --executor ray[=ADDRESS]` stores the same bytes as the local run.

The same asymmetric part (two triplet blocks) is added to one project with the default local
executor and to others with Ray: an embedded Ray started by gripdesign (`--executor ray`), and a
real local cluster started here with `ray start --head --block` on 127.0.0.1, joined by address
(`--executor ray=127.0.0.1:PORT`), through Ray Client (`ray=ray://127.0.0.1:PORT`) and through
RAY_ADDRESS (`--executor ray`). The FCGS,
labelings and mesh files must be byte-identical and the catalog rows equal (except the
timings). Bad specs, an unreachable address and a missing ray package are refused with one
line, exit 2, the project unchanged. RayExecutor's protocol (the shared value put once, at most
`window` tasks in flight, results in item order and writable, cancelling what is left when stopped
early) is checked on a stand-in for the ray module.
"""
from __future__ import annotations

import contextlib
import importlib.util
import operator
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import pytest
from cli_checks import error_line, ok

from gripdesign.engine.errors import GripError
from gripdesign.engine.quality import triplet_blocks
from gripdesign.store.catalog import Project
from gripdesign.engine.executors import RayExecutor, make_executor, parse_executor
from store_checks import FILES, stored

needs_ray = pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                               reason="the ray extra (pip install 'gripdesign[ray]') is not installed")

N = 120  # C(120, 3) = 280,840 triplets in two blocks
START_TIMEOUT_S = 90
RAY_CLI = "import sys; from ray.scripts.scripts import main; sys.argv[0] = 'ray'; sys.exit(main())"  # this Python's


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def part_file(tmp_path_factory, lumpy_mesh, write_part):
    return write_part(lumpy_mesh, tmp_path_factory.mktemp("ray") / "lumpy.stl")


@pytest.fixture(scope="module")
def local_run(tmp_path_factory, part_file):
    """The reference: the part added with the default local executor (in-process)."""
    from gripdesign.workflows.parts import AddRequest, add_part

    assert len(triplet_blocks(N)) >= 2
    pr = Project.init(tmp_path_factory.mktemp("local") / "proj")
    pr.close()
    add_part(pr.path, AddRequest(file=part_file, contacts=N, executor="local"))
    got = stored(pr.path)
    assert got["row"]["n_triplets"] == 280_840 and got["row"]["n_grasps"] > 100
    return got


def _add_with(run_cli, tmp_path, part_file, executor: str, name: str):
    proj = tmp_path / name
    ok(run_cli("init", proj))
    res = ok(run_cli("add-part", part_file, "-p", proj, "--contacts", N, "--executor", executor, "--json"))
    return proj, res


def _same_as_local(got: dict, local: dict) -> None:
    for k in FILES:
        assert got["bytes"][k] == local["bytes"][k], k
    assert got["row"] == local["row"]
    assert got["contacts"] == local["contacts"] and got["grid"] == local["grid"]


def _pids_naming(text: str) -> list[int]:
    """Ids of the live processes whose command line contains text (the cluster's own temp dir)."""
    found = []
    for entry in os.listdir("/proc"):
        if entry.isdigit() and int(entry) != os.getpid():
            try:
                with open(f"/proc/{entry}/cmdline", "rb") as f:
                    if text.encode() in f.read():
                        found.append(int(entry))
            except OSError:  # gone meanwhile
                continue
    return found


@pytest.fixture(scope="module")
def ray_cluster():
    """A real local Ray cluster (its own ports and temp dir, 2 CPUs): yields its addresses,
    {"gcs": "127.0.0.1:PORT", "client": "ray://127.0.0.1:PORT"} (Ray Client's port).

    `ray start --head --block` runs in the foreground; teardown sends it SIGTERM (it stops the
    cluster's processes), then kills by pid any process left whose command line names the temp dir.
    """
    port, client = _free_port(), _free_port()
    temp = tempfile.mkdtemp(prefix="gdray", dir="/tmp")  # short: Ray's socket paths live under it
    cmd = [sys.executable, "-c", RAY_CLI, "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
           "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}",
           "--node-ip-address=127.0.0.1", f"--ray-client-server-port={client}",
           f"--dashboard-agent-listen-port={_free_port()}", f"--metrics-export-port={_free_port()}"]
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
                            start_new_session=True)
    lines: list[str] = []
    started = threading.Event()

    def read():
        for line in proc.stdout:
            lines.append(line)
            if "Ray runtime started" in line:
                started.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        deadline = time.monotonic() + START_TIMEOUT_S
        while not started.wait(0.5) and proc.poll() is None and time.monotonic() < deadline:
            pass
        assert started.is_set(), "".join(lines[-30:])
        yield {"gcs": f"127.0.0.1:{port}", "client": f"ray://127.0.0.1:{client}"}
        assert proc.poll() is None, "the cluster stopped: " + "".join(lines[-30:])
    finally:
        proc.send_signal(signal.SIGTERM)  # `ray start --block` stops the cluster's processes
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
        for pid in _pids_naming(temp):  # any left behind: they name our temp dir, so they are ours
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        shutil.rmtree(temp, ignore_errors=True)


# ----------------------------------------------------------------------------- the spec
@pytest.mark.parametrize("spec, want", [
    ("local", ("local", None)), ("ray", ("ray", None)), ("ray=auto", ("ray", "auto")),
    ("ray=10.0.0.5:6379", ("ray", "10.0.0.5:6379")), ("ray=head.example:6379", ("ray", "head.example:6379")),
    ("ray=ray://10.0.0.5:10001", ("ray", "ray://10.0.0.5:10001")), ("ray=[::1]:6379", ("ray", "[::1]:6379")),
])
def test_executor_specs_are_parsed(spec, want):
    assert parse_executor(spec) == want


@pytest.mark.parametrize("spec", ["", "Local", "threads", "ray=", "ray:auto", "ray=host", "ray=host:",
                                  "ray=host:port", "ray=host:0", "ray=host:70000", "ray=http://host:8265",
                                  "ray=ray://host", "ray=a b:1", "ray= auto"])
def test_bad_executor_specs_are_refused(spec):
    with pytest.raises(GripError, match="--executor") as exc:
        parse_executor(spec, "part.stl")
    assert str(exc.value).startswith("part.stl: ") and "\n" not in str(exc.value)


def test_bad_spec_on_the_command_line(project, part_file, run_cli, tree_digest):
    before = tree_digest(project)
    error_line(run_cli("add-part", part_file, "-p", project, "--contacts", 20, "--executor", "ray=nowhere"),
               "--executor", "ray=nowhere")
    assert tree_digest(project) == before


def test_missing_ray_extra_names_the_install(project, part_file, run_cli, tree_digest, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    before = tree_digest(project)
    error_line(run_cli("add-part", part_file, "-p", project, "--contacts", 20, "--executor", "ray"),
               "pip install 'gripdesign[ray]'")
    assert tree_digest(project) == before


@needs_ray
def test_unreachable_address_is_refused_quickly(project, part_file, run_cli, tree_digest):
    before = tree_digest(project)
    address = f"127.0.0.1:{_free_port()}"  # nothing listens there
    line = error_line(run_cli("add-part", part_file, "-p", project, "--contacts", 20, "--executor", f"ray={address}"),
                      address, "cannot reach the Ray cluster")
    assert "refused" in line
    assert tree_digest(project) == before


@needs_ray
def test_unreachable_ray_address_variable_is_refused(project, part_file, run_cli, tree_digest, monkeypatch):
    address = f"127.0.0.1:{_free_port()}"
    monkeypatch.setenv("RAY_ADDRESS", address)
    before = tree_digest(project)
    error_line(run_cli("add-part", part_file, "-p", project, "--contacts", 20, "--executor", "ray"),
               f"RAY_ADDRESS='{address}'", "cannot reach the Ray cluster")
    assert tree_digest(project) == before


# ----------------------------------------------------------------------------- the protocol, on a stand-in ray
class _FakeRay:
    """The few calls RayExecutor makes, run synchronously at get() in reverse-submission order."""

    class exceptions:
        class RayTaskError(Exception):
            pass

    def __init__(self, cpus: float):
        self.cpus, self.puts, self.in_flight, self.most, self.cancelled = cpus, [], set(), 0, []

    def cluster_resources(self):
        return {"CPU": self.cpus, "memory": 1e9}

    def put(self, value):
        self.puts.append(value)
        return ("ref", len(self.puts) - 1)

    def remote(self, **options):
        fake = self

        class Task:
            def __init__(self, call):
                self.call = call

            def remote(self, fn, boxed, item):
                ref = ("task", item, fn, boxed[0])
                fake.in_flight.add(ref)
                fake.most = max(fake.most, len(fake.in_flight))
                return ref

        return Task

    def get(self, ref):
        _, item, fn, shared_ref = ref
        self.in_flight.remove(ref)
        return fn(self.puts[shared_ref[1]], item)

    def cancel(self, ref):
        self.cancelled.append(ref)
        self.in_flight.discard(ref)


def _pair(shared, item):
    return shared["tag"], item


@pytest.mark.parametrize("window", [1, 3, 50])
def test_ray_executor_puts_once_bounds_the_window_and_keeps_order(window):
    fake = _FakeRay(cpus=3.0)
    ex = RayExecutor(fake, "fake")
    assert ex.workers == 3
    got = list(ex.run(_pair, {"tag": "s"}, range(20), window))
    assert got == [("s", i) for i in range(20)]
    assert len(fake.puts) == 1 and fake.most == min(window, 20) and not fake.in_flight


def _frozen_arange(shared, item):
    out = np.arange(item + shared["tag"])
    out.flags.writeable = False  # as Ray's object store hands arrays out
    return out


def test_ray_executor_results_are_writable_like_the_local_ones():
    got = list(RayExecutor(_FakeRay(cpus=1.0), "fake").run(_frozen_arange, {"tag": 1}, [2, 0], 2))
    assert [a.tolist() for a in got] == [[0, 1, 2], [0]] and all(a.flags.writeable for a in got)


def test_ray_executor_cancels_what_is_left_when_stopped_early():
    fake = _FakeRay(cpus=2.0)
    run = RayExecutor(fake, "fake").run(_pair, {"tag": "s"}, range(10), 4)
    assert next(run) == ("s", 0)
    run.close()
    assert [r[1] for r in fake.cancelled] == [1, 2, 3, 4] and not fake.in_flight


def test_workers_that_cannot_import_gripdesign_get_the_install_hint():
    fake = _FakeRay(cpus=2.0)

    def get(ref):
        err = fake.exceptions.RayTaskError("task failed")
        err.cause = ModuleNotFoundError("No module named 'gripdesign'")
        raise err

    fake.get = get
    run = RayExecutor(fake, "10.0.0.5:6379", "ray=10.0.0.5:6379", "part.stl").run(_pair, {"tag": "s"}, range(3), 2)
    with pytest.raises(GripError, match="cannot import gripdesign .*install gripdesign on every node") as exc:
        next(run)
    assert str(exc.value).startswith("part.stl: --executor 'ray=10.0.0.5:6379': the Ray workers (10.0.0.5:6379)")


# ----------------------------------------------------------------------------- real Ray, same bytes
@needs_ray
def test_embedded_ray_stores_the_same_bytes(tmp_path, part_file, local_run, run_cli, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    proj, res = _add_with(run_cli, tmp_path, part_file, "ray", "embedded")
    assert "ray: " in res.stderr and "embedded" in res.stderr
    _same_as_local(stored(proj), local_run)
    import ray

    assert not ray.is_initialized()  # gripdesign started it, so gripdesign shut it down


@needs_ray
def test_ray_cluster_by_address_stores_the_same_bytes(tmp_path, part_file, local_run, ray_cluster, run_cli,
                                                     monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    gcs = ray_cluster["gcs"]
    proj, res = _add_with(run_cli, tmp_path, part_file, f"ray={gcs}", "by-address")
    assert f"ray: 2 CPUs ({gcs})" in res.stderr
    _same_as_local(stored(proj), local_run)
    # the cluster was only disconnected from: joining it again through RAY_ADDRESS works
    monkeypatch.setenv("RAY_ADDRESS", gcs)
    proj, res = _add_with(run_cli, tmp_path, part_file, "ray", "from-env")
    assert f"{gcs} from RAY_ADDRESS" in res.stderr
    _same_as_local(stored(proj), local_run)


@needs_ray
def test_make_executor_leaves_a_callers_ray_session_alone(ray_cluster, monkeypatch):
    import ray

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    ray.init(address=ray_cluster["gcs"], log_to_driver=False)
    try:
        with make_executor("ray=auto") as ex:
            assert ex.workers == 2 and list(ex.run(operator.getitem, (10, 20, 30), [2, 0], 1)) == [30, 10]
        assert ray.is_initialized()
    finally:
        ray.shutdown()
