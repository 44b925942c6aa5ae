"""The designs of the last solve: tables solves, designs, design_parts; DesignRecord.

Written by store/solve.py in one transaction that replaces the previous solve;
read by ``gripdesign designs``, ``export`` and the FreeCAD plugin. Design ids
are 1, 2, ... in rank order (complete designs first, by worst verified Q, then
worst stored Q, then pivot grasp; partial designs after them), so the same
inputs give the same ids.

Columns (public; users query them with DuckDB):
- ``solves``: one row, the last solve: tolerances, parts, pivot, counts, cover.
- ``designs``: one row per design: rank figures, coverage and the nine
  configuration values (radians, mm).
- ``design_parts``: one row per (design, part searched): matched grasp, its
  contacts in finger order, stored and verified Q, the verified fingertip
  points and outward normals (part frame, mm), and whether it covers the part.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripdesign.engine.errors import GripError

FEATURES = ("gamma1", "gamma2", "d", "phi1", "phi2", "phi3", "theta1", "theta2", "theta3")

SOLVE_COLUMNS = (
    ("solve_id", "BIGINT"), ("created_at", "VARCHAR"), ("part_ids", "BIGINT[]"), ("parts", "VARCHAR[]"),
    ("pivot_part_id", "BIGINT"), ("eps_d", "DOUBLE"), ("eps_gamma", "DOUBLE"), ("eps_phi", "DOUBLE"),
    ("eps_theta", "DOUBLE"), ("n_taking", "BIGINT"), ("n_designs", "BIGINT"), ("n_complete", "BIGINT"),
    ("cover", "BIGINT[]"), ("cover_exact", "BOOLEAN"), ("cover_lower_bound", "BIGINT"),
    ("cover_ratio_bound", "DOUBLE"), ("subsets_searched", "BIGINT"), ("max_states", "BIGINT"),
    ("max_candidates", "BIGINT"), ("seconds", "DOUBLE"),
)
DESIGN_COLUMNS = (
    ("design_id", "BIGINT"), ("complete", "BOOLEAN"), ("n_covered", "BIGINT"), ("worst_q", "DOUBLE"),
    ("stored_q", "DOUBLE"), ("pivot_part_id", "BIGINT"), ("pivot_grasp_id", "BIGINT"),
    ("n_pivot_grasps", "BIGINT"), ("witnesses_tried", "BIGINT"), ("searched", "BIGINT[]"),
) + tuple((f, "DOUBLE") for f in FEATURES)
_XYZ = tuple(f"{a}{k}" for k in (1, 2, 3) for a in ("x", "y", "z"))
_NXYZ = tuple(f"n{a}" for a in _XYZ)
PART_COLUMNS = (
    ("design_id", "BIGINT"), ("part_id", "BIGINT"), ("part", "VARCHAR"), ("grasp_id", "BIGINT"),
    ("perm", "INTEGER"), ("c1", "INTEGER"), ("c2", "INTEGER"), ("c3", "INTEGER"), ("q", "DOUBLE"),
    ("verified_q", "DOUBLE"), ("q_part", "DOUBLE"), ("covered", "BOOLEAN"), ("fit_rms", "DOUBLE"),
) + tuple((c, "DOUBLE") for c in _XYZ + _NXYZ)
TABLES = {"solves": SOLVE_COLUMNS, "designs": DESIGN_COLUMNS, "design_parts": PART_COLUMNS}


@dataclass(frozen=True)
class PartGrasp:
    """One part's grasp in a design; finger k takes contact k (docs/internals.md)."""

    part: str
    part_id: int
    grasp_id: int
    contacts: np.ndarray  # (3,) contact ids in finger order
    points: np.ndarray  # (3, 3) verified fingertip points, part frame, mm
    normals: np.ndarray  # (3, 3) outward unit normals there
    q: float  # stored Q of the matched grasp
    verified_q: float  # Q recomputed at the verified points


@dataclass(frozen=True)
class DesignRecord:
    """A stored design: ``features`` the nine configuration values (rad, mm); ``parts``
    the parts it covers (for a partial design, only those)."""

    id: int
    worst_q: float
    features: dict
    parts: list


def ensure_tables(con) -> None:
    """Create the three tables when missing (idempotent)."""
    for name, cols in TABLES.items():
        con.execute(f"CREATE TABLE IF NOT EXISTS {name} ({', '.join(f'{c} {t}' for c, t in cols)})")


def has_tables(con) -> bool:
    got = {r[0] for r in con.execute("SELECT table_name FROM duckdb_tables() WHERE schema_name = 'main'").fetchall()}
    return set(TABLES) <= got


def write_solve(con, solve: dict, designs: list[dict], parts: list[dict], hook=None) -> int:
    """Replace the stored solve by this one, in ONE transaction; returns its solve_id.

    ``solve``, ``designs``, ``parts``: rows keyed by the column names above
    (``solve_id`` is assigned here). ``hook("store")``, a test-only pause point, runs
    just before COMMIT.
    """
    con.execute("BEGIN TRANSACTION")
    try:
        ensure_tables(con)
        prev = con.execute("SELECT max(solve_id) FROM solves").fetchone()[0]
        solve_id = 1 if prev is None else int(prev) + 1
        for name in TABLES:
            con.execute(f"DELETE FROM {name}")
        _insert(con, "solves", SOLVE_COLUMNS, [dict(solve, solve_id=solve_id)])
        _insert(con, "designs", DESIGN_COLUMNS, designs)
        _insert(con, "design_parts", PART_COLUMNS, parts)
        if hook:
            hook("store")
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")
    return solve_id


def _insert(con, table: str, cols, rows: list[dict]) -> None:
    if not rows:
        return
    names = [c for c, _ in cols]
    marks = ", ".join("?" for _ in names)
    con.executemany(f"INSERT INTO {table} ({', '.join(names)}) VALUES ({marks})",
                    [[_plain(r[c]) for c in names] for r in rows])


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _rows(con, sql: str, params=()) -> list[dict]:
    cur = con.execute(sql, list(params))
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r)) for r in cur.fetchall()]


def last_solve(con) -> dict | None:
    """The stored solve's row, or None when the project was never solved."""
    if not has_tables(con):
        return None
    rows = _rows(con, "SELECT * FROM solves")
    return rows[0] if rows else None


def _part_grasp(r: dict) -> PartGrasp:
    pts = np.array([r[c] for c in _XYZ], dtype=np.float64).reshape(3, 3)
    nrm = np.array([r[c] for c in _NXYZ], dtype=np.float64).reshape(3, 3)
    return PartGrasp(part=r["part"], part_id=int(r["part_id"]), grasp_id=int(r["grasp_id"]),
                     contacts=np.array([r["c1"], r["c2"], r["c3"]], dtype=np.int64), points=pts, normals=nrm,
                     q=float(r["q"]), verified_q=float(r["verified_q"]))


def _record(d: dict, part_rows: list[dict]) -> DesignRecord:
    parts = [_part_grasp(r) for r in part_rows if r["covered"]]
    return DesignRecord(id=int(d["design_id"]), worst_q=float(d["worst_q"]),
                        features={f: float(d[f]) for f in FEATURES}, parts=parts)


def load_design(project, design_id: int) -> DesignRecord:
    """Design ``design_id`` of the last solve (GripError when there is none such)."""
    con = project.con
    if last_solve(con) is None:
        raise GripError("no designs yet: run `gripdesign solve` first", project.path)
    found = _rows(con, "SELECT * FROM designs WHERE design_id = ?", [int(design_id)])
    if not found:
        n = con.execute("SELECT count(*) FROM designs").fetchone()[0]
        raise GripError(f"no design {design_id} in the last solve (it has designs 1..{n})" if n else
                        f"no design {design_id}: the last solve found none", project.path)
    parts = _rows(con, "SELECT * FROM design_parts WHERE design_id = ? ORDER BY part_id", [int(design_id)])
    return _record(found[0], parts)


def summary(con, top: int | None = None) -> dict | None:
    """The last solve as the JSON object of ``solve --json`` / ``designs --json``.

    ``designs``: complete designs ranked best first; ``partial``: the others
    (each with the parts it covers); ``cover``: ids of a smallest set of designs
    covering every part. ``top`` limits both lists (the cover's designs are
    always listed).
    """
    solve = last_solve(con)
    if solve is None:
        return None
    designs = _rows(con, "SELECT * FROM designs ORDER BY design_id")
    by_id: dict[int, list] = {}
    for r in _rows(con, "SELECT * FROM design_parts ORDER BY design_id, part_id"):
        by_id.setdefault(int(r["design_id"]), []).append(r)
    cover = [int(i) for i in (solve["cover"] or [])]
    full = [d for d in designs if d["complete"]]
    part = [d for d in designs if not d["complete"]]
    if top is not None:
        full = full[:top]
        part = [d for i, d in enumerate(part) if i < top or int(d["design_id"]) in cover]
    return {
        "designs": [_design_json(d, by_id.get(int(d["design_id"]), [])) for d in full],
        "partial": [_design_json(d, by_id.get(int(d["design_id"]), [])) for d in part],
        "cover": cover,
        "cover_exact": solve["cover_exact"],
        "cover_lower_bound": solve["cover_lower_bound"],
        "cover_ratio_bound": solve["cover_ratio_bound"],
        "complete": bool(solve["n_complete"]),
        "parts": list(solve["parts"]),
        "pivot_part_id": solve["pivot_part_id"],
        "tolerances": {k: solve[k] for k in ("eps_d", "eps_gamma", "eps_phi", "eps_theta")},
        "n_designs": solve["n_designs"],
        "n_taking": solve["n_taking"],
        "seconds": solve["seconds"],
        "stats": {k: solve[k] for k in ("subsets_searched", "max_states", "max_candidates")},
    }


def _design_json(d: dict, rows: list[dict]) -> dict:
    covered = [r for r in rows if r["covered"]]
    return {
        "id": int(d["design_id"]),
        "worst_q": d["worst_q"],
        "features": {f: d[f] for f in FEATURES},
        "parts": [{"part": r["part"], "grasp_id": int(r["grasp_id"]), "contacts": [int(r["c1"]), int(r["c2"]),
                   int(r["c3"])], "q": r["q"], "verified_q": r["verified_q"]} for r in covered],
        "covers": [r["part"] for r in covered],
        "failed": [{"part": r["part"], "verified_q": r["verified_q"], "q_part": r["q_part"]}
                   for r in rows if not r["covered"]],
        "stored_q": d["stored_q"],
    }
