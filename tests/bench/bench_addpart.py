"""Benchmark: the full add-part pipeline against the naive per-triplet Qhull loop.

    python tests/bench/bench_addpart.py [--contacts 400] [--sample 2000] [--workers N]

For three parts (sphere-, box- and bottle-like) it writes an STL, times
store.parts.add_part into a temporary project (load, repair, contacts, every
C(n, 3) triplet decided exactly, features, grid keys, parquet shards, catalog
commit) and, in the same run, the naive loop of the paper (one scipy
ConvexHull of the 3s wrenches per triplet, tests/reference.py) on a seeded
sample of triplets of the same stored contacts. The ratio is
(naive seconds per triplet) / (add-part seconds per triplet). The kernel is
compiled (numba) on a small warm-up part first, so compilation is not timed.
Not part of the test run; speed is never asserted.
"""
from __future__ import annotations

import argparse
import math
import os
import resource
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/: reference.py (the naive twin)

from reference import reference_quality  # noqa: E402

from gripdesign.engine.quality import contact_data, triplet_quality  # noqa: E402
from gripdesign.store.catalog import Project  # noqa: E402
from gripdesign.store.parts import AddRequest, add_part  # noqa: E402

BOTTLE_PROFILE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 100.0], [26.0, 115.0], [12.0, 135.0],
                           [10.0, 140.0], [10.0, 170.0], [0.0, 170.0]])  # (radius, z) mm


def parts() -> dict[str, trimesh.Trimesh]:
    """The three benchmark parts, in mm."""
    box = trimesh.creation.box((60.0, 40.0, 25.0))
    box.apply_translation([5.0, -3.0, 12.5])
    return {
        "sphere-like": trimesh.creation.icosphere(subdivisions=3, radius=40.0),
        "box-like": box,
        "bottle-like": trimesh.creation.revolve(BOTTLE_PROFILE, sections=48),
    }


def sample_triplets(n: int, m: int, seed: int) -> np.ndarray:
    """m distinct sorted triplets of range(n), seeded (rejection sampling; m << C(n, 3))."""
    rng = np.random.default_rng(seed)
    seen: set[tuple[int, int, int]] = set()
    while len(seen) < min(m, math.comb(n, 3)):
        t = tuple(sorted(int(x) for x in rng.choice(n, 3, replace=False)))
        seen.add(t)
    return np.array(sorted(seen), dtype=np.int64)


def peak_rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def bench_part(root: Path, name: str, mesh: trimesh.Trimesh, n: int, sample: int, workers, seed: int) -> dict:
    path = root / f"{name}.stl"
    mesh.export(str(path))
    t0 = time.perf_counter()
    res = add_part(root / "proj", AddRequest(file=path, name=name, contacts=n, workers=workers))
    fast_s = time.perf_counter() - t0
    with Project.open(root / "proj", read_only=True) as pr:
        row = pr.part(name)
        c = pr.contacts(row["part_id"])
        mu, s = pr.settings.grasp.mu, pr.settings.grasp.cone_sides
    com = np.array([row["com_x"], row["com_y"], row["com_z"]])
    tris = sample_triplets(n, sample, seed)
    t0 = time.perf_counter()
    q_naive = reference_quality(c.points, c.normals, c.tangents, com, row["rho"], mu, s, tris)
    naive_s = time.perf_counter() - t0
    cd = contact_data(c.points, c.normals, c.tangents, com, row["rho"], mu, s)
    dq = float(np.abs(triplet_quality(cd, tris) - q_naive).max())
    fast_per = fast_s / res["n_triplets"]
    naive_per = naive_s / len(tris)
    return {"part": name, "contacts": res["n_contacts"], "triplets": res["n_triplets"], "fc": res["n_fc"],
            "kept": res["n_grasps"], "best_q": res["best_q"] or 0.0, "addpart_s": fast_s,
            "ns_per_triplet": fast_per * 1e9, "naive_us_per_triplet": naive_per * 1e6,
            "ratio": naive_per / fast_per, "naive_full_h": naive_per * res["n_triplets"] / 3600.0,
            "sample": len(tris), "max_dq_sample": dq}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--contacts", type=int, default=400, help="contacts per part (default 400, the paper's)")
    ap.add_argument("--sample", type=int, default=2000, help="triplets in the naive loop's sample (default 2000)")
    ap.add_argument("--workers", type=int, default=None, help="enumeration threads (default: all cores)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the triplet sample")
    args = ap.parse_args(argv)
    print(f"gripdesign add-part benchmark: {args.contacts} contacts per part, naive sample {args.sample} triplets, "
          f"workers {args.workers or os.cpu_count()}, {os.cpu_count()} cores", flush=True)
    rows = []
    with tempfile.TemporaryDirectory(prefix="gripdesign-bench-") as tmp:
        root = Path(tmp)
        Project.init(root / "proj").close()
        t0 = time.perf_counter()  # warm-up: compiles (or loads the cached) numba kernel
        warm = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
        warm.export(str(root / "warmup.stl"))
        add_part(root / "proj", AddRequest(file=root / "warmup.stl", name="warmup", contacts=20))
        print(f"warm-up (kernel compile or cache load): {time.perf_counter() - t0:.2f} s", flush=True)
        for name, mesh in parts().items():
            rows.append(bench_part(root, name, mesh, args.contacts, args.sample, args.workers, args.seed))
            r = rows[-1]
            print(f"  {name}: done in {r['addpart_s']:.2f} s", flush=True)
    head = (f"{'part':<12} {'contacts':>8} {'triplets':>12} {'FC':>11} {'kept':>9} {'best Q':>7} "
            f"{'add-part s':>10} {'ns/triplet':>10} {'naive us/tr':>11} {'ratio':>8} {'naive full h':>12} "
            f"{'max|dQ| sample':>14}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['part']:<12} {r['contacts']:>8,} {r['triplets']:>12,} {r['fc']:>11,} {r['kept']:>9,} "
              f"{r['best_q']:>7.4f} {r['addpart_s']:>10.2f} {r['ns_per_triplet']:>10.1f} "
              f"{r['naive_us_per_triplet']:>11.1f} {r['ratio']:>8.0f}x {r['naive_full_h']:>12.2f} "
              f"{r['max_dq_sample']:>14.2e}")
    total_fast = sum(r["addpart_s"] for r in rows)
    total_naive = sum(r["naive_full_h"] for r in rows)
    print(f"total: add-part {total_fast:.2f} s for {len(rows)} parts; the naive loop would take about "
          f"{total_naive:.2f} h (extrapolated from the samples); peak RSS {peak_rss_mib():.0f} MiB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
