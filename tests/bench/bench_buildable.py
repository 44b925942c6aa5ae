"""Benchmark: what the buildability checks add to a solve, side by side in one process.

    python tests/bench/bench_buildable.py                  # the demo's parts at 400 contacts
    python tests/bench/bench_buildable.py --family small   # the 45 mm family of tests/small_family.py
    python tests/bench/bench_buildable.py --reps 5
    python tests/bench/bench_buildable.py --base /tmp/main-copy   # before (that copy) and after, alternating

Builds the project once (under $TMPDIR/gripdesign-bench/), solves it once to warm up, then
alternates solves without the checks (workflows.buildable.BUILDABLE_WANTED = 0: no design is
judged) and with them (the defaults), and prints each solve's wall and CPU time (the
process's user + system; DuckDB's two threads make a solve's CPU exceed its wall on an idle
machine), the solve's own `seconds` and `buildable_seconds`, the medians and their ratios, and the main
thread's CPU inside the checks (workflows.buildable.check_designs, time.thread_time), side by side with
the CPU of the solves without checks: what the checks add, as the issue states its target (at most
+20 %). Note the machine's load (`uptime`) next to the figures: the cores may be shared.

--base DIR compares two versions side by side in one run: DIR holds another version's package as
DIR/gripdesign (e.g. `git archive main | tar -x -C DIR/gripdesign`, with the compiled
engine/_qkernel*.so copied in); each rep runs this script once on that version (PYTHONPATH=DIR) and
once on this checkout, alternately, on the same project, and prints both summaries.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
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
    ap.add_argument("--base", default=None, help="a folder holding another version as gripdesign/: compare")
    ap.add_argument("--json", action="store_true", help="print the summary as one JSON line")
    args = ap.parse_args(argv)
    if args.base:
        return _compare(args)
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
    summary = _summary(rows[0], rows[wanted], checks_cpu)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{args.family} family, {contacts} contacts, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    for w, label in ((0, "without checks"), (wanted, "with checks")):
        for wall, cpu, sec, bsec, n in rows[w]:
            print(f"  {label:15s} wall {wall:6.2f} s  cpu {cpu:6.2f} s  solve {sec:6.2f} s  checks {bsec:6.2f} s  "
                  f"({n} designs checked)")
    _print_summary(summary)
    return 0


def _summary(without: list, with_checks: list, checks_cpu: list) -> dict:
    """The medians of the two kinds of solve (rows: wall, cpu, seconds, buildable_seconds, checked)."""
    med = lambda rows, i: statistics.median(r[i] for r in rows)  # noqa: E731
    out = {"load": os.getloadavg()[0], "checks_cpu": statistics.median(checks_cpu)}
    for i, what in ((0, "wall"), (1, "cpu"), (2, "seconds")):
        out[what] = (med(without, i), med(with_checks, i))
    out["buildable_seconds"] = med(with_checks, 3)
    return out


def _print_summary(s: dict, label: str = "") -> None:
    """Side by side: each solve without and with the checks, and what the checks add."""
    for what in ("wall", "cpu", "seconds"):
        base, full = s[what]
        print(f"{label}median {what:7s}: without checks {base:.3f} s, with {full:.3f} s, ratio {full / base:.2f} "
              f"(+{100 * (full / base - 1):.0f} %)")
    base_cpu = s["cpu"][0]
    print(f"{label}checks' main-thread cpu {s['checks_cpu']:.3f} s vs the solve's cpu without checks "
          f"{base_cpu:.3f} s: +{100 * s['checks_cpu'] / base_cpu:.0f} %; the solve's buildable_seconds "
          f"{s['buildable_seconds']:.3f} s of seconds {s['seconds'][1]:.3f} s: "
          f"+{100 * s['buildable_seconds'] / (s['seconds'][1] - s['buildable_seconds']):.0f} % (load {s['load']:.2f})")


def _compare(args) -> int:
    """--base: this script once per rep on each version, alternately, then both summaries."""
    runs = {"base": [], "this": []}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--family", args.family, "--reps", "1", "--json"]
    if args.contacts:
        cmd += ["--contacts", str(args.contacts)]
    for _ in range(args.reps):
        for which in ("base", "this"):
            env = dict(os.environ)
            if which == "base":
                env["PYTHONPATH"] = os.pathsep.join([str(Path(args.base).resolve()), env.get("PYTHONPATH", "")])
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
            runs[which].append(json.loads(out.strip().splitlines()[-1]))
    print(f"{args.family} family, {os.cpu_count()} cores; base = {args.base}, this = {Path(__file__).parents[2]}")
    for which in ("base", "this"):
        for s in runs[which]:
            _print_summary(s, f"  {which:4s} ")
    for which in ("base", "this"):
        cpu = statistics.median(s["checks_cpu"] for s in runs[which])
        solve = statistics.median(s["cpu"][0] for s in runs[which])
        print(f"{which:4s}: median checks' cpu {cpu:.3f} s, solve cpu without checks {solve:.3f} s "
              f"(+{100 * cpu / solve:.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
