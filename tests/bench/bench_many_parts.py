"""Benchmark: solve time against the number of parts and of FCGS rows (issue 8).

    python tests/bench/bench_many_parts.py                      # 2 5 10 20 50 parts, 400 contacts
    python tests/bench/bench_many_parts.py --parts 2 5 --contacts 120

The parts are tests/test_many_parts.py's family (boxes, each axis scaled by up to
+-3 %, turned and moved), added with the real add_part into one project cached
under $TMPDIR/gripdesign-bench/many-<contacts>/. Each row solves the first N
parts (``gripdesign solve --parts``) in a child process and reports: the FCGS
rows and labelings of those parts, the search time (the full search's
search_common), the whole solve's time (search, verification, partial designs
when nothing covers all, storing), the child's peak RSS, the pivot grasps
taking part and the designs found.

Measured (2 shared cores, another job running, DuckDB 2 threads, memory_limit 50 %,
400 contacts; ``--parts 2 5 10 20 50``, stopped after the rows below for lack of time):

    parts  FCGS rows  labelings  search s  solve s peak RSS MB  taking complete partial
        2     34,106     74,998      46.5     53.2       1,652  16,147       11       2
        5     85,975    191,173     200.5    208.8       1,766  16,132        9       5
       10   (~170 k)   (~380 k)   not finished after 10 minutes (stopped)

Every pivot grasp takes part already in round 1 (cap 1), so the time is the
joins themselves: these near-identical boxes match grasp to grasp many times
over (DESIGN.md, "Similar parts make matching explode"), ~40 s per part added.
At 120 contacts (tests/test_many_parts.py) 50 parts search in ~40 s.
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


def project(contacts: int, n_parts: int) -> Path:
    """The cached family project with at least n_parts parts (built or extended here)."""
    sys.path.insert(0, str(HERE.parent))
    from test_many_parts import family_mesh

    from gripdesign.store.catalog import Project
    from gripdesign.store.parts import AddRequest, add_part

    root = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "gripdesign-bench" / f"many-{contacts}"
    if not (root / "proj" / "gripdesign.toml").exists():
        root.mkdir(parents=True, exist_ok=True)
        Project.init(root / "proj").close()
    with Project.open(root / "proj", read_only=True) as pr:
        have = len(pr.parts())
    for k in range(have, n_parts):
        f = root / f"p{k:02d}.stl"
        family_mesh(k).export(str(f))
        t0 = time.perf_counter()
        r = add_part(root / "proj", AddRequest(file=f, name=f"p{k:02d}", contacts=contacts))
        print(f"  added p{k:02d}: {r['n_grasps']:,} grasps in {time.perf_counter() - t0:.1f} s", flush=True)
    return root / "proj"


def one(path: Path, n: int) -> dict:
    """Solve the first n parts here; the row of the table (as JSON)."""
    from gripdesign.store import solve as solve_mod
    from gripdesign.store.catalog import Project

    with Project.open(path, read_only=True) as pr:
        parts = pr.parts()[:n]
    names = tuple(p["name"] for p in parts)
    searches = []
    orig = solve_mod.search_common

    def timed(*a, **kw):
        t0 = time.perf_counter()
        res = orig(*a, **kw)
        searches.append((time.perf_counter() - t0, res))
        return res

    solve_mod.search_common = timed
    t0 = time.perf_counter()
    summary = solve_mod.solve(path, solve_mod.SolveRequest(parts=names))
    seconds = time.perf_counter() - t0
    full = searches[0][1]
    return {"parts": n, "fcgs": sum(int(p["n_grasps"]) for p in parts),
            "labelings": sum(int(p["n_labelings"]) for p in parts), "search_s": round(searches[0][0], 1),
            "solve_s": round(seconds, 1), "searches": len(searches),
            "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024,
            "taking": len(full.witnesses), "rounds": full.stats.rounds, "max_states": full.stats.max_states,
            "complete": len(summary["designs"]), "partial": len(summary["partial"])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--parts", type=int, nargs="*", default=[2, 5, 10, 20, 50], help="part counts to solve")
    ap.add_argument("--contacts", type=int, default=400, help="contacts per part")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # child: solve the first ONE parts
    args = ap.parse_args(argv)
    path = project(args.contacts, max(args.parts or [2]))
    if args.one:
        print(json.dumps(one(path, args.one)))
        return 0
    head = f"{'parts':>5} {'FCGS rows':>10} {'labelings':>10} {'search s':>9} {'solve s':>8} {'peak RSS MB':>11} " \
           f"{'taking':>7} {'complete':>8} {'partial':>7}"
    rows = []
    for n in args.parts:
        out = subprocess.run([sys.executable, __file__, "--contacts", str(args.contacts), "--parts", str(n),
                              "--one", str(n)], capture_output=True, text=True, check=True)
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        print(f"  {n} parts: rounds {r['rounds']}, max states {r['max_states']:,}, searches {r['searches']}",
              flush=True)
        print(head if len(rows) == 1 else "", _line(r), sep="\n" if len(rows) == 1 else "", flush=True)
    print(head)
    for r in rows:
        print(_line(r))
    return 0


def _line(r: dict) -> str:
    return (f"{r['parts']:>5} {r['fcgs']:>10,} {r['labelings']:>10,} {r['search_s']:>9.1f} {r['solve_s']:>8.1f} "
            f"{r['rss_mb']:>11,} {r['taking']:>7,} {r['complete']:>8} {r['partial']:>7}")


if __name__ == "__main__":
    sys.exit(main())
