"""Benchmark: what the buildability checks add to a solve, side by side in one process.

    python tests/bench/bench_buildable.py                  # the demo's parts at 400 contacts
    python tests/bench/bench_buildable.py --family small   # the 45 mm family of tests/small_family.py
    python tests/bench/bench_buildable.py --reps 5
    python tests/bench/bench_buildable.py --base /tmp/main-copy   # before (that copy) and after, alternating
    python tests/bench/bench_buildable.py --calls 10      # the checks alone, 10 calls in one process
    python tests/bench/bench_buildable.py --calls 10 --base /tmp/main-copy --reps 5   # ... both versions
    python tests/bench/bench_buildable.py --cold 5        # `gripdesign solve` in fresh processes, with / without
    python tests/bench/bench_buildable.py --cold 10 --base /tmp/main-copy   # ... both versions, alternating

Builds the project once (under $TMPDIR/gripdesign-bench/), solves it once to warm up, then
alternates solves without the checks (check_designs called with top 0: no design is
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
    ap.add_argument("--calls", type=int, default=0, metavar="N",
                    help="time N repeated check_designs calls instead (the checks alone, without the solve's noise)")
    ap.add_argument("--cold", type=int, default=0, metavar="N",
                    help="time N `gripdesign solve` processes with and without the checks, alternately")
    args = ap.parse_args(argv)
    if args.base:
        return _compare(args)
    if args.cold:
        return _cold(args)
    if args.calls:
        return _calls(args)
    from gripdesign.workflows import buildable
    from gripdesign.workflows.solve import SolveRequest, solve

    contacts = args.contacts or (400 if args.family == "demo" else 250)
    proj = _project(args.family, contacts)
    solve(proj, SolveRequest())  # warm: imports and caches
    checks_cpu, judge, on = [], buildable.check_designs, {"checks": True}

    def timed(*a, **k):
        if not on["checks"]:  # a solve without the checks: no design judged (check_top 0)
            return judge(*a, **{**k, "top": 0})
        t = time.thread_time()
        try:
            return judge(*a, **k)
        finally:
            checks_cpu.append(time.thread_time() - t)

    buildable.check_designs = timed
    rows = {False: [], True: []}
    try:
        for _ in range(args.reps):
            for checks in (False, True):
                on["checks"] = checks
                t0, c0 = time.perf_counter(), os.times()
                s = solve(proj, SolveRequest())
                c1 = os.times()
                cpu = c1.user - c0.user + c1.system - c0.system
                rows[checks].append((time.perf_counter() - t0, cpu, s["seconds"], s["buildable_seconds"],
                                     s["buildable_checked"]))
    finally:
        buildable.check_designs = judge
    summary = _summary(rows[False], rows[True], checks_cpu)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{args.family} family, {contacts} contacts, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}")
    for checks, label in ((False, "without checks"), (True, "with checks")):
        for wall, cpu, sec, bsec, n in rows[checks]:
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


def _calls(args) -> int:
    """--calls N: the checks of one solve's designs, N times in this process: wall, CPU (every
    thread, manifold3d's included) and main-thread CPU per call, medians; beside them the
    median wall and CPU of solves without the checks (as the default mode measures them)."""
    from gripdesign.workflows import buildable
    from gripdesign.workflows.solve import SolveRequest, solve

    from buildable_checks import check_call

    proj = _project(args.family, args.contacts or (400 if args.family == "demo" else 250))
    a, k = check_call(proj)
    rows, base, judge = [], [], buildable.check_designs

    def cpu():  # this process, every thread
        t = os.times()
        return t.user + t.system

    for _ in range(args.calls):
        t0, c0, m0 = time.perf_counter(), cpu(), time.thread_time()
        n = len(buildable.check_designs(*a, **k))
        rows.append((time.perf_counter() - t0, cpu() - c0, time.thread_time() - m0))
        buildable.check_designs = lambda *a, **k: judge(*a, **{**k, "top": 0})  # the solve without the checks
        try:
            t0, c0 = time.perf_counter(), time.process_time()
            solve(proj, SolveRequest())
            base.append((time.perf_counter() - t0, time.process_time() - c0))
        finally:
            buildable.check_designs = judge
    med = lambda xs, i: statistics.median(x[i] for x in xs)  # noqa: E731
    out = {"load": os.getloadavg()[0], "designs": n, "checks_wall": med(rows, 0), "checks_cpu": med(rows, 1),
           "checks_main_cpu": med(rows, 2), "solve_wall": med(base, 0), "solve_cpu": med(base, 1)}
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{args.family} family: check_designs x {args.calls} ({n} designs checked), load {out['load']:.2f}")
    print(f"  checks: wall {out['checks_wall']:.3f} s, cpu {out['checks_cpu']:.3f} s, main thread "
          f"{out['checks_main_cpu']:.3f} s; solve without checks: wall {out['solve_wall']:.3f} s, cpu "
          f"{out['solve_cpu']:.3f} s; checks / solve: wall +{100 * out['checks_wall'] / out['solve_wall']:.0f} %, "
          f"cpu +{100 * out['checks_cpu'] / out['solve_cpu']:.0f} %")
    return 0


_SOLVE = ("import sys\nfrom gripdesign.workflows import buildable\njudge = buildable.check_designs\n"
          "if not {checks}:  # no design judged (check_top 0): no check helper either\n"
          "    buildable.check_designs = lambda *a, **k: judge(*a, **dict(k, top=0))\n"
          "    buildable.check_pool = lambda *a, **k: None\n"
          "from gripdesign.plugin.cli import main\nsys.argv = ['gripdesign', 'solve', '-p', {proj!r}, '--json']\nmain()")


def _cold(args) -> int:
    """--cold N: `gripdesign solve` as a user runs it (a fresh process each time, imports
    included) on the bench project, with the checks and without them (check_top 0),
    alternately, N each: wall seconds and the processes' CPU, medians, and what the checks add."""

    proj = _project(args.family, args.contacts or (400 if args.family == "demo" else 250))
    times, cpus = {True: [], False: []}, {True: [], False: []}
    for _ in range(args.cold):
        for checks in (True, False):
            code = _SOLVE.format(checks=checks, proj=str(proj))
            t0, c0 = time.perf_counter(), os.times()
            subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
            c1 = os.times()
            times[checks].append(time.perf_counter() - t0)
            cpus[checks].append(c1.children_user - c0.children_user + c1.children_system - c0.children_system)
    med = {k: (statistics.median(times[k]), statistics.median(cpus[k])) for k in (True, False)}
    paired = statistics.median(a / b for a, b in zip(times[True], times[False]))  # each with-run over the next without-run
    if args.json:
        print(json.dumps({"load": os.getloadavg()[0], "with": med[True], "without": med[False], "paired": paired}))
        return 0
    print(f"{args.family} family: `gripdesign solve` in a fresh process x {args.cold}, load {os.getloadavg()[0]:.2f}")
    for i, what in ((0, "wall"), (1, "cpu")):
        runs = times if i == 0 else cpus
        print(f"  {what}: with the checks {med[True][i]:.2f} s ({', '.join(f'{t:.2f}' for t in runs[True])}), "
              f"without {med[False][i]:.2f} s ({', '.join(f'{t:.2f}' for t in runs[False])}): "
              f"+{100 * (med[True][i] / med[False][i] - 1):.0f} %")
    print(f"  wall, median of the {args.cold} paired ratios (each solve with the checks over the one without run "
          f"right after it): +{100 * (paired - 1):.0f} %")
    return 0


def _compare(args) -> int:
    """--base: this script once per rep on each version, alternately, then both summaries."""
    cmd = [sys.executable, str(Path(__file__).resolve()), "--family", args.family, "--reps", "1", "--json"]
    if args.contacts:
        cmd += ["--contacts", str(args.contacts)]
    if args.calls:
        cmd += ["--calls", str(args.calls)]
        return _compare_calls(args, cmd)
    if args.cold:
        return _compare_cold(args, cmd + ["--cold", "1"])
    runs = _alternate(args, cmd)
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


def _alternate(args, cmd) -> dict:
    """{"base": [...], "this": [...]} the JSON summaries of cmd run args.reps times on each
    version, alternately (base: args.base first on PYTHONPATH)."""
    runs = {"base": [], "this": []}
    for _ in range(args.reps):
        for which in ("base", "this"):
            env = dict(os.environ)
            if which == "base":
                env["PYTHONPATH"] = os.pathsep.join([str(Path(args.base).resolve()), env.get("PYTHONPATH", "")])
            out = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True).stdout
            runs[which].append(json.loads(out.strip().splitlines()[-1]))
    return runs


def _compare_cold(args, cmd) -> int:
    """--base with --cold N: N rounds, each one fresh solve with the checks and one without on each
    version, the versions alternately; per version the median walls and the median paired ratio."""
    args.reps = args.cold
    runs = _alternate(args, cmd)
    print(f"{args.family} family, fresh `gripdesign solve` x {args.cold} per version and mode, alternating; "
          f"base = {args.base}, load {os.getloadavg()[0]:.2f}")
    for which in ("base", "this"):
        with_, without = (statistics.median(r[k][0] for r in runs[which]) for k in ("with", "without"))
        paired = statistics.median(r["paired"] for r in runs[which])
        print(f"  {which:4s}: with the checks {with_:.2f} s, without {without:.2f} s: +{100 * (with_ / without - 1):.0f} % "
              f"(paired +{100 * (paired - 1):.0f} %)")
    return 0


def _compare_calls(args, cmd) -> int:
    """--base with --calls: one --calls process per version and rep, alternately; the medians."""
    runs = _alternate(args, cmd)
    print(f"{args.family} family, check_designs x {args.calls} per process, {args.reps} processes per version, "
          f"alternating; base = {args.base}")
    for which in ("base", "this"):
        med = {k: statistics.median(r[k] for r in runs[which]) for k in runs[which][0] if k != "designs"}
        print(f"  {which:4s}: checks wall {med['checks_wall']:.3f} s, cpu {med['checks_cpu']:.3f} s, main thread "
              f"{med['checks_main_cpu']:.3f} s; solve without checks wall {med['solve_wall']:.3f} s, cpu "
              f"{med['solve_cpu']:.3f} s (load {med['load']:.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
