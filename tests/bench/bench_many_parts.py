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

Measured 2026-12-13, quiet machine (load ~1; DuckDB 2 threads, memory_limit 50 %, 400 contacts;
``--parts 2 5 10 20 50``):

    parts  FCGS rows  labelings  search s  solve s peak RSS MB  taking complete partial
        2     34,106     74,998       1.6      9.2       1,658  16,147       13       1
        5     85,975    191,173       6.5     13.8       1,763  16,132       11       4
       10    166,374    363,055      10.9     19.2       1,948  15,629        8       6
       20    333,729    732,611      26.9     36.5       2,163  15,306        6       8
       50    836,524  1,842,617      86.1     95.9       3,376  15,306        6       7

(2 parts: 7.6 s of the solve is the single-linkage clustering of the 16,147 witnesses.)
Every pivot grasp takes part. The thinned greedy rounds decide
almost all of them (50 parts: 11,280 at T = 4, then 14,467, 15,249, 15,292 at T = 16, 64,
256; the capped rounds 1 and 16 the last 14). Before the thinned rounds and the two-pass reduction
and forward checking: 2 parts 53 s, 5 parts 209 s, 10 parts not finished in 10 minutes;
these near-identical boxes match grasp to grasp ~1,770 times per step (docs/search.md, "Similar
parts make matching explode"), while a state meets at most 64 T thinned candidates.
tests/test_many_parts.py solves the 50 parts at 400 contacts and checks every witness.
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
    from gripdesign.workflows.parts import AddRequest, add_part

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
    from gripdesign.workflows import solve as solve_mod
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
