"""The common-design search in DuckDB SQL, and the solve that stores designs.

DESIGN.md, "Matching" / "A solution" / "Every design is then verified". The
cross-part match runs in SQL (store/sql/solve_*.sql); Python prepares the
parameters, drives the steps and reads the results.

Search (exact, bounded):
1. ``sv_lab``: the solved parts' labelings admissible under this solve's eps_d,
   with their home cells on a grid of the six selective dimensions (gamma1,
   gamma2, ln d, theta1..3; cell = 4 eps, theta in N equal circular cells).
2. Pairwise reduction: a pivot labeling without a partner in some other part is
   dropped, then every other part's labelings without a pivot partner.
3. Rounds over the still undecided pivot grasps: states (pivot grasp, running
   hull, path) grow part by part (hash join on the cells a hull can still
   reach + exact residual filter); a round with cap K keeps per pivot grasp the
   K states of highest worst-part stored Q. A pivot grasp with a full chain
   takes part (its best chain is its witness); one that found none and was
   never truncated does not; truncated ones go to the next round with a larger
   cap, the last round being exhaustive (states with equal hulls merged). So
   the taking-part set is exactly the brute force's, while the states kept are
   at most K per pivot grasp in all but the last round.
"""
from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass, field
from importlib import resources

import numpy as np

from gripdesign.engine.errors import GripError

ROUNDS = (1, 16, 256, None)  # state caps per pivot grasp; None = exhaustive
CELL_MARGIN = 1e-9  # cells; widens each probed range so rounding never drops a cell
_PARAM = re.compile(r"\$([A-Za-z_]\w*)")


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


def grid_params(tol) -> dict:
    """SQL parameters of the solution condition and of its grid (tolerances ``tol``)."""
    two_pi = 2.0 * math.pi
    eps_ln = math.log1p(tol.eps_d)
    nt = int(math.floor(two_pi / (4.0 * tol.eps_theta)))
    return {
        "pi": math.pi, "tp": two_pi, "eps_d": tol.eps_d,
        "tg": 2.0 * tol.eps_gamma, "tf": 2.0 * tol.eps_phi, "tt": 2.0 * tol.eps_theta,
        "rd": (1.0 + tol.eps_d) ** 2, "lnr": 2.0 * eps_ln,
        "wg": 4.0 * tol.eps_gamma, "wd": 4.0 * eps_ln,
        "nt": nt if nt >= 3 else 0, "wt": two_pi / nt if nt >= 3 else two_pi,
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
    """part_id of the part with the fewest grasps, ties lowest part_id (DESIGN.md)."""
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
    try:
        run_sql(con, sql_text("solve_macros"), prm)
        run_sql(con, sql_text("solve_labels"), {**prm, "part_ids": order})
        stats.labels = _label_counts(con, order)
        steps = _reduce(con, order, prm, tick)
        stats.reduced = _label_counts(con, order)
        chain = [0] + sorted(steps, key=lambda i: (stats.reduced[order[i]], i))
        _search_rounds(con, chain, prm, rounds, stats, tick)
        witnesses = _read_witnesses(con, order)
    finally:
        for t in ("sv_lab", "sv_state", "sv_agg", "sv_keep", "sv_points", "sv_todo", "sv_trunc", "sv_wit"):
            con.execute(f"DROP TABLE IF EXISTS {t}")
    stats.seconds = time.perf_counter() - t0
    return SearchResult(tuple(order), pivot, witnesses, stats)


def _label_counts(con, order) -> dict:
    rows = dict(con.execute("SELECT pidx, count(*) FROM sv_lab GROUP BY pidx").fetchall())
    return {pid: int(rows.get(i, 0)) for i, pid in enumerate(order)}


def _join_sql(states: str, join: str, select: str) -> str:
    return sql_text("solve_join").replace("{states}", states).replace("{join}", join).replace("{select}", select)


def _reduce(con, order, prm, tick) -> list[int]:
    """Pairwise reduction: pivot against every part, then every part against the pivot."""
    others = list(range(1, len(order)))
    pairs = [(0, j) for j in others] + [(j, 0) for j in others]
    semi = _join_sql("sv_points", "SEMI JOIN", "s.pg")
    for n, (src, dst) in enumerate(pairs):
        run_sql(con, sql_text("solve_points"), {"src": src})
        run_sql(con, sql_text("solve_reduce").replace("{semi}", semi), {**prm, "src": src, "pidx": dst})
        tick("reduce", n + 1, len(pairs))
    return others


def _search_rounds(con, chain, prm, rounds, stats, tick):
    """Drive the capped rounds until every pivot grasp is decided (see module docstring)."""
    con.execute("CREATE OR REPLACE TEMP TABLE sv_todo AS SELECT DISTINCT grasp_id AS pg FROM sv_lab WHERE pidx = 0")
    run_sql(con, sql_text("solve_tables"), prm)
    grown = _join_sql("sv_state", "JOIN", sql_text("solve_grown").split("\n", 1)[1])
    for r, cap in enumerate(rounds):
        n_todo = con.execute("SELECT count(*) FROM sv_todo").fetchone()[0]
        if n_todo == 0:
            break
        exhaustive = cap is None or r == len(rounds) - 1
        run_sql(con, sql_text("solve_tables"), prm)
        run_sql(con, sql_text("solve_seed"), prm)
        for j, pidx in enumerate(chain[1:], start=1):
            last = j == len(chain) - 1
            p = {**prm, "pidx": pidx, "k": 1 if last else (cap or 1)}
            if last or not exhaustive:
                run_sql(con, sql_text("solve_topk").replace("{grown}", grown), p)
                total = con.execute("SELECT coalesce(sum(n), 0) FROM sv_agg").fetchone()[0]
                stats.max_candidates = max(stats.max_candidates, int(total))
                if last:
                    run_sql(con, sql_text("solve_witness"), p)
                else:
                    con.execute("INSERT INTO sv_trunc SELECT pg FROM sv_agg WHERE n > ?", [cap])
                    run_sql(con, sql_text("solve_unnest"), p)
            else:
                run_sql(con, sql_text("solve_dedup").replace("{grown}", grown), p)
            n_states = con.execute("SELECT count(*) FROM sv_state").fetchone()[0]
            stats.max_states = max(stats.max_states, int(n_states))
            tick(f"round {r + 1}", j, len(chain) - 1)
        con.execute("CREATE OR REPLACE TEMP TABLE sv_todo AS "
                    "SELECT DISTINCT pg FROM sv_trunc WHERE pg NOT IN (SELECT pg FROM sv_wit)")
        taking = con.execute("SELECT count(*) FROM sv_wit").fetchone()[0]
        undecided = con.execute("SELECT count(*) FROM sv_todo").fetchone()[0]
        stats.rounds.append((cap, int(n_todo), int(taking), int(undecided)))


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
