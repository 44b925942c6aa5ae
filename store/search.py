"""The common-design search in DuckDB SQL (store.solve drives it, verifies and stores designs).

docs/design.md §7, "Covering" / "Solution" / "Verification". The
cross-part match runs in SQL (store/sql/solve_*.sql); Python prepares the
parameters, drives the steps and reads the results.

Search (exact, bounded):
1. ``sv_lab``: the solved parts' labelings admissible under this solve's eps_d,
   with their home cells on a grid of the six selective dimensions (gamma1,
   gamma2, ln d, theta1..3; cell = 4 eps, theta in N equal circular cells).
2. Pairwise reduction: a pivot labeling without a partner in some other part is
   dropped (the parts are then searched most selective first). Two passes with the
   same decisions as one: against the thinned labelings of the other part (``sv_thin``:
   REDUCE_PER_CELL per home cell, see 3.) first, then against all of them for the pivot
   labelings still without a partner (forward checking in 4. does the same).
3. Thinned greedy rounds (ROUNDS' ("thin", T) entries, T = 4, 16, 64, 256): the same steps
   as 4. with cap 1, but joined against ``sv_thin_r``, each part's T labelings of highest
   stored Q per home cell (solve_thin.sql), and without forward checking. Similar parts
   crowd their labelings into few cells (50 near-identical boxes at 400 contacts: 1.2 M
   labelings, ~100 cells per part), so a state meets at most 64 T candidates instead of
   thousands. A pivot grasp whose chain completes takes part (its chain is its witness);
   every other one stays undecided: a thinned round never decides negatively.
4. Rounds over the still undecided pivot grasps: states (pivot grasp, running
   hull, path) grow part by part (hash join on the cells a hull can still
   reach + exact residual filter); a round with cap K keeps per pivot grasp the
   K states of highest worst-part stored Q; after each step, the states that some
   part still to be joined cannot extend are dropped (forward checking: every
   solution's hull contains the state's). A pivot grasp with a full chain takes
   part (its best chain is its witness); one that found none and was never
   truncated does not; truncated ones go to the next round with a larger cap.
5. The last round is exhaustive (_exact_round): for each labeling of a pivot
   grasp still undecided, the labelings of every other part that fit it (one
   join), then a depth-first search with forward checking, the part with the
   fewest fitting labelings next, and branch and bound on the worst-part stored
   Q (so its witness is the best). A breadth-first exhaustive round grows
   exponentially on many similar parts (50 parts: millions of states by the
   fourth part); this one decides them in seconds.
So the taking-part set is exactly the brute force's, while the states kept are
at most K per pivot grasp.

The search runs on its own in-memory DuckDB connection (search_connection) with
a view ``labelings`` over the committed shard files of the solved parts, read
while the catalog was open; the catalog is closed during the search, so an
add-part may commit meanwhile (the solve then stores its designs only if the
solved parts' generations are unchanged; shard files are never rewritten in
place). The connection's temp tables spill to ``<project>/.tmp-duckdb/<pid>-<n>/``
above its memory limit (GRIPDESIGN_SOLVE_MEMORY: a DuckDB memory_limit such as
'4GB' or '30%'; default 50 % of RAM), a folder removed when the search ends.
"""
from __future__ import annotations

import contextlib
import itertools
import math
import os
import re
import shutil
import time
from dataclasses import dataclass, field
from importlib import resources

import duckdb
import numpy as np

from gripdesign.engine.errors import GripError

THIN = "thin"  # ("thin", T): a greedy round (cap 1) over T labelings per (part, home cell), no forward checking
REDUCE_PER_CELL = 4  # thinned labelings per (part, home cell) in the reduction's first pass
FEW_STATES = 2000  # forward checking's second pass hashes the states' probe rows when at most this many
# the rounds: thinned greedy ones, then state caps per pivot grasp; None = exhaustive
ROUNDS = ((THIN, 4), (THIN, 16), (THIN, 64), (THIN, 256), 1, 16, 256, None)
CELL_MARGIN = 1e-9  # cells; widens each probed range so rounding never drops a cell
CELL_EPS = 4.0  # grid cell width in tolerances: a hull probes at most 2 cells per dimension
_PARAM = re.compile(r"\$([A-Za-z_]\w*)")
MEMORY_ENV = "GRIPDESIGN_SOLVE_MEMORY"  # the search connection's DuckDB memory_limit ('4GB', '30%')
DEFAULT_MEMORY = "50%"  # of the RAM DuckDB detects: room for the verification and for other processes
TMP_DIR = ".tmp-duckdb"  # <project>/.tmp-duckdb/<pid>-<n>/: the search's spill files, removed after it
_SEARCHES = itertools.count()  # numbers this process's spill folders


def memory_limit() -> str:
    """The search connection's DuckDB memory_limit: $GRIPDESIGN_SOLVE_MEMORY, else DEFAULT_MEMORY."""
    return os.environ.get(MEMORY_ENV, "").strip() or DEFAULT_MEMORY


def _sweep_stale(base) -> None:
    """Remove spill folders <pid>-<n> of processes that are gone (a killed solve's leftovers)."""
    for d in sorted(base.glob("*-*")) if base.is_dir() else []:
        pid = d.name.split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            os.kill(int(pid), 0)
        except ProcessLookupError:
            shutil.rmtree(d, ignore_errors=True)
        except PermissionError:  # another user's live process
            pass


@contextlib.contextmanager
def search_connection(root, view_sql: str):
    """An in-memory DuckDB connection whose TEMP view ``labelings`` is ``view_sql``.

    Spills to ``root/.tmp-duckdb/<pid>-<n>/`` above memory_limit(); the folder (and
    .tmp-duckdb itself, once empty) is removed on exit. GripError on a bad memory limit.
    """
    base = root / TMP_DIR
    _sweep_stale(base)
    tmp = base / f"{os.getpid()}-{next(_SEARCHES)}"
    limit = memory_limit()
    try:
        tmp.mkdir(parents=True, exist_ok=True)
        con = duckdb.connect(config={"threads": 2, "memory_limit": limit, "temp_directory": str(tmp),
                                     "preserve_insertion_order": False})
    except OSError as exc:
        raise GripError(f"cannot create the solve's spill folder {TMP_DIR} ({exc.strerror or exc})", root) from None
    except duckdb.Error as exc:
        _remove_spill(tmp)
        raise GripError(f"{MEMORY_ENV}={limit!r} is not a DuckDB memory limit such as '4GB' or '30%' "
                        f"({str(exc).splitlines()[0]})") from None
    try:
        con.execute(f"CREATE OR REPLACE TEMP VIEW labelings AS {view_sql}")
        yield con
    finally:
        with contextlib.suppress(duckdb.Error):
            con.close()
        _remove_spill(tmp)


def _remove_spill(tmp) -> None:
    """Remove a search's spill folder, and .tmp-duckdb once no other search uses it."""
    shutil.rmtree(tmp, ignore_errors=True)
    with contextlib.suppress(OSError):
        tmp.parent.rmdir()


def sql_text(name: str) -> str:
    """The text of ``store/sql/<name>.sql``."""
    return resources.files("gripdesign.store").joinpath("sql", f"{name}.sql").read_text(encoding="utf-8")


def run_sql(con, sql: str, params: dict):
    """Execute each statement of ``sql`` with the ``$name`` parameters it uses."""
    result = None
    for stmt in _statements(sql):
        used = {k: params[k] for k in dict.fromkeys(_PARAM.findall(stmt))}
        result = con.execute(stmt, used)
    return result


def _statements(sql: str) -> list[str]:
    body = "\n".join(line for line in sql.splitlines() if not line.lstrip().startswith("--"))
    return [s.strip() for s in body.split(";\n") if s.strip().rstrip(";").strip()]


def grid_params(tol, cell: float = CELL_EPS) -> dict:
    """SQL parameters of the solution condition and of its grid (tolerances ``tol``).

    Cells are ``cell`` eps wide (d: in ln d); theta has N equal circular cells of
    at least that width, or is not gridded when N would not exceed the cells one
    hull can probe (so that those never wrap onto each other).
    """
    two_pi = 2.0 * math.pi
    eps_ln = math.log1p(tol.eps_d)
    nt = int(math.floor(two_pi / (cell * tol.eps_theta)))
    nt_min = math.ceil(4.0 / cell) + 3  # more than the cells one hull can probe
    return {
        "pi": math.pi, "tp": two_pi, "eps_d": tol.eps_d,
        "tg": 2.0 * tol.eps_gamma, "tf": 2.0 * tol.eps_phi, "tt": 2.0 * tol.eps_theta,
        "rd": (1.0 + tol.eps_d) ** 2, "lnr": 2.0 * eps_ln,
        "wg": cell * tol.eps_gamma, "wd": cell * eps_ln,
        "nt": nt if nt >= nt_min else 0, "wt": two_pi / nt if nt >= nt_min else two_pi,
        "dl": CELL_MARGIN,
    }


@dataclass(frozen=True)
class LabelRow:
    """One part's labeling in a witness: contact ids in labeling (finger) order."""

    part_id: int
    grasp_id: int
    perm: int
    contacts: tuple[int, int, int]
    q: float
    features: np.ndarray  # (9,) rad / mm, theta in (-pi, pi]


@dataclass(frozen=True)
class SearchWitness:
    """A taking-part pivot grasp and its witness solution."""

    pivot_grasp: int
    score: float  # worst-part stored Q of the witness
    rows: dict[int, LabelRow]  # part_id -> chosen labeling
    lo: np.ndarray  # (9,) final hull (theta: arc start)
    hi: np.ndarray  # (9,) (theta: arc end)

    @property
    def configuration(self) -> np.ndarray:
        """Centre ``(9,)`` of the intersection of the tolerance boxes."""
        from gripdesign.engine.match import hull_centre

        return hull_centre(self.lo[None], self.hi[None])[0]


@dataclass
class SearchStats:
    labels: dict = field(default_factory=dict)  # part_id -> admissible labelings
    reduced: dict = field(default_factory=dict)  # part_id -> after the pairwise reduction
    rounds: list = field(default_factory=list)  # (cap, pivots tried, taking, undecided after)
    max_states: int = 0  # largest stored state table (rows)
    max_candidates: int = 0  # largest number of grown states one step produced
    seconds: float = 0.0


@dataclass(frozen=True)
class SearchResult:
    part_ids: tuple[int, ...]  # the solved parts, search order (pivot first)
    pivot: int
    witnesses: list[SearchWitness]  # sorted by pivot grasp id
    stats: SearchStats


def choose_pivot(parts: list[dict]) -> int:
    """part_id of the part with the fewest grasps, ties lowest part_id (docs/design.md §7)."""
    return min(parts, key=lambda p: (int(p["n_grasps"]), int(p["part_id"])))["part_id"]


def search_common(con, parts: list[dict], tol, progress=None, rounds=ROUNDS) -> SearchResult:
    """Every pivot grasp taking part in a solution over ``parts``, with its witness.

    ``con`` a DuckDB connection with view/table ``labelings``; ``parts`` rows with
    ``part_id`` and ``n_grasps``; ``tol`` the tolerances (eps_d relative,
    angles rad). ``progress(step: str, done: int, total: int)`` is called as
    steps finish. Leaves its ``sv_*`` temp tables dropped.
    """
    t0 = time.perf_counter()
    pivot = choose_pivot(parts)
    order = [pivot] + sorted(int(p["part_id"]) for p in parts if p["part_id"] != pivot)
    prm = grid_params(tol)
    stats = SearchStats()
    tick = progress or (lambda *a: None)
    saved = con.execute("SELECT current_setting('disabled_optimizers')").fetchone()[0]
    try:
        # build every hash table on the labelings (the join's right side), never on the probe
        # expansion: DuckDB's estimate of the unnested probe side is far too low
        con.execute(f"SET disabled_optimizers = '{_with_opt(con, saved, 'build_side_probe_side')}'")
        run_sql(con, sql_text("solve_macros"), prm)
        run_sql(con, sql_text("solve_labels"), {**prm, "part_ids": order})
        run_sql(con, sql_text("solve_thin").replace("{thin}", "sv_thin"), {"per_cell": REDUCE_PER_CELL})
        stats.labels = _label_counts(con, order)
        chain = [0] + _reduce(con, order, prm, tick)
        stats.reduced = _label_counts(con, order)
        _search_rounds(con, chain, prm, rounds, stats, tick, tol)
        witnesses = _read_witnesses(con, order)
    finally:
        con.execute(f"SET disabled_optimizers = '{saved}'")
        for t in ("sv_lab", "sv_thin", "sv_thin_r", "sv_found", "sv_fit", "sv_unproven", "sv_miss", "sv_state",
                  "sv_next", "sv_agg", "sv_keep", "sv_todo", "sv_trunc", "sv_wit", "sv_pairs"):
            con.execute(f"DROP TABLE IF EXISTS {t}")
    stats.seconds = time.perf_counter() - t0
    return SearchResult(tuple(order), pivot, witnesses, stats)


def _with_opt(con, current: str, name: str) -> str:
    """``current`` disabled optimizers plus ``name`` (when this DuckDB has it)."""
    names = [n.strip() for n in (current or "").split(",") if n.strip()]
    known = {r[0] for r in con.execute("SELECT name FROM duckdb_optimizers()").fetchall()}
    return ",".join(names + ([name] if name in known and name not in names else []))


def _label_counts(con, order) -> dict:
    rows = dict(con.execute("SELECT pidx, count(*) FROM sv_lab GROUP BY pidx").fetchall())
    return {pid: int(rows.get(i, 0)) for i, pid in enumerate(order)}


def _join_sql(states: str, select: str, lab: str = "pidx = $pidx", source: str = "sv_lab", few: bool = False) -> str:
    """solve_join.sql over ``states``; few: build the hash table on the states' probe rows rather than
    on the labelings (DuckDB builds on the right side here: build_side_probe_side is off)."""
    labelings = "(SELECT * FROM {source} WHERE {lab}) x"
    pair = f"{labelings} JOIN probe s" if few else f"probe s JOIN {labelings}"
    return (sql_text("solve_join").replace("{pair}", pair).replace("{states}", states).replace("{select}", select)
            .replace("{source}", source).replace("{lab}", lab))


def _forward_check(con, rest: list[int], prm) -> None:
    """Drop the states that some part of ``rest`` (still to be joined) cannot extend (solve_alive.sql)."""
    if not rest or con.execute("SELECT count(*) FROM sv_state").fetchone()[0] == 0:
        return
    parts = "list_contains($rest::INTEGER[], pidx)"
    thin = _join_sql("sv_state", "DISTINCT sid, pidx", parts, source="sv_thin")
    fit, unproven, miss, more, keep, drop = _statements(sql_text("solve_alive").replace("{alive_thin}", thin))
    p = {**prm, "rest": rest, "nrest": len(rest)}
    for stmt in (fit, unproven):
        run_sql(con, stmt, p)
    n = con.execute("SELECT count(*) FROM sv_unproven").fetchone()[0]
    if n:  # else no second pass (its hash table costs even with nothing to probe)
        run_sql(con, miss, p)
        states = "(SELECT * FROM sv_state WHERE sid IN (SELECT sid FROM sv_unproven))"
        rest_sql = _join_sql(states, "DISTINCT sid, pidx", "pidx IN (SELECT pidx FROM sv_miss)", few=n <= FEW_STATES)
        run_sql(con, more.replace("{alive_rest}", rest_sql), p)
    for stmt in (keep, drop):
        run_sql(con, stmt, p)


def _reduce(con, order, prm, tick) -> list[int]:
    """Pairwise reduction of the pivot's labelings against every other part (solve_reduce.sql).

    Returns the other parts in search order: ascending count of pivot labelings with a
    partner in them (the most selective first), ties by position.
    """
    others = list(range(1, len(order)))
    join = sql_text("solve_reduce_join")
    first = join.replace("{probe}", "sv_lab WHERE pidx = 0").replace("{build}", "sv_thin WHERE pidx > 0")
    rest = (join.replace("{probe}", "sv_lab WHERE pidx = 0 AND lid NOT IN "
                                    "(SELECT pg FROM sv_found WHERE pidx = $pidx)")
            .replace("{build}", "sv_lab WHERE pidx = $pidx"))
    make, more, drop = _statements(sql_text("solve_reduce").replace("{semi_thin}", first).replace("{semi_rest}", rest))
    run_sql(con, make, prm)
    tick("reduce", 0, len(others))
    missing = "SELECT count(*) FROM sv_lab WHERE pidx = 0 AND lid NOT IN (SELECT pg FROM sv_found WHERE pidx = ?)"
    for n, dst in enumerate(others):
        if con.execute(missing, [dst]).fetchone()[0]:
            run_sql(con, more, {**prm, "pidx": dst})
        tick("reduce", n + 1, len(others))
    left = dict(con.execute("SELECT pidx, count(*) FROM sv_found GROUP BY pidx").fetchall())
    run_sql(con, drop, {"nother": len(others)})
    return sorted(others, key=lambda j: (left.get(j, 0), j))


def _search_rounds(con, chain, prm, rounds, stats, tick, tol):
    """Drive the capped rounds until every pivot grasp is decided (see module docstring)."""
    con.execute("CREATE OR REPLACE TEMP TABLE sv_todo AS SELECT DISTINCT grasp_id AS pg FROM sv_lab WHERE pidx = 0")
    run_sql(con, sql_text("solve_tables"), prm)
    grown_state = sql_text("solve_grown").split("\n", 1)[1]
    for r, cap in enumerate(rounds):
        n_todo = con.execute("SELECT count(*) FROM sv_todo").fetchone()[0]
        if n_todo == 0:
            break
        run_sql(con, sql_text("solve_tables"), prm)
        run_sql(con, sql_text("solve_seed"), prm)
        if cap is None or r == len(rounds) - 1:  # the exhaustive round
            taking = _exact_round(con, chain, prm, tol, tick)
            stats.rounds.append((None, int(n_todo), taking, 0))
            break
        thin = isinstance(cap, tuple) and cap[0] == THIN
        if thin:
            run_sql(con, sql_text("solve_thin").replace("{thin}", "sv_thin_r"), {"per_cell": int(cap[1])})
        source, k = ("sv_thin_r", 1) if thin else ("sv_lab", cap)
        grown = _join_sql("sv_state", "pg, sid, least(score, q) AS score, lid", source=source)
        topk = sql_text("solve_topk").replace("{grown}", grown).replace("{grown_state}", grown_state)
        for j, pidx in enumerate(chain[1:], start=1):
            last = j == len(chain) - 1
            run_sql(con, topk, {**prm, "pidx": pidx, "k": 1 if last else k})
            total = con.execute("SELECT coalesce(sum(n), 0) FROM sv_agg").fetchone()[0]
            stats.max_candidates = max(stats.max_candidates, int(total))
            if last:
                run_sql(con, sql_text("solve_witness"), prm)
            else:
                con.execute("INSERT INTO sv_trunc SELECT pg FROM sv_agg WHERE n > ?", [k])
                run_sql(con, sql_text("solve_unnest"), prm)
                if not thin:  # the thinned round decides nothing negatively: nothing to gain
                    _forward_check(con, chain[j + 1:], prm)
            n_states = con.execute("SELECT count(*) FROM sv_state").fetchone()[0]
            stats.max_states = max(stats.max_states, int(n_states))
            tick("greedy" if thin else f"round {r + 1}", j, len(chain) - 1)
        pool = "sv_todo" if thin else "sv_trunc"  # thinned: every pivot grasp without a witness stays
        con.execute("CREATE OR REPLACE TEMP TABLE sv_left AS "
                    f"SELECT DISTINCT pg FROM {pool} WHERE pg NOT IN (SELECT pg FROM sv_wit)")
        con.execute("DROP TABLE sv_todo")
        con.execute("ALTER TABLE sv_left RENAME TO sv_todo")
        taking = con.execute("SELECT count(*) FROM sv_wit").fetchone()[0]
        undecided = con.execute("SELECT count(*) FROM sv_todo").fetchone()[0]
        stats.rounds.append((cap, int(n_todo), int(taking), int(undecided)))


_FEATS = "g1, g2, d, p1, p2, p3, t1, t2, t3"


def _exact_round(con, chain, prm, tol, tick) -> int:
    """The exhaustive round: for each still undecided pivot grasp (its labelings are the
    seeded sv_state), the best solution by depth-first search with forward checking,
    most constrained part first (engine.match.hull_add: the SQL's decisions), branch and
    bound on the worst-part stored Q. Inserts the witnesses into sv_wit; returns how many
    pivot grasps take part. Each pivot labeling's candidates (the labelings of every other
    part within the solution condition of it) come from one join.
    """
    pairs = _join_sql("sv_state", "pg, path[1] AS plid, lid, pidx", "pidx > 0")
    run_sql(con, f"CREATE OR REPLACE TEMP TABLE sv_pairs AS SELECT DISTINCT * FROM ({pairs})", prm)
    lab = con.execute(f"SELECT lid, pidx, q, {_FEATS} FROM sv_lab WHERE lid IN (SELECT lid FROM sv_pairs) OR lid IN "
                      "(SELECT path[1] FROM sv_state) ORDER BY lid").fetchnumpy()
    lids = np.asarray(lab["lid"], np.int64)
    feats = np.stack([np.asarray(lab[c], np.float64) for c in _FEATS.split(", ")], axis=1)
    q, pidx = np.asarray(lab["q"], np.float64), np.asarray(lab["pidx"], np.int64)
    pos = {int(p): k for k, p in enumerate(chain)}  # part -> place in the search order
    seeds = con.execute("SELECT pg, path[1] FROM sv_state ORDER BY pg, path").fetchall()
    cand = con.execute("SELECT plid, lid FROM sv_pairs ORDER BY plid, lid").fetchnumpy()
    c_p, c_l = np.asarray(cand["plid"], np.int64), np.asarray(cand["lid"], np.int64)
    best: dict[int, tuple] = {}
    for n, (pg, plid) in enumerate(seeds):
        rows = np.searchsorted(lids, c_l[np.searchsorted(c_p, plid, "left"):np.searchsorted(c_p, plid, "right")])
        part = np.array([pos[int(x)] for x in pidx[rows]], np.int64)
        order = np.lexsort((lids[rows], -q[rows], part))  # per part: descending Q, then lid
        i0 = int(np.searchsorted(lids, plid))
        got = _dfs_best(feats[i0], float(q[i0]), feats[rows[order]], q[rows[order]], part[order], len(chain) - 1,
                        tol, best[pg][0] if pg in best else None)
        if got is not None and (pg not in best or got[0] > best[pg][0]):
            best[pg] = (got[0], plid, [int(lids[rows[order][i]]) for i in got[1]], i0, rows[order][got[1]])
        tick("exhaustive", n + 1, len(seeds))
    for pg, (score, plid, path, i0, chosen) in sorted(best.items()):
        lo = hi = feats[i0][None]
        for k in range(len(chosen)):
            lo, hi, _ = _hull_add(lo, hi, feats[chosen[k]][None], tol)
        hull = [float(v) for k in range(9) for v in (lo[0, k], hi[0, k])]
        con.execute(f"INSERT INTO sv_wit VALUES (?, ?, ?::BIGINT[], {', '.join('?' * 18)})",
                    [int(pg), float(score), [int(plid)] + path] + hull)
    con.execute("DROP TABLE IF EXISTS sv_pairs")
    return len(best)


def _hull_add(lo, hi, x, tol):
    from gripdesign.engine.match import hull_add

    return hull_add(lo, hi, x, tol)


def _dfs_best(f0, q0, feats, q, part, m, tol, floor):
    """Best (score, candidate indices in part order 1..m) of the solutions through the pivot
    labeling ``f0 (9,)`` of stored Q ``q0``, or None (none, or none scoring above ``floor``).

    ``feats (n, 9)``, ``q (n,)``, ``part (n,)`` in 1..m: the candidates, sorted by part, then
    descending Q. Every candidate already fits the pivot labeling.
    """
    best = [floor, None]

    def visit(lo, hi, score, idx, chosen):
        if len(chosen) == m:
            best[0], best[1] = score, [chosen[k] for k in range(1, m + 1)]
            return
        left = [k for k in range(1, m + 1) if k not in chosen]
        pk = part[idx]
        counts = np.bincount(pk, minlength=m + 1)
        if any(counts[k] == 0 for k in left):
            return
        qmax = np.full(m + 1, -np.inf)
        np.maximum.at(qmax, pk, q[idx])
        if best[0] is not None and min(score, min(qmax[k] for k in left)) <= best[0]:
            return
        nxt = min(left, key=lambda k: (counts[k], k))
        mine, others = idx[pk == nxt], idx[pk != nxt]
        for i in mine:
            s = min(score, float(q[i]))
            if best[0] is not None and s <= best[0]:
                break
            lo2, hi2, _ = _hull_add(lo, hi, feats[i][None], tol)
            _, _, ok = _hull_add(np.repeat(lo2, len(others), 0), np.repeat(hi2, len(others), 0), feats[others], tol)
            chosen[nxt] = int(i)
            visit(lo2, hi2, s, others[ok], chosen)
            del chosen[nxt]

    visit(f0[None], f0[None], q0, np.arange(len(q)), {})
    return None if best[1] is None else (best[0], best[1])


def _read_witnesses(con, order) -> list[SearchWitness]:
    rows = con.execute(sql_text("solve_results")).fetchall()
    out: list[SearchWitness] = []
    i = 0
    while i < len(rows):
        pg = rows[i][0]
        group = []
        while i < len(rows) and rows[i][0] == pg:
            group.append(rows[i])
            i += 1
        first = group[0]
        hull = np.array(first[19:], dtype=np.float64).reshape(9, 2)
        labels = {int(r[3]): LabelRow(int(r[3]), int(r[4]), int(r[5]), (int(r[6]), int(r[7]), int(r[8])),
                                      float(r[9]), np.array(r[10:19], dtype=np.float64)) for r in group}
        out.append(SearchWitness(int(pg), float(first[1]), labels, hull[:, 0].copy(), hull[:, 1].copy()))
    return out


# ============================================================================ the solve
