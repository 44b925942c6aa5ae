"""Benchmark: what the buildability checks add to a solve, side by side in one process.

    python tests/bench/bench_buildable.py                  # the demo's parts at 400 contacts
    python tests/bench/bench_buildable.py --family small   # the 45 mm family of tests/small_family.py
    python tests/bench/bench_buildable.py --reps 5

Builds the project once (under $TMPDIR/gripdesign-bench/), solves it once to warm up, then
alternates solves without the checks (workflows.buildable.BUILDABLE_WANTED = 0: no design is
judged) and with them (the defaults), and prints each solve's wall and CPU time (the
process's user + system; DuckDB's two threads make a solve's CPU exceed its wall on an idle
machine), the solve's own `seconds` and `buildable_seconds`, the medians and their ratios, and the main
thread's CPU inside the checks (workflows.buildable.check_designs, time.thread_time). Note the machine's load (`uptime`) next
to the figures: the cores may be shared. To compare two versions, run this script from a checkout of
each, alternately, on the same project.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _project(family: str, contacts: int) -> Path:
    from gripdesign.store.catalog import Project
    from gripdesign.workflows.demo import PAPER_PARTS, example_file
    from gripdesign.workflows.parts import AddRequest, add_part

    root = Path(tempfile.gettempdir()) / "gripdesign-bench" / f"buildable-{family}-{contacts}"
    proj = root / "proj"
    if (proj / "gripdesign.toml").is_file():
        return proj
    Project.init(proj).close()
    if family == "demo":
        files = [example_file(n) for n in PAPER_PARTS]
    else:
        from small_family import write_family

        files = write_family(root / "parts")
    for f in files:
        add_part(proj, AddRequest(file=f, contacts=contacts))
    return proj


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--family", choices=("demo", "small"), default="demo")
    ap.add_argument("--contacts", type=int, default=None, help="contacts per part (demo 400, small 250)")
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args(argv)
    from gripdesign.workflows import buildable
    from gripdesign.workflows.solve import SolveRequest, solve

    contacts = args.contacts or (400 if args.family == "demo" else 250)
    proj = _project(args.family, contacts)
    solve(proj, SolveRequest())  # warm: imports and caches
    checks_cpu, judge = [], buildable.check_designs

    def timed(*a, **k):
        t = time.thread_time()
        try:
            return judge(*a, **k)
        finally:
            if buildable.BUILDABLE_WANTED:  # the solves with checks only
                checks_cpu.append(time.thread_time() - t)

    buildable.check_designs = timed
    wanted = buildable.BUILDABLE_WANTED
    rows = {0: [], wanted: []}
    for _ in range(args.reps):
        for w in (0, wanted):
            buildable.BUILDABLE_WANTED = w
            t0, c0 = time.perf_counter(), os.times()
            s = solve(proj, SolveRequest())
            c1 = os.times()
            cpu = c1.user - c0.user + c1.system - c0.system
            rows[w].append((time.perf_counter() - t0, cpu, s["seconds"], s["buildable_seconds"], s["buildable_checked"]))
    buildable.BUILDABLE_WANTED, buildable.check_designs = wanted, judge
    print(f"{args.family} family, {contacts} contacts, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    for w, label in ((0, "without checks"), (wanted, "with checks")):
        for wall, cpu, sec, bsec, n in rows[w]:
            print(f"  {label:15s} wall {wall:6.2f} s  cpu {cpu:6.2f} s  solve {sec:6.2f} s  checks {bsec:6.2f} s  "
                  f"({n} designs checked)")
    for i, what in ((0, "wall"), (1, "cpu")):
        base = statistics.median(r[i] for r in rows[0])
        full = statistics.median(r[i] for r in rows[wanted])
        print(f"median {what}: without {base:.2f} s, with {full:.2f} s, ratio {full / base:.2f} "
              f"(+{100 * (full / base - 1):.0f} %)")
    print(f"median main-thread cpu in the checks: {statistics.median(checks_cpu):.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
