"""Benchmark: the common-design search against a scipy cKDTree twin of the search it replaced.

    python tests/bench/bench_solve.py                # 2 and 5 parts, 1 M FCGS rows each
    python tests/bench/bench_solve.py --grasps 200000 --parts 2

Data (synthetic but realistic): each part is an ellipsoid of a family (axes
varying by 10-20 %); 400 contacts on it; random triplets whose normals all lie
within atan(mu) of the contact plane (a necessary force-closure condition) get
their real canonical and admissible labelings (engine/features.py); that
geometric sample is replicated with small feature jitter (0.3 eps) up to the
requested FCGS size, each copy with its sample's labelings. Stored Q follows a
skewed law on (0.1, 0.6). Files are cached under $TMPDIR/gripdesign-bench/.

Each side runs in a child process of its own (its peak RSS is the child's): the
search (store/search.py: read, index, reduce, greedy, exhaustive; then the designs
by non-maximum suppression, store/solve.designs_of) and its twin, the search as it
was before the index (the same pairwise reduction and capped rounds with cKDTree ball
queries listing every match, then exact hull intersection, engine/match.hull_add). Both
are exact, so their taking-part pivot grasps must be identical (asserted). Prints the
table of the README (parts, rows per part, search s, designs s, peak RSS, twin s).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from scipy.spatial import cKDTree

from gripdesign.engine.features import FEATURE_NAMES, canonical_features, labelings
from gripdesign.engine.match import D, LIN, THETA, eps_vector, hull_add, normalize_theta
from gripdesign.store.settings import Settings
from gripdesign.workflows.solve import designs_of
from gripdesign.store.search import choose_pivot, search_common

CAPPED = (1, 16, 256, None)  # the twin's rounds: state caps per pivot grasp, then exhaustive

# a family of superellipsoids |x/a|^p + |y/b|^p + |z/c|^p = 1: (a, b, c) mm, p; each one
# SCALE x the size of the one before, so that their edge lengths overlap only in part
SCALE = 1.4
SHAPES = [(tuple(SCALE ** k * np.array(ax)), pw) for k, (ax, pw) in enumerate(
    [((40.0, 30.0, 20.0), 2.0), ((30.0, 30.0, 60.0), 4.0), ((70.0, 25.0, 25.0), 2.0), ((50.0, 40.0, 15.0), 3.0),
     ((25.0, 45.0, 35.0), 6.0)])]
MU = 0.6
MARGIN = 0.10


# ----------------------------------------------------------------------------- data
def surface(rng, axes, power: float, n: int):
    """n random points of a superellipsoid and their outward unit normals (mm)."""
    a = np.asarray(axes)
    u = rng.normal(size=(n, 3))
    s = np.sum(np.abs(u / a) ** power, axis=1) ** (-1.0 / power)
    p = u * s[:, None]
    g = np.sign(p) * np.abs(p) ** (power - 1) / a ** power
    return p, g / np.linalg.norm(g, axis=1, keepdims=True)


def make_part(seed: int, shape, n_grasps: int, n_contacts: int = 400) -> pa.Table:
    """A part's labelings (columns of view ``labelings``): the first n_grasps random triplets
    of n_contacts surface points whose normals all lie within atan(mu) of the contact plane."""
    rng = np.random.default_rng(seed)
    p, nrm = surface(rng, *shape, n_contacts)
    kept = []
    total = 0
    while total < n_grasps:
        t = np.sort(rng.integers(0, n_contacts, (400_000, 3)), axis=1)
        t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2])]
        _, f = canonical_features(p, nrm, t)
        t = t[np.all(np.abs(f[:, 3:6] - math.pi / 2) < math.atan(MU), axis=1)]
        kept.append(t)
        total += len(t)
    trip = np.unique(np.concatenate(kept), axis=0)
    trip = trip[rng.permutation(len(trip))[:n_grasps]]
    g, perm, lab, feat, lens = labelings(p, nrm, trip, MARGIN)
    q = np.round(0.1 + 0.5 * rng.beta(1.2, 4.0, len(trip)), 4)
    cols = {"grasp_id": g.astype(np.int64), "perm": perm.astype(np.int8), "c1": lab[:, 0], "c2": lab[:, 1],
            "c3": lab[:, 2], "quality": q[g]}
    cols.update({name: feat[:, k] for k, name in enumerate(FEATURE_NAMES)})
    cols.update({name: lens[:, k] for k, name in enumerate(("len12", "len23", "len31"))})
    return pa.table(cols)


def dataset(n_parts: int, n_grasps: int) -> tuple[Path, list[dict]]:
    """Cached parquet files, one per part, and the parts rows."""
    root = Path(os.environ.get("TMPDIR", tempfile.gettempdir())) / "gripdesign-bench" / f"s{SCALE}-{n_grasps}"
    root.mkdir(parents=True, exist_ok=True)
    parts = []
    for k in range(n_parts):
        path = root / f"part_id={k + 1}" / "labels.parquet"
        if not path.exists():
            t0 = time.perf_counter()
            table = make_part(100 + k, SHAPES[k], n_grasps)
            path.parent.mkdir(exist_ok=True)
            pq.write_table(table, path)
            print(f"  generated part {k + 1}: {table.num_rows:,} labelings in {time.perf_counter() - t0:.1f} s",
                  flush=True)
        parts.append({"part_id": k + 1, "n_grasps": n_grasps, "file": str(path)})
    return root, parts


def connect(parts: list[dict]) -> duckdb.DuckDBPyConnection:
    con = duckdb.connect()
    con.execute("SET threads = 2")
    con.execute("SET memory_limit = '6GB'")
    files = ", ".join(f"'{p['file']}'" for p in parts)
    con.execute(f"CREATE VIEW labelings AS SELECT * FROM read_parquet([{files}], hive_partitioning = true, "
                "hive_types = {'part_id': BIGINT})")
    return con


# ----------------------------------------------------------------------------- cKDTree twin
class KdSearch:
    """The search of workflows/solve.py with scipy cKDTree in place of the SQL join."""

    def __init__(self, con, parts, tol, rounds=CAPPED, chunk=20_000):
        self.tol, self.rounds, self.chunk = tol, rounds, chunk
        pivot = choose_pivot(parts)
        self.order = [pivot] + sorted(p["part_id"] for p in parts if p["part_id"] != pivot)
        self.max_states = self.max_candidates = 0
        self.names = []
        self.rows = [self._load(con, pid) for pid in self.order]
        self.offsets = np.cumsum([0] + [len(n) for n in self.names])

    def chosen(self, path) -> dict:
        """{part_id: (grasp_id, perm)} of a witness path of lids."""
        out = {}
        for lid in path:
            k = int(np.searchsorted(self.offsets, lid, side="right")) - 1
            g, p = self.names[k][lid - self.offsets[k]]
            out[self.order[k]] = (int(g), int(p))
        return out

    def _load(self, con, pid):
        eps = self.tol.eps_d
        names = ", ".join(FEATURE_NAMES)
        t = con.execute(f"SELECT grasp_id, perm, quality, {names} FROM labelings WHERE part_id = ? AND "
                        "(perm = 0 OR (len12 * (1 + ?) >= len23 AND len23 * (1 + ?) >= len31)) "
                        "ORDER BY grasp_id, perm", [pid, eps, eps]).fetchnumpy()
        feats = normalize_theta(np.stack([np.asarray(t[n], dtype=np.float64) for n in FEATURE_NAMES], axis=1))
        g = np.asarray(t["grasp_id"], np.int64)
        self.names.append(np.stack([g, np.asarray(t["perm"], np.int64)], axis=1))  # lid -> (grasp, perm)
        return {"g": g, "q": np.asarray(t["quality"], np.float64), "f": feats, "i": np.arange(len(g))}

    def _scaled(self, f):
        eps = eps_vector(self.tol)
        u = np.empty_like(f)
        u[:, LIN] = f[:, LIN] / eps[LIN]
        u[:, D] = np.log(f[:, D]) / eps[D]
        box = np.zeros(9)
        box[THETA] = 2 * math.pi / eps[THETA]
        u[:, THETA] = np.mod((f[:, THETA] + math.pi) / eps[THETA], box[THETA])
        u[:, THETA] = np.where(u[:, THETA] >= box[THETA], 0.0, u[:, THETA])
        return u, box

    def _tree(self, f):
        u, box = self._scaled(f)
        lo = u.min(axis=0) if len(u) else np.zeros(9)
        shift = np.where(box > 0, 0.0, -lo + 4.0)
        return cKDTree(u + shift, boxsize=np.where(box > 0, box, 0.0)), shift

    def _pairs(self, tree, shift, lo, hi, target):
        """Chunks of (state index, target row) of every grown hull that still fits."""
        from gripdesign.engine.match import hull_centre

        a, chunk = 0, self.chunk
        while a < len(lo):
            c = hull_centre(lo[a:a + chunk], hi[a:a + chunk])
            u, _ = self._scaled(c)
            lists = tree.query_ball_point(u + shift, 2.0 + 1e-6, p=np.inf, return_sorted=False)
            lens = np.fromiter((len(x) for x in lists), np.int64, len(lists))
            start, a = a, a + len(lists)
            chunk = int(min(self.chunk, max(64, len(lists) * 2_000_000 / max(1, lens.sum()))))  # bound memory
            if lens.sum() == 0:
                continue
            s = np.repeat(np.arange(start, start + len(lists)), lens)
            t = np.concatenate([np.asarray(x, np.int64) for x in lists if len(x)])
            del lists
            _, _, ok = hull_add(lo[s], hi[s], target[t], self.tol)
            yield s[ok], t[ok]

    def _all_pairs(self, tree, shift, lo, hi, target):
        got = list(self._pairs(tree, shift, lo, hi, target))
        if not got:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        return np.concatenate([g[0] for g in got]), np.concatenate([g[1] for g in got])

    def _reduce(self):
        """Pairwise reduction of the pivot by nearest-neighbour existence tests (ball queries only
        near 2 eps); returns the search order of the other parts (as workflows/solve.py)."""
        left = {}
        for dst in range(1, len(self.rows)):
            a, b = self.rows[0], self.rows[dst]
            if len(a["g"]):
                tree, shift = self._tree(b["f"])
                u, _ = self._scaled(a["f"])
                dist, _ = tree.query(u + shift, k=1, distance_upper_bound=2.0 + 1e-6, p=np.inf)
                keep = dist <= 2.0 - 1e-6
                unsure = np.flatnonzero(~keep & np.isfinite(dist))
                if len(unsure):
                    s, _ = self._all_pairs(tree, shift, a["f"][unsure], a["f"][unsure], b["f"])
                    keep[unsure[np.unique(s)]] = True
                self.rows[0] = {k: v[keep] for k, v in a.items()}
            left[dst] = len(self.rows[0]["g"])
        return sorted(left, key=lambda j: (left[j], j))

    def run(self):
        chain = [0] + self._reduce()
        offsets = self.offsets  # lid = the row's rank over all parts (as sv_lab)
        todo = np.unique(self.rows[0]["g"])
        wit = {}
        for r, cap in enumerate(self.rounds):
            if len(todo) == 0:
                break
            exhaustive = cap is None or r == len(self.rounds) - 1
            todo, found = self._round(chain, offsets, todo, cap, exhaustive)
            wit.update(found)
        return dict(sorted(wit.items()))

    def _round(self, chain, offsets, todo, cap, exhaustive):
        p0 = self.rows[0]
        sel = np.flatnonzero(np.isin(p0["g"], todo))
        pg, score, path = p0["g"][sel], p0["q"][sel], p0["i"][sel][:, None] + offsets[0]
        lo = hi = p0["f"][sel]
        trunc = set()
        for j, pidx in enumerate(chain[1:], start=1):
            last = j == len(chain) - 1
            part = self.rows[pidx]
            tree, shift = self._tree(part["f"])
            k = 1 if last else cap
            keep_cap = last or not exhaustive
            kept, counts, n_grown = [], {}, 0
            for s, t in self._pairs(tree, shift, lo, hi, part["f"]):  # grown states, chunk by chunk
                n_grown += len(s)
                lo2, hi2, _ = hull_add(lo[s], hi[s], part["f"][t], self.tol)
                g = (pg[s], np.minimum(score[s], part["q"][t]),
                     np.concatenate([path[s], (part["i"][t] + offsets[pidx])[:, None]], axis=1), lo2, hi2)
                if keep_cap:
                    for key, n in zip(*np.unique(g[0], return_counts=True)):
                        counts[int(key)] = counts.get(int(key), 0) + int(n)
                    g = tuple(x[_top_k(g[0], g[1], g[2], k)] for x in g)  # top-k of a union: of the parts'
                kept.append(g)
            self.max_candidates = max(self.max_candidates, n_grown)
            if kept:
                pg, score, path, lo, hi = (np.concatenate([g[m] for g in kept]) for m in range(5))
            else:
                pg, score, path, lo, hi = pg[:0], score[:0], path[:0, :0], lo[:0], hi[:0]
                path = np.zeros((0, j + 1), np.int64)
            if not last and keep_cap:
                trunc.update(key for key, n in counts.items() if n > k)
            keep = _top_k(pg, score, path, k) if keep_cap else _dedup_hulls(pg, score, path, lo, hi)
            keep = np.sort(keep)
            pg, score, path, lo, hi = pg[keep], score[keep], path[keep], lo[keep], hi[keep]
            self.max_states = max(self.max_states, len(pg))
        found = {int(g): (float(sc), tuple(int(x) for x in pa_)) for g, sc, pa_ in zip(pg, score, path)}
        left = np.array(sorted(trunc - set(found)), dtype=np.int64)
        return left, found


def _top_k(pg, score, path, k):
    """Indices of the k best states per pivot grasp: highest score, then smallest path."""
    order = np.lexsort(tuple(path[:, c] for c in range(path.shape[1] - 1, -1, -1)) + (-score, pg))
    return order[_rank_in_group(pg[order]) < k]


def _group_ids(sorted_keys):
    return np.concatenate([[0], np.cumsum(sorted_keys[1:] != sorted_keys[:-1])]) if len(sorted_keys) else \
        np.zeros(0, np.int64)


def _rank_in_group(sorted_keys):
    if len(sorted_keys) == 0:
        return np.zeros(0, np.int64)
    gid = _group_ids(sorted_keys)
    start = np.flatnonzero(np.concatenate([[True], sorted_keys[1:] != sorted_keys[:-1]]))
    return np.arange(len(sorted_keys)) - start[gid]


def _dedup_hulls(pg, score, path, lo, hi):
    """Index of the best path per (pivot grasp, hull): highest score, then smallest path."""
    key = np.concatenate([pg[:, None].astype(np.float64), lo, hi], axis=1)
    order = np.lexsort(tuple(path[:, c] for c in range(path.shape[1] - 1, -1, -1)) + (-score,)
                       + tuple(key[:, c] for c in range(key.shape[1] - 1, -1, -1)))
    k = key[order]
    first = np.concatenate([[True], np.any(k[1:] != k[:-1], axis=1)])
    return order[first]


# ----------------------------------------------------------------------------- main
def run_side(side: str, n_parts: int, n_grasps: int, out: str) -> None:
    """Child: one side on the cached data; writes its figures and taking-part pivot grasps to ``out``."""
    import json
    import resource

    tol = Settings().tolerances
    _, parts = dataset(n_parts, n_grasps)
    con = connect(parts)
    con.execute("SELECT count(*) FROM labelings").fetchall()  # warm: the parquet metadata
    t0 = time.perf_counter()
    if side == "search":
        res = search_common(con, parts, tol)
        t1 = time.perf_counter()
        designs = designs_of(res, tol)
        fig = {"search_s": t1 - t0, "designs_s": time.perf_counter() - t1, "designs": len(designs),
               "taking": [int(g) for g in res.grasps], "rounds": res.stats.rounds,
               "stages": res.stats.stages, "labelings": res.stats.labels}
    else:
        got = KdSearch(con, parts, tol).run()
        fig = {"twin_s": time.perf_counter() - t0, "taking": sorted(int(g) for g in got)}
    use = resource.getrusage(resource.RUSAGE_SELF)
    fig["rss_mb"], fig["cpu_s"] = use.ru_maxrss / 1024, use.ru_utime + use.ru_stime
    Path(out).write_text(json.dumps(fig, default=str))


def child(side: str, n_parts: int, n_grasps: int) -> dict:
    import json
    import subprocess

    with tempfile.NamedTemporaryFile(suffix=".json") as f:
        subprocess.run([sys.executable, __file__, "--side", side, "--parts", str(n_parts), "--grasps",
                        str(n_grasps), "--out", f.name], check=True)
        return json.loads(Path(f.name).read_text())


def bench(n_parts: int, n_grasps: int, twin: bool) -> dict:
    dataset(n_parts, n_grasps)  # generate (and cache) the parts first
    s = child("search", n_parts, n_grasps)
    print(f"  {n_parts} parts: search {s['search_s']:.1f} s, designs {s['designs_s']:.1f} s, "
          f"{len(s['taking']):,} pivot grasps take part, {s['designs']:,} designs, peak RSS {s['rss_mb']:,.0f} MB, "
          f"CPU {s['cpu_s']:.1f} s (whole child); "
          f"stages {s['stages']}; rounds {s['rounds']}", flush=True)
    row = {"parts": n_parts, "rows": n_grasps, **s}
    if twin:
        t = child("twin", n_parts, n_grasps)
        assert t["taking"] == s["taking"], (len(t["taking"]), len(s["taking"]))
        print(f"  {n_parts} parts: twin {t['twin_s']:.1f} s (the same pivot grasps), peak RSS {t['rss_mb']:,.0f} MB, "
              f"CPU {t['cpu_s']:.1f} s; ratio {t['twin_s'] / s['search_s']:.1f} (CPU {t['cpu_s'] / s['cpu_s']:.1f})",
              flush=True)
        row.update(twin_s=t["twin_s"], twin_rss_mb=t["rss_mb"], twin_cpu_s=t["cpu_s"])
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grasps", type=int, default=1_000_000, help="FCGS rows per part")
    ap.add_argument("--parts", type=int, nargs="*", default=[2, 5], help="part counts to run")
    ap.add_argument("--no-twin", action="store_true", help="skip the cKDTree twin")
    ap.add_argument("--side", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.side:
        run_side(args.side, args.parts[0], args.grasps, args.out)
        return 0
    rows = [bench(n, args.grasps, not args.no_twin) for n in args.parts]
    print("| parts | rows per part | search s | designs s | verify s | peak RSS | twin s | twin / search |")
    print("| ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        twin = f"{r['twin_s']:.1f} | {r['twin_s'] / r['search_s']:.1f}x" if "twin_s" in r else "- | -"
        print(f"| {r['parts']} | {r['rows']:,} | {r['search_s']:.1f} | {r['designs_s']:.1f} | - | "
              f"{r['rss_mb'] / 1024:.2f} GiB | {twin} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
