"""Benchmark: solve on the part families of issue 14, each case in a child process, side by side.

    python tests/bench/bench_families.py                  # trio (STL), trio (STEP), lemon pair
    python tests/bench/bench_families.py --cases lemon

Cases (tests/families.py; projects built once with the real add_part and cached under
$TMPDIR/gripdesign-bench/):
- trio: a 40 x 30 x 20 mm block with a 12 mm bore, a cylinder r 15 x 50, a sphere r 18,
  400 contacts, STL from manifold3d; trio-step: the same solids made by FreeCAD's Part
  module and loaded from STEP.
- lemon: a lemon and its 3 % larger, turned copy, 250 contacts.

Each row: parts, FCGS rows per part, the solve's search s (reading and indexing included),
designs s (non-maximum suppression), verify s, the whole solve s, the child's peak RSS and
CPU s, and the twin s: for the lemon pair the existence-only cKDTree join of the same stored
rows (canonical labelings, the same tolerances: a pivot grasp takes part iff its nearest
canonical labeling of the other part lies within the pairwise box), for the trio the exact
cKDTree twin of tests/kd_twin.py (lists and a depth-first search); both in a child process
of their own. The twins' taking-part pivot grasps are compared with the solve's (the
existence-only join on canonical labelings only is a lower bound of them).
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

CASES = {"trio": ("trio", 400, False), "trio-step": ("trio", 400, True), "lemon": ("lemon", 250, False)}


def _usage() -> dict:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return {"rss_mb": u.ru_maxrss / 1024, "cpu_s": u.ru_utime + u.ru_stime}


def run_solve(proj: Path) -> dict:
    """Child: solve the project, timing its phases."""
    from gripdesign.workflows import solve as sm

    t: dict = {}

    def timed(name, fn):
        def wrap(*a, **kw):
            t0 = time.perf_counter()
            out = fn(*a, **kw)
            t[name] = t.get(name, 0.0) + time.perf_counter() - t0
            return out
        return wrap

    found = []
    search = sm.search_common

    def recording(*a, **kw):
        res = search(*a, **kw)
        found.append(res)
        return res

    sm.search_common = timed("search_s", recording)
    sm.designs_of = timed("designs_s", sm.designs_of)
    sm.Verifier.verify = timed("verify_s", sm.Verifier.verify)
    t0 = time.perf_counter()
    summary = sm.solve(proj, sm.SolveRequest())
    t["solve_s"] = time.perf_counter() - t0
    res = found[0]
    return {**t, **_usage(), "taking": [int(g) for g in res.grasps], "stages": res.stats.stages,
            "rounds": res.stats.rounds, "complete": len(summary["designs"]), "n_designs": summary["n_designs"]}


def run_twin(proj: Path, canonical: bool) -> dict:
    """Child: the twin on the project's stored rows (timed from reading them)."""
    import numpy as np
    from kd_twin import taking, taking_two
    from test_solve_sql import part_labels

    from gripdesign.store.catalog import Project

    t0 = time.perf_counter()
    with Project.open(proj, read_only=True) as pr:
        parts, tol = pr.parts(), pr.settings.tolerances
        labels = []
        for p in parts:
            t = pr.con.execute("SELECT * FROM labelings WHERE part_id = ? " + ("AND perm = 0 " if canonical else "")
                               + "ORDER BY grasp_id, perm", [p["part_id"]]).fetchnumpy()
            labels.append(part_labels({k: np.asarray(v) for k, v in t.items()}, int(p["n_grasps"]), tol))
    got = taking_two(labels, tol) if len(parts) == 2 else taking(labels, tol)
    return {"twin_s": time.perf_counter() - t0, **_usage(), "taking": sorted(got)}


def child(*args) -> dict:
    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([sys.executable, __file__, *map(str, args), "--out", f.name], check=True)
        return json.loads(Path(f.name).read_text())


def case_row(name: str, twin: bool) -> dict:
    from families import cached_project

    from gripdesign.store.catalog import Project

    kind, contacts, step = CASES[name]
    t0 = time.perf_counter()
    proj = cached_project(kind, contacts, step=step)
    if time.perf_counter() - t0 > 1:
        print(f"  built {name} in {time.perf_counter() - t0:.0f} s", flush=True)
    with Project.open(proj, read_only=True) as pr:
        sizes = [int(p["n_grasps"]) for p in pr.parts()]
    s = child("--solve", proj)
    row = {"case": name, "parts": len(sizes), "rows": sizes, **s}
    print(f"  {name}: solve {s['solve_s']:.1f} s (search {s['search_s']:.1f}, designs {s['designs_s']:.1f}, "
          f"verify {s['verify_s']:.1f}), CPU {s['cpu_s']:.1f} s, peak RSS {s['rss_mb']:,.0f} MB, "
          f"{len(s['taking']):,} pivot grasps take part, {s['complete']} complete designs; stages "
          f"{ {k: round(v, 1) for k, v in s['stages'].items()} }", flush=True)
    if twin:
        w = child("--twin", proj, *(["--canonical"] if kind == "lemon" else []))
        if kind == "lemon":  # canonical labelings only: the pivot grasps found are among the solve's
            assert set(w["taking"]) <= set(s["taking"])
        else:
            assert w["taking"] == sorted(s["taking"])
        row.update(twin_s=w["twin_s"], twin_cpu_s=w["cpu_s"], twin_rss_mb=w["rss_mb"], twin_taking=len(w["taking"]))
        print(f"  {name}: twin {w['twin_s']:.1f} s, CPU {w['cpu_s']:.1f} s, peak RSS {w['rss_mb']:,.0f} MB, "
              f"{len(w['taking']):,} pivot grasps", flush=True)
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument("--no-twin", action="store_true")
    ap.add_argument("--solve", help=argparse.SUPPRESS)
    ap.add_argument("--twin", help=argparse.SUPPRESS)
    ap.add_argument("--canonical", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.solve or args.twin:
        out = run_solve(Path(args.solve)) if args.solve else run_twin(Path(args.twin), args.canonical)
        Path(args.out).write_text(json.dumps(out, default=str))
        return 0
    print(f"load before: {os.getloadavg()[0]:.1f}", flush=True)
    rows = [case_row(c, not args.no_twin) for c in args.cases]
    print(f"load after: {os.getloadavg()[0]:.1f}")
    print("| case | parts | FCGS rows per part | search s | designs s | verify s | solve s | peak RSS | twin s |")
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        twin = f"{r['twin_s']:.1f}" if "twin_s" in r else "-"
        print(f"| {r['case']} | {r['parts']} | {' / '.join(f'{n:,}' for n in r['rows'])} | {r['search_s']:.1f} | "
              f"{r['designs_s']:.1f} | {r['verify_s']:.1f} | {r['solve_s']:.1f} | {r['rss_mb'] / 1024:.2f} GiB | "
              f"{twin} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
