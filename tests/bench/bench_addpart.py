"""Benchmark: the full add-part pipeline, its memory, and the naive per-triplet Qhull loop.

    python tests/bench/bench_addpart.py [--contacts 400,1000,2000] [--parts sphere-like,box-like,bottle-like]
                                        [--scales rho,paper] [--compare-exhaustive] [--sample 2000]
                                        [--workers N] [--tmp DIR] [--time-limit S] [--python OTHER_PYTHON[,...]]

For each (part, contacts, torque scale) it writes the STL and runs workflows.parts.add_part
(load, repair, contacts, every C(n, 3) triplet decided "Q > q_part" with the
exact pruning scan, features, grid keys, parquet shards streamed a chunk at a
time, catalog commit) into a fresh temporary project in a fresh subprocess
(this script again, with the hidden --one flag), so that the row's peak RSS
(the child's /proc VmHWM: imports, a 20-contact warm-up and the part; not
ru_maxrss, which Linux carries over from the parent across fork + exec) is
its own. Per row: triplets C(n, 3), kept grasps, add-part wall
seconds, add-part CPU seconds (user + sys of the child over the add-part call,
all threads: CPU / wall well below the worker count means the cores were
shared), triplets decided per wall second, peak RSS, parquet bytes on disk
(fcgs + labels shards of the part), the 1-minute load average when the row
started, and, against the same stored contacts, the naive loop of the paper
(one scipy ConvexHull of the 3s wrenches per triplet, tests/reference.py) on
a seeded sample of triplets: ratio = naive s per triplet / add-part s per
triplet, max|dQ| on the sample. --compare-exhaustive (alias --count-fc) runs
the same part again with AddRequest(count_fc=True) (the exhaustive path that
also counts force closure, n_fc) in its own subprocess and project and prints
its wall, CPU and RSS and the speed-up exhaustive wall / pruned wall; the kept
count and best Q must agree (printed). A 20-contact add-part warms up this
process first and, untimed, every child (imports and first calls; a numba build
run with --python compiles or loads its cache there).
--time-limit S stops a child after S seconds of add-part and reports how far
it got (fraction of triplets decided). Not part of the test run; speed is never
asserted. The machine load average is printed at the start and the end.
Torque scales (--scales, default rho,paper; docs/torque-scales.md): each row runs on a project
with that grasp.torque_scale ("scale" column); on "paper" the naive loop builds the paper's
wrenches literally. Two more columns: rows us/g, the main thread's CPU per kept grasp in
workflows.parts.chunk_tables (features, labelings, grid keys, tables), and search s, the best-Q
search's wall time when the part keeps no grasp (then also its ratio to the rest of add-part).
Parts beyond the three synthetic ones: milk-carton, handset-real, bottle-real, banana-real
(the shipped examples/*.stl).

--python OTHER[,...] compares builds side by side: every row runs once with this
interpreter and once with each other one (e.g. a venv holding another kernel build,
such as the numba kernel of an older commit), alternating which goes first, each in
its own child and fresh project. Per row and build: the kernel alone (the enumeration,
engine.quality.enumerate_fcgs on the stored contacts with the same workers, no rows or
shards: wall s and the process's CPU s over all threads), the whole add-part (wall,
CPU), and whether the part's parquet shards and the kernel's kept triplets and Q have
the same sha256 as this interpreter's (file by file). "x" columns: this interpreter's
time / the other build's (below 1: this one is faster).

Measured 2026-12-13 on the 2-core, 24 GiB dev machine, SHARED: the lead's test
suite and diagnostics ran alongside (load average 3.1 to 5.2 throughout, so CPU s
< wall s although add-part ran 2 worker threads; on 2 idle cores the wall time
would be between CPU s / 2 and CPU s). Commands:
    python3 tests/bench/bench_addpart.py --contacts 400,1000 --compare-exhaustive --tmp /tmp
    python3 tests/bench/bench_addpart.py --contacts 2000 --parts box-like,bottle-like --tmp /tmp
    python3 tests/bench/bench_addpart.py --contacts 2000 --parts sphere-like --tmp /tmp --time-limit 3116
(wall s, CPU s: the add-part call; M tr/s: triplets decided per wall second; RSS: the
child's peak, of which ~340 MiB are the imports; shards: fcgs + labels parquet; load:
1-minute load average when the row started; naive us: Qhull loop per triplet on a
2,000-triplet sample; ratio: naive / add-part per triplet)

part         contacts      triplets        kept   wall s    CPU s    M tr/s  RSS MiB shards MiB  load  naive us     ratio   max|dQ|
sphere-like       400    10,586,800   1,378,226    42.57    27.32      0.25     1454      295.6  3.09    1206.2      300x   2.2e-16
box-like          400    10,586,800      16,659     1.43     1.28      7.39      372        4.2  5.15     844.9     6243x   1.5e-16
bottle-like       400    10,586,800         330     0.87     0.74     12.22      346        0.1  4.82     900.6    11002x   1.0e-16
sphere-like     1,000   166,167,000  21,549,396   560.12   433.59      0.30     1522     4704.2  4.54    2095.7      622x   2.2e-16
box-like        1,000   166,167,000     248,565    24.98    18.28      6.65      840       54.0  3.04    1152.2     7665x   1.1e-16
bottle-like     1,000   166,167,000       4,226     8.56     5.49     19.42      358        1.1  4.06    1294.9    25145x   1.0e-16
box-like        2,000 1,331,334,000   2,042,261   186.93   120.60      7.12     1576      421.9  3.59     983.5     7004x   1.2e-16
bottle-like     2,000 1,331,334,000      40,208    66.40    42.33     20.05      452       10.1  3.96     694.4    13923x   1.4e-16
sphere-like     2,000 1,331,334,000 STOPPED at 90.0 % after 3106 s (0.39 M triplets/s so far), peak RSS 1675 MiB, load 3.24
  (stopped by --time-limit; shards were 26 GB at 67.6 %, so ~38 GB projected at 100 %; ~58 min projected)

--compare-exhaustive (count_fc=True, same rows):
part         contacts  pruned s exhaust s exh CPU s  exh RSS          n_fc  speed-up kept same best Q same
sphere-like       400     42.57     46.22     30.10     1455     5,526,268     1.09x      True        True
box-like          400      1.43      1.95      1.83      370     1,255,431     1.36x      True        True
bottle-like       400      0.87      1.43      1.35      345     1,347,843     1.65x      True        True
sphere-like     1,000    560.12    633.69    472.74     1524    86,617,385     1.13x      True        True
box-like        1,000     24.98     37.06     24.27      841    19,532,306     1.48x      True        True
bottle-like     1,000      8.56     22.40     15.60      365    20,806,483     2.62x      True        True

Reading. Memory is bounded: the peak is ~340 MiB of imports plus ~1.2 GiB once a part
keeps a full STREAM_GRASPS (2^20) chunk (box-like 2,000 jumps from 358 to 1,546 MiB at
half way, when its first chunk is built), far below the 4 GiB target. Shards cost
~220-230 bytes per kept grasp. Time: the sphere-like part keeps ~13 % of its triplets, and
its time is the rows of the kept grasps (features, labelings, grid keys, parquet), not the
decision: a split of a 300-contact sphere-like add-part gave 11.7 s of 17.4 s in the rows
(labelings 6.1 s, canonical features 2.5 s, grid cells 1.3 s), which is why pruning
gains only ~1.1x there; on box- and bottle-like parts (0.1 to 2 % kept) the kernel
dominates and pruning gains 1.4x to 2.6x. Against the 2-core target (<= 60 s for 2,000
contacts): bottle-like is at it (66 s wall under load, 42 CPU s), box-like misses it
(121 CPU s, so >= 60 s even on idle cores), sphere-like misses it by far (~1 h). The sphere-like peak RSS crept from 1,533 to
1,675 MiB over the 2,000-contact run (bounded, but not flat).

Remembered candidates (engine.quality), measured 2026-12-13 on the same SHARED machine (the
lead's 2-thread DuckDB benchmarks alongside), back to back against the tree before the change:
    python3 tests/bench/bench_addpart.py --contacts 2000 --parts box-like --no-naive --tmp /tmp
part         contacts      triplets        kept   wall s    CPU s    M tr/s  RSS MiB shards MiB  load
box-like        2,000 1,331,334,000   2,042,261    83.70   120.88     15.91      772      448.7  2.24  (before)
box-like        2,000 1,331,334,000   2,042,261    74.77    95.53     17.81      762      448.7  2.06  (after)
The shards are byte-identical (sha256 of both files, also at 600 box-like and 1,000 bottle-like
contacts). Single-thread kernel time (same process, interleaved blocks): box-like 0.63x,
bottle-like 0.69x, sphere-like (1,000 contacts) 1.05x. Under this load the wall is the CPU
share the run gets (CPU / wall 1.3-1.4). Quiet machine (load 0.8 at the start), after:
    python3 tests/bench/bench_addpart.py --contacts 2000 --parts box-like,bottle-like --sample 500 --tmp /tmp
part         contacts      triplets        kept   wall s    CPU s    M tr/s  RSS MiB shards MiB  load  naive us     ratio   max|dQ|
box-like        2,000 1,331,334,000   2,042,261    57.79    94.05     23.04      803      448.7  0.78     878.0    20228x   9.7e-17
bottle-like     2,000 1,331,334,000      40,208    15.33    29.05     86.85      438       10.1  1.33    1152.7   100111x   8.1e-17
(the main thread builds and writes the rows meanwhile: ~25 CPU s of box-like's 94, 2 M kept grasps).
Then the shards lost their dictionary encoding (store/catalog.py), quiet machine (load 0.2-2.0):
    python3 tests/bench/bench_addpart.py --contacts 2000 --parts box-like,bottle-like --sample 500 --tmp /tmp
    python3 tests/bench/bench_addpart.py --contacts 400,1000 --sample 300 --tmp /tmp
part         contacts      triplets        kept   wall s    CPU s    M tr/s  RSS MiB shards MiB  load  naive us     ratio   max|dQ|
sphere-like       400    10,586,800   1,378,226    11.86    16.71      0.89      695      293.6  1.33     658.1      588x   1.4e-16
box-like          400    10,586,800      16,659     0.68     0.99     15.63      356        3.4  1.40     650.0    10159x   5.6e-17
bottle-like       400    10,586,800         330     0.37     0.52     28.79      343        0.1  1.53     699.6    20142x   1.0e-16
sphere-like     1,000   166,167,000  21,549,396   198.89   295.40      0.84      732     4614.2  1.53    1671.9     1397x   1.9e-16
box-like        1,000   166,167,000     248,565     7.08    10.89     23.48      679       49.9  1.96    1014.5    23826x   1.0e-16
bottle-like     1,000   166,167,000       4,226     2.59     4.53     64.16      356        0.9  1.97     889.1    57040x   5.9e-17
box-like        2,000 1,331,334,000   2,042,261    51.28    85.10     25.96      743      404.9  0.18     926.4    24051x   9.7e-17
bottle-like     2,000 1,331,334,000      40,208    17.00    31.99     78.30      429        8.2  1.22     654.0    51210x   8.1e-17
Sphere-like at 2,000 contacts keeps ~170 M grasps (8x the 1,000-contact row's output): ~27 minutes
projected from that row's 199 s, far from the 60 s target; its cost is the rows of the kept grasps.

Torque scales and the fast row builder (engine.features.grasp_rows), measured 2026-12-15 on the same
SHARED machine at load 6.7 to 8.3 (other developers' benchmarks alongside: CPU / wall 0.37 to 0.5, so
the wall times are 2 to 3 times a quiet machine's; the CPU s are the honest figure):
    python3 tests/bench/bench_addpart.py --contacts 400 --parts sphere-like,box-like,bottle-like,milk-carton,handset-real,bottle-real,banana-real --sample 500 --tmp /tmp
part          scale contacts      triplets        kept   wall s    CPU s    M tr/s  RSS MiB shards MiB  load rows us/g      search s  best Q  naive us     ratio   max|dQ|
sphere-like     rho      400    10,586,800   1,378,226    44.17    16.40      0.24      591      293.6  6.73      3.58             -  0.2582    2913.1      698x   1.4e-16
sphere-like   paper      400    10,586,800   3,664,701    88.80    35.11      0.12      605      729.4  7.98      2.99             -  0.4877    1745.6      208x   3.9e-16
box-like        rho      400    10,586,800      16,659     2.07     0.87      5.11      347        3.4  8.05      3.20             -  0.1730    1639.7     8372x   8.3e-17
box-like      paper      400    10,586,800     511,943    18.80     6.98      0.56      545       95.5  8.12      3.48             -  0.4690    2241.2     1262x   3.3e-16
bottle-like     rho      400    10,586,800         330     1.80     0.69      5.87      332        0.1  8.29      6.85             -  0.1136    1727.0    10138x   1.0e-16
bottle-like   paper      400    10,586,800     535,011    19.83     7.22      0.53      544      105.8  8.01      3.66             -  0.4658    2510.3     1340x   3.9e-16
milk-carton     rho      400    10,586,800           0     2.28     0.92      4.64      332        0.0  8.25         -  0.97 (0.74x)  0.0959    1965.0     9114x   6.9e-17
milk-carton   paper      400    10,586,800     353,677    14.20     5.30      0.75      523       63.8  8.29      3.73             -  0.4618    3873.3     2888x   3.6e-16
handset-real    rho      400    10,586,800         579     1.19     0.43      8.89      332        0.1  8.14      5.18             -  0.1226    2882.1    25634x   9.7e-17
handset-real  paper      400    10,586,800     143,699     7.02     2.75      1.51      419       25.7  8.10      2.34             -  0.4720    1852.0     2793x   3.3e-16
bottle-real     rho      400    10,586,800         474     1.38     0.50      7.66      331        0.1  7.91      4.81             -  0.1158    2873.8    22017x   9.4e-17
bottle-real   paper      400    10,586,800     410,944    13.45     6.51      0.79      516       79.3  7.76      3.70             -  0.4665    1977.6     1556x   4.4e-16
banana-real     rho      400    10,586,800           0     1.51     0.74      7.00      332        0.0  7.38         -  0.54 (0.56x)  0.0973    1930.7    13515x   6.9e-17
banana-real   paper      400    10,586,800     183,743     5.69     2.65      1.86      452       34.9  6.86      3.48             -  0.4529    2063.5     3837x   3.1e-16
Reading. On "paper" the real-size parts keep 1.4 to 3.9 % of their triplets (143 k to 411 k grasps)
for 2.7 to 6.5 CPU s per add-part (the kernel ~70 % of it: every kept triplet runs the whole
candidate loop), so a quiet 2-core machine does each in about half that in wall time; rows us/g is
the main thread's CPU per kept grasp in the row building (contended here; side by side on the same
kept grasps, best of 3, thread CPU, load 5 to 7: bottle-real 262,144 grasps 3.26 -> 1.93 us,
handset-real 143,699 grasps 2.54 -> 1.75 us, against canonical_features + labelings + two
cell_indices on whole arrays). The best-Q search of the parts that keep nothing costs 0.56x to
0.74x the rest of their add-part. max|dQ| on "paper" is against Qhull on the paper's literal
wrenches (tests/reference.py).

The C kernel against the numba kernel it replaced (commit b8a83c8 installed in another venv),
measured 2026-12-15 on the same SHARED machine (other developers' test suites and benchmarks
alongside: load average 6.7 to 8.1 on 2 cores, so CPU / wall is 0.4-0.7 and the walls mostly say
how much of the machine each run got):
    python3 tests/bench/bench_addpart.py --contacts 400,1000 --parts box-like,bottle-like \
        --python /tmp/venv-numba/bin/python --no-naive --tmp /tmp
    python3 tests/bench/bench_addpart.py --contacts 400 --parts sphere-like --python /tmp/venv-numba/bin/python \
        --no-naive --tmp /tmp
part         contacts build         kept  kernel s  kern CPU add-part s    CPU s  load  kernel x   CPU x shards same
box-like          400 C           16,659      1.25      0.54       2.21     1.06  7.40
box-like          400 numba       16,659      1.19      0.76       1.43     0.90  7.34     1.06x   0.71x        True
bottle-like       400 C              330      0.49      0.34       1.20     0.74  7.68
bottle-like       400 numba          330      0.58      0.39       1.04     0.59  7.31     0.85x   0.87x        True
box-like        1,000 C          248,565     12.97      9.09      21.85    11.71  7.63
box-like        1,000 numba      248,565     15.77      8.99      16.62    11.12  7.52     0.82x   1.01x        True
bottle-like     1,000 C            4,226      7.87      3.86       9.75     4.74  7.90
bottle-like     1,000 numba        4,226      9.17      4.69       9.81     5.72  7.83     0.86x   0.82x        True
sphere-like       400 C        1,378,226     19.78      9.47      43.90    20.94  7.63
sphere-like       400 numba    1,378,226     13.38      7.15      42.42    20.06  6.77     1.48x   1.32x        True
(an earlier run of the sphere-like row at load 7.4-8.1: C 16.38 s / 6.79 CPU s, numba 19.31 / 7.29.)
At this load single runs scatter by +-40 %; interleaved repeats of the kernel alone (same contacts,
engine.quality.enumerate_fcgs, one process per build answering run after run, builds alternating;
CPU s of one worker thread, min / median of 5 runs, 3 at 1,000 contacts) are steadier:
part         contacts   C min / median   numba min / median   C / numba (min, median)
box-like          400    0.494 / 0.568    0.529 / 0.578        0.93, 0.98
bottle-like       400    0.234 / 0.247    0.253 / 0.304        0.93, 0.81
sphere-like       400    6.588 / 6.887    7.126 / 8.938        0.92, 0.77
box-like        1,000    8.754 / 9.081    9.858 / 9.987        0.89, 0.91
bottle-like     1,000    3.548 / 4.310    5.055 / 5.129        0.70, 0.84
and with 2 worker threads (wall s, 3 runs): sphere-like 400 C 7.79 / 11.79, numba 8.28 / 13.86 (0.94,
0.85); box-like 400 C 0.745 / 0.937, numba 0.837 / 1.189 (0.89, 0.79). Every row's shards, kept
triplets and Q are byte-identical between the builds (sha256), as are the demo's shards and exports.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))  # tests/: reference.py (the naive twin)

from reference import scaled_reference  # noqa: E402

import gripdesign.workflows.parts as parts_mod  # noqa: E402
from gripdesign.engine.quality import contact_data, enumerate_fcgs, triplet_quality  # noqa: E402
from gripdesign.engine.scales import parse_scale  # noqa: E402
from gripdesign.store.catalog import Project  # noqa: E402
from gripdesign.workflows.parts import AddRequest, add_part  # noqa: E402

BOTTLE_PROFILE = np.array([[0.0, 0.0], [30.0, 0.0], [30.0, 100.0], [26.0, 115.0], [12.0, 135.0],
                           [10.0, 140.0], [10.0, 170.0], [0.0, 170.0]])  # (radius, z) mm
PROGRESS_EVERY_S = 15.0


EXAMPLES = HERE.parents[1] / "examples"
EXAMPLE_PARTS = {"milk-carton": "milk_carton.stl", "handset-real": "handset_real.stl",
                 "bottle-real": "bottle_real.stl", "banana-real": "banana_real.stl"}


def make_part(name: str) -> trimesh.Trimesh:
    """One of the benchmark parts, in mm."""
    if name in EXAMPLE_PARTS:
        return trimesh.load(str(EXAMPLES / EXAMPLE_PARTS[name]))
    if name == "sphere-like":
        return trimesh.creation.icosphere(subdivisions=3, radius=40.0)
    if name == "box-like":
        box = trimesh.creation.box((60.0, 40.0, 25.0))
        box.apply_translation([5.0, -3.0, 12.5])
        return box
    if name == "bottle-like":
        return trimesh.creation.revolve(BOTTLE_PROFILE, sections=48)
    raise SystemExit(f"unknown part {name!r} (use {', '.join(PART_NAMES + tuple(EXAMPLE_PARTS))})")


PART_NAMES = ("sphere-like", "box-like", "bottle-like")


def sample_triplets(n: int, m: int, seed: int) -> np.ndarray:
    """m distinct sorted triplets of range(n), seeded (rejection sampling; m << C(n, 3))."""
    rng = np.random.default_rng(seed)
    seen: set[tuple[int, int, int]] = set()
    while len(seen) < min(m, math.comb(n, 3)):
        t = tuple(sorted(int(x) for x in rng.choice(n, 3, replace=False)))
        seen.add(t)
    return np.array(sorted(seen), dtype=np.int64)


def warm_up(proj: Path) -> float:
    """One add-part of a 20-contact part (imports, first calls; a numba build compiles or loads its
    cache here); returns seconds."""
    t0 = time.perf_counter()
    stl = proj.parent / "warmup.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=10.0).export(str(stl))
    add_part(proj, AddRequest(file=stl, name="warmup", contacts=20))
    return time.perf_counter() - t0


def shard_bytes(proj: Path, part_id: int) -> int:
    """Bytes of the part's committed parquet shards (fcgs + labels)."""
    total = 0
    for kind in ("fcgs", "labels"):
        folder = proj / kind / f"part_id={part_id}"
        if folder.is_dir():
            total += sum(f.stat().st_size for f in folder.iterdir() if f.is_file())
    return total


def shard_hashes(proj: Path, part_id: int) -> dict[str, str]:
    """sha256 of each committed parquet shard of the part (fcgs + labels), by relative path."""
    out = {}
    for kind in ("fcgs", "labels"):
        folder = proj / kind / f"part_id={part_id}"
        if folder.is_dir():
            for f in sorted(folder.iterdir()):
                if f.is_file():
                    out[f"{kind}/{f.name}"] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def kernel_only(proj: Path, name: str, workers: int | None, count_fc: bool) -> dict:
    """The enumeration alone (engine.quality.enumerate_fcgs on the stored contacts, no rows or shards):
    wall and process CPU seconds (all threads), and a sha256 of the kept triplets and their Q."""
    with Project.open(proj, read_only=True) as pr:
        row = pr.part(name)
        c = pr.contacts(row["part_id"])
        g = pr.settings.grasp
    cd = contact_data(c.points, c.normals, c.tangents, [row["com_x"], row["com_y"], row["com_z"]], row["rho"],
                      g.mu, g.cone_sides)
    c0, t0 = cpu_self(), time.perf_counter()
    en = enumerate_fcgs(cd, row["q_part"], workers=workers, count_fc=count_fc)
    wall, cpu = time.perf_counter() - t0, cpu_self() - c0
    digest = hashlib.sha256(en.triplets.tobytes() + en.quality.tobytes()).hexdigest()
    return {"kernel_wall_s": wall, "kernel_cpu_s": cpu, "kernel_sha": digest}


def kernel_build() -> str:
    """Which kernel this interpreter imports: "C" (the extension) or "numba" (a .py module)."""
    import gripdesign.engine._qkernel as k

    return "numba" if k.__file__.endswith(".py") else "C"


def hwm_mib(pid: int | str = "self") -> float:
    """Peak RSS of a process (VmHWM, reset at exec, unlike ru_maxrss which keeps the parent's)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def cpu_self() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


# --- the child: one add-part, measured in its own process ---------------------------------------

def run_one(spec: dict) -> int:
    """--one: warm up, then time add_part on spec's part; writes the result JSON to spec['out']."""
    proj, stl, out, prog = Path(spec["proj"]), Path(spec["stl"]), Path(spec["out"]), Path(spec["progress"])
    warm_s = warm_up(proj)
    label = f"{spec['name']} n={spec['contacts']}{' count_fc' if spec['count_fc'] else ''}"
    state = {"t0": 0.0, "last": 0.0}

    def progress(done: int, total: int) -> None:
        now = time.perf_counter()
        if now - state["last"] >= PROGRESS_EVERY_S or done == total:
            state["last"] = now
            prog.write_text(f"{done} {total} {now - state['t0']:.1f}")
            print(f"    [{label}] {100.0 * done / total:5.1f} % of {total:,} triplets decided, "
                  f"{now - state['t0']:.0f} s, RSS peak {hwm_mib():.0f} MiB",
                  flush=True)

    timing = {"rows": 0.0, "search": None}
    chunk_tables, best_grasp = parts_mod.chunk_tables, parts_mod.best_grasp

    def timed_rows(*a, **k):
        t = time.thread_time()
        try:
            return chunk_tables(*a, **k)
        finally:
            timing["rows"] += time.thread_time() - t

    def timed_search(*a, **k):
        t = time.perf_counter()
        try:
            return best_grasp(*a, **k)
        finally:
            timing["search"] = time.perf_counter() - t

    parts_mod.chunk_tables, parts_mod.best_grasp = timed_rows, timed_search
    c0 = cpu_self()
    state["t0"] = state["last"] = time.perf_counter()
    res = add_part(proj, AddRequest(file=stl, name=spec["name"], contacts=spec["contacts"], workers=spec["workers"],
                                    count_fc=spec["count_fc"]), progress=progress)
    wall = time.perf_counter() - state["t0"]
    cpu = cpu_self() - c0
    row = {"warm_s": warm_s, "wall_s": wall, "cpu_s": cpu, "n_triplets": res["n_triplets"], "n_fc": res["n_fc"],
           "kept": res["n_grasps"], "labelings": res["n_labelings"], "best_q": res["best_q"] or 0.0,
           "part_id": res["part_id"], "shard_bytes": shard_bytes(proj, res["part_id"]), "rss_mib": hwm_mib(),
           "rows_us": timing["rows"] / res["n_grasps"] * 1e6 if res["n_grasps"] else None, "search_s": timing["search"],
           "shards": shard_hashes(proj, res["part_id"]), "build": kernel_build()}
    row.update(kernel_only(proj, spec["name"], spec["workers"], spec["count_fc"]))
    out.write_text(json.dumps(row))
    return 0


# --- the parent ---------------------------------------------------------------------------------

def spawn(spec: dict, time_limit: float | None) -> dict:
    """Run --one in a subprocess: its result, or the fraction reached when stopped by time_limit.

    Peak RSS is the child's VmHWM (its own report at the end, else the last poll of /proc/PID)."""
    t0 = time.perf_counter()
    child = subprocess.Popen([spec.get("python") or sys.executable, str(Path(__file__).resolve()), "--one",
                              json.dumps(spec)])
    stopped, rss = False, float("nan")
    while True:
        h = hwm_mib(child.pid)  # VmHWM is already a running peak; nan once the child has exited
        rss = rss if math.isnan(h) else h
        pid, status, ru = os.wait4(child.pid, os.WNOHANG)
        if pid:
            break
        if time_limit is not None and not stopped and time.perf_counter() - t0 > time_limit:
            os.kill(child.pid, signal.SIGTERM)  # our own child, by id
            stopped = True
        time.sleep(0.2)
    child.returncode = os.waitstatus_to_exitcode(status)
    out = Path(spec["out"])
    if out.exists():
        return dict(json.loads(out.read_text()), stopped=False)
    prog = Path(spec["progress"])
    done, total, secs = (prog.read_text().split() if prog.exists() else ("0", "1", "0"))
    if not stopped:
        raise SystemExit(f"the child for {spec['name']} failed (exit {child.returncode})")
    return {"stopped": True, "rss_mib": rss, "done": int(done), "n_triplets": int(total), "wall_s": float(secs),
            "cpu_s": ru.ru_utime + ru.ru_stime}


def naive_compare(proj: Path, name: str, n: int, sample: int, seed: int) -> dict:
    """Per-triplet naive Qhull loop (the part's torque scale, its wrenches built from their definition)
    on a seeded sample of the stored contacts; max |dQ| vs the kernel (times the scale's factor)."""
    with Project.open(proj, read_only=True) as pr:
        row = pr.part(name)
        c = pr.contacts(row["part_id"])
        mu, s = pr.settings.grasp.mu, pr.settings.grasp.cone_sides
    scale = parse_scale(row["torque_scale"])
    com = np.array([row["com_x"], row["com_y"], row["com_z"]])
    tris = sample_triplets(n, sample, seed)
    t0 = time.perf_counter()
    off = scaled_reference(c.points, c.normals, c.tangents, com, row["rho"], mu, s, scale.setting, tris)
    q_naive = np.where(off > 1e-9 * scale.factor(mu), off, 0.0)
    naive_s = time.perf_counter() - t0
    cd = contact_data(c.points, c.normals, c.tangents, com, scale.length(row["rho"]), mu, s)
    dq = float(np.abs(scale.scaled(triplet_quality(cd, tris), mu) - q_naive).max())
    return {"naive_us": naive_s / len(tris) * 1e6, "max_dq": dq, "sample": len(tris)}


def one_row(tmp: Path, name: str, n: int, args, count_fc: bool, naive: bool, scale: str = "rho",
            python: str | None = None) -> dict:
    """A fresh project on torque scale `scale`, one child add-part (with interpreter python, default
    this one), the naive comparison; the project is removed after."""
    with tempfile.TemporaryDirectory(prefix=f"{name}-{n}-", dir=tmp) as d:
        root = Path(d)
        proj = root / "proj"
        Project.init(proj).close()
        toml = proj / "gripdesign.toml"
        value = parse_scale(scale).setting
        toml.write_text(toml.read_text().replace('torque_scale = "rho"', "torque_scale = "
                                                 + (f'"{value}"' if isinstance(value, str) else repr(value))))
        stl = root / f"{name}.stl"
        make_part(name).export(str(stl))
        spec = {"proj": str(proj), "stl": str(stl), "name": name, "contacts": n, "workers": args.workers,
                "count_fc": count_fc, "out": str(root / "result.json"), "progress": str(root / "progress.txt"),
                "python": python}
        load1 = os.getloadavg()[0]
        r = spawn(spec, args.time_limit)
        r.update(part=name, contacts=n, load1=load1, count_fc=count_fc, scale=scale)
        if naive and not r["stopped"]:
            r.update(naive_compare(proj, name, n, args.sample, args.seed))
    return r


def fmt_row(r: dict) -> str:
    tps = r["n_triplets"] / r["wall_s"] if not r["stopped"] else r["done"] / max(r["wall_s"], 1e-9)
    head = f"{r['part']:<12} {r['scale']:>6} {r['contacts']:>8,} {r['n_triplets']:>13,} "
    if r["stopped"]:
        return (head + f"STOPPED at {100.0 * r['done'] / r['n_triplets']:.1f} % after {r['wall_s']:.0f} s "
                f"({tps / 1e6:.2f} M triplets/s so far), peak RSS {r['rss_mib']:.0f} MiB, load {r['load1']:.2f}")
    search = "-" if r["search_s"] is None else (f"{r['search_s']:.2f} "
                                                f"({r['search_s'] / max(r['wall_s'] - r['search_s'], 1e-9):.2f}x)")
    s = (head + f"{r['kept']:>11,} {r['wall_s']:>8.2f} {r['cpu_s']:>8.2f} {tps / 1e6:>9.2f} "
         f"{r['rss_mib']:>8.0f} {r['shard_bytes'] / 2**20:>10.1f} {r['load1']:>5.2f} "
         f"{'-' if r['rows_us'] is None else format(r['rows_us'], '.2f'):>9} "
         f"{search:>13} {r['best_q']:>7.4f}")
    if "naive_us" in r:
        fast_per = r["wall_s"] / r["n_triplets"]
        s += f" {r['naive_us']:>9.1f} {r['naive_us'] * 1e-6 / fast_per:>8.0f}x {r['max_dq']:>9.1e}"
    return s


HEAD = (f"{'part':<12} {'scale':>6} {'contacts':>8} {'triplets':>13} {'kept':>11} {'wall s':>8} {'CPU s':>8} "
        f"{'M tr/s':>9} {'RSS MiB':>8} {'shards MiB':>10} {'load':>5} {'rows us/g':>9} {'search s':>13} {'best Q':>7} "
        f"{'naive us':>9} {'ratio':>9} {'max|dQ|':>9}")
XHEAD = (f"{'part':<12} {'contacts':>8} {'pruned s':>9} {'exhaust s':>9} {'exh CPU s':>9} {'exh RSS':>8} "
         f"{'n_fc':>13} {'speed-up':>9} {'kept same':>9} {'best Q same':>11}")


def fmt_x(p: dict, x: dict) -> str:
    if x["stopped"] or p["stopped"]:
        return f"{p['part']:<12} {p['contacts']:>8,} (a run was stopped by --time-limit)"
    return (f"{p['part']:<12} {p['contacts']:>8,} {p['wall_s']:>9.2f} {x['wall_s']:>9.2f} {x['cpu_s']:>9.2f} "
            f"{x['rss_mib']:>8.0f} {x['n_fc']:>13,} {x['wall_s'] / p['wall_s']:>8.2f}x "
            f"{str(p['kept'] == x['kept']):>9} {str(p['best_q'] == x['best_q']):>11}")


def side_by_side(tmp: Path, name: str, n: int, args, index: int) -> list[dict]:
    """One row per interpreter (this one first on even rows, last on odd ones: drift cancels)."""
    pythons = [sys.executable] + csv_list(args.python)
    order = pythons if index % 2 == 0 else pythons[::-1]
    got = {}
    for py in order:
        r = one_row(tmp, name, n, args, args.exhaustive, False, python=py)
        r["python"] = py
        got[py] = r
        print(f"  {name} n={n} [{r.get('build', '?')}, {py}]: kernel {r.get('kernel_wall_s', 0):.2f} s, "
              f"add-part {r['wall_s']:.2f} s", flush=True)
    return [got[py] for py in pythons]


SBS_HEAD = (f"{'part':<12} {'contacts':>8} {'build':<6} {'kept':>11} {'kernel s':>9} {'kern CPU':>9} "
            f"{'add-part s':>10} {'CPU s':>8} {'load':>5} {'kernel x':>9} {'CPU x':>7} {'shards same':>11}")


def print_side_by_side(builds: list[list[dict]]) -> None:
    """The --python table: per row and build, kernel wall / CPU s (enumeration only, all threads),
    add-part wall / CPU s; x: this interpreter's time / that build's (< 1: this one is faster);
    shards same: the part's parquet shards and the kernel's output have the same sha256 as this
    interpreter's."""
    print(SBS_HEAD)
    print("-" * len(SBS_HEAD))
    for group in builds:
        base = group[0]
        for r in group:
            if r["stopped"]:
                print(f"{r['part']:<12} {r['contacts']:>8,} (stopped by --time-limit)")
                continue
            x = "" if r is base else (f"{base['kernel_wall_s'] / r['kernel_wall_s']:>8.2f}x "
                                      f"{base['kernel_cpu_s'] / r['kernel_cpu_s']:>6.2f}x "
                                      f"{str(r['shards'] == base['shards'] and r['kernel_sha'] == base['kernel_sha']):>11}")
            print(f"{r['part']:<12} {r['contacts']:>8,} {r['build']:<6} {r['kept']:>11,} {r['kernel_wall_s']:>9.2f} "
                  f"{r['kernel_cpu_s']:>9.2f} {r['wall_s']:>10.2f} {r['cpu_s']:>8.2f} {r['load1']:>5.2f} {x}")


def csv_list(text: str, cast=str) -> list:
    return [cast(t.strip()) for t in text.split(",") if t.strip()]


def parse(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--contacts", default="400", help="comma-separated contact counts (default 400, the paper's)")
    ap.add_argument("--parts", default=",".join(PART_NAMES),
                    help=f"comma-separated parts (default the three synthetic ones; also {', '.join(EXAMPLE_PARTS)})")
    ap.add_argument("--scales", default="rho,paper", help="comma-separated torque scales: rho, paper or a length in mm "
                                                           "(default rho,paper)")
    ap.add_argument("--compare-exhaustive", "--count-fc", action="store_true", dest="exhaustive",
                    help="also run each row with count_fc=True (the exhaustive path) and print the speed-up")
    ap.add_argument("--sample", type=int, default=2000, help="triplets in the naive loop's sample (default 2000)")
    ap.add_argument("--no-naive", action="store_true", help="skip the naive Qhull comparison")
    ap.add_argument("--workers", type=int, default=None, help="enumeration threads (default: all cores)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the triplet sample")
    ap.add_argument("--tmp", default=None, help="folder for the temporary projects (default $TMPDIR)")
    ap.add_argument("--time-limit", type=float, default=None, help="stop a child after this many seconds")
    ap.add_argument("--python", default=None,
                    help="comma-separated other interpreters (e.g. another venv's python with another kernel "
                         "build): every row runs with this one and each of them, alternating, and the table "
                         "compares kernel and add-part times and the shards' sha256")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse(argv)
    if args.one is not None:
        return run_one(json.loads(args.one))
    counts, names, scales = csv_list(args.contacts, int), csv_list(args.parts), csv_list(args.scales)
    for name in names:
        make_part(name)
    for scale in scales:
        parse_scale(float(scale) if scale not in ("rho", "paper") else scale)
    print(f"gripdesign add-part benchmark: contacts {counts}, parts {names}, workers {args.workers or os.cpu_count()}, "
          f"{os.cpu_count()} cores; load average at start {' '.join(f'{x:.2f}' for x in os.getloadavg())}",
          flush=True)
    rows, pairs, builds = [], [], []
    with tempfile.TemporaryDirectory(prefix="gripdesign-bench-", dir=args.tmp) as tmp:
        Project.init(Path(tmp) / "warm" / "proj").close()
        print(f"warm-up (a 20-contact add-part): {warm_up(Path(tmp) / 'warm' / 'proj'):.2f} s", flush=True)
        for n in counts:
            for name in names:
                if args.python:
                    builds.append(side_by_side(Path(tmp), name, n, args, len(builds)))
                    continue
                for scale in scales:
                    scale = scale if scale in ("rho", "paper") else float(scale)
                    rows.append(one_row(Path(tmp), name, n, args, False, not args.no_naive, scale))
                    print(f"  {name} {scale} n={n}: {rows[-1]['wall_s']:.2f} s", flush=True)
                    if args.exhaustive:
                        pairs.append((rows[-1], one_row(Path(tmp), name, n, args, True, False, scale)))
                        print(f"  {name} {scale} n={n} count_fc: {pairs[-1][1]['wall_s']:.2f} s", flush=True)
    if builds:
        print_side_by_side(builds)
        print(f"load average at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
        return 0
    print(HEAD)
    print("-" * len(HEAD))
    for r in rows:
        print(fmt_row(r))
    if pairs:
        print()
        print(XHEAD)
        print("-" * len(XHEAD))
        for p, x in pairs:
            print(fmt_x(p, x))
    print(f"load average at end {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
