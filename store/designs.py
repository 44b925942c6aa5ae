"""The designs of the last solve: tables solves, designs, design_parts; DesignRecord.

Written by workflows/solve.py in one transaction that replaces the previous solve;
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
- ``design_buildable``: one row per (checked design, allowed template): the
  buildability verdict (engine.buildable.judge, docs/gripper.md): the size that
  builds it or whose failure is reported, passed, the failing checks, the
  closing margin (deg) and the chosen set forces of a pneumatic template (N).
  ``designs.buildable`` is true when some template builds the design, false when
  none does, NULL when solve did not check it (only the first few complete
  designs are checked; export checks any design).
Design ids rank the checked designs some template builds first (docs/gripper.md).
- ``simulations``: one row per (design, template, part) simulated (workflows/simulate.py,
  docs/simulate.md): whether the part holds, its worst slip (mm, deg) and least contact
  force ratio over the phases, the phase where it failed and why, its mass and shake.
- ``simulation_phases``: one row per (design, template, part, phase) of those.
The simulation rows belong to the solve whose designs they simulated (``solve_id``); a new
solve clears them, and simulating a design again with a template replaces its rows.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gripdesign.engine.errors import GripError
from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.store.statements import run_statement, statement, transaction


SOLVE_COLUMNS = (
    ("solve_id", "BIGINT"), ("created_at", "VARCHAR"), ("part_ids", "BIGINT[]"), ("parts", "VARCHAR[]"),
    ("pivot_part_id", "BIGINT"), ("eps_d", "DOUBLE"), ("eps_gamma", "DOUBLE"), ("eps_phi", "DOUBLE"),
    ("eps_theta", "DOUBLE"), ("n_taking", "BIGINT"), ("n_designs", "BIGINT"), ("n_complete", "BIGINT"),
    ("cover", "BIGINT[]"), ("cover_exact", "BOOLEAN"), ("cover_lower_bound", "BIGINT"),
    ("cover_ratio_bound", "DOUBLE"), ("subsets_searched", "BIGINT"), ("max_states", "BIGINT"),
    ("max_candidates", "BIGINT"), ("seconds", "DOUBLE"), ("templates", "VARCHAR[]"), ("buildable_checked", "BIGINT"),
    ("buildable_seconds", "DOUBLE"), ("search_rule", "VARCHAR"),
)
DESIGN_COLUMNS = (
    ("design_id", "BIGINT"), ("complete", "BOOLEAN"), ("n_covered", "BIGINT"), ("worst_q", "DOUBLE"),
    ("stored_q", "DOUBLE"), ("pivot_part_id", "BIGINT"), ("pivot_grasp_id", "BIGINT"),
    ("n_pivot_grasps", "BIGINT"), ("witnesses_tried", "BIGINT"), ("searched", "BIGINT[]"),
) + tuple((f, "DOUBLE") for f in FEATURE_NAMES) + (("buildable", "BOOLEAN"),)
_XYZ = tuple(f"{a}{k}" for k in (1, 2, 3) for a in ("x", "y", "z"))
_NXYZ = tuple(f"n{a}" for a in _XYZ)
PART_COLUMNS = (
    ("design_id", "BIGINT"), ("part_id", "BIGINT"), ("part", "VARCHAR"), ("grasp_id", "BIGINT"),
    ("perm", "INTEGER"), ("c1", "INTEGER"), ("c2", "INTEGER"), ("c3", "INTEGER"), ("q", "DOUBLE"),
    ("verified_q", "DOUBLE"), ("q_part", "DOUBLE"), ("covered", "BOOLEAN"), ("fit_rms", "DOUBLE"),
) + tuple((c, "DOUBLE") for c in _XYZ + _NXYZ)
BUILDABLE_COLUMNS = (
    ("design_id", "BIGINT"), ("template", "VARCHAR"), ("template_rank", "INTEGER"), ("size", "VARCHAR"),
    ("passed", "BOOLEAN"), ("failed", "VARCHAR[]"), ("reasons", "VARCHAR[]"), ("margin_deg", "DOUBLE"),
    ("forces_n", "DOUBLE[]"), ("sizes_tried", "VARCHAR[]"),
)
TABLES = {"solves": SOLVE_COLUMNS, "designs": DESIGN_COLUMNS, "design_parts": PART_COLUMNS,
          "design_buildable": BUILDABLE_COLUMNS}
_REQUIRED = ("solves", "designs", "design_parts")  # what a project solved before buildability has
SIM_COLUMNS = (
    ("solve_id", "BIGINT"), ("design_id", "BIGINT"), ("template", "VARCHAR"), ("actuator", "VARCHAR"),
    ("part_id", "BIGINT"), ("part", "VARCHAR"), ("holds", "BOOLEAN"), ("held", "BOOLEAN"), ("slip_mm", "DOUBLE"),
    ("slip_deg", "DOUBLE"), ("min_force_ratio", "DOUBLE"), ("failed_phase", "VARCHAR"), ("reason", "VARCHAR"),
    ("mass_kg", "DOUBLE"), ("mass_from", "VARCHAR"), ("shake_accel", "DOUBLE"), ("set_forces_n", "DOUBLE[]"),
    ("force_imbalance_n", "DOUBLE"), ("steps", "BIGINT"), ("seconds", "DOUBLE"), ("image", "VARCHAR"),
    ("folder", "VARCHAR"), ("created_at", "VARCHAR"),
)
SIM_PHASE_COLUMNS = (
    ("solve_id", "BIGINT"), ("design_id", "BIGINT"), ("template", "VARCHAR"), ("part_id", "BIGINT"),
    ("part", "VARCHAR"), ("phase_index", "INTEGER"), ("phase", "VARCHAR"), ("held", "BOOLEAN"), ("slip_mm", "DOUBLE"),
    ("slip_deg", "DOUBLE"), ("min_force_ratio", "DOUBLE"), ("simulated", "BOOLEAN"),
)
SIM_TABLES = {"simulations": SIM_COLUMNS, "simulation_phases": SIM_PHASE_COLUMNS}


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
    """Create the tables when missing and add the columns a project solved by an older
    gripdesign lacks (idempotent)."""
    for name, cols in {**TABLES, **SIM_TABLES}.items():
        run_statement(con, "create_table", table=name, columns=", ".join(f"{c} {t}" for c, t in cols))
        for c, t in cols:
            run_statement(con, "add_column", table=name, column=c, type=t)


def _tables(con) -> set:
    return {r[0] for r in run_statement(con, "main_tables").fetchall()}


def has_tables(con) -> bool:
    return set(_REQUIRED) <= _tables(con)


def write_solve(con, solve: dict, designs: list[dict], parts: list[dict], buildable: list[dict] = (),
                hook=None) -> int:
    """Replace the stored solve by this one, in ONE transaction; returns its solve_id.

    ``solve``, ``designs``, ``parts``, ``buildable``: rows keyed by the column names above
    (``solve_id`` is assigned here; missing columns are NULL). ``hook("store")``, a test-only
    pause point, runs just before COMMIT.
    """
    with transaction(con):
        ensure_tables(con)
        prev = run_statement(con, "last_solve_id").fetchone()[0]
        solve_id = 1 if prev is None else int(prev) + 1
        for name in (*TABLES, *SIM_TABLES):
            run_statement(con, "clear_table", table=name)
        _insert(con, "solves", SOLVE_COLUMNS, [dict(solve, solve_id=solve_id)])
        _insert(con, "designs", DESIGN_COLUMNS, designs)
        _insert(con, "design_parts", PART_COLUMNS, parts)
        _insert(con, "design_buildable", BUILDABLE_COLUMNS, list(buildable))
        if hook:
            hook("store")
    return solve_id


def write_simulation(con, solve_id: int, design_id: int, template: str, parts: list[dict],
                     phases: list[dict]) -> None:
    """Replace the simulation rows of (design_id, template) by these, in ONE transaction.

    GripError when the stored solve is no longer ``solve_id`` (solved again meanwhile)."""
    with transaction(con):
        ensure_tables(con)
        now = run_statement(con, "last_solve_id").fetchone()[0]
        if now is None or int(now) != int(solve_id):
            raise GripError("the project was solved again while simulating: its design ids changed; "
                            "simulate again")
        for name in SIM_TABLES:
            run_statement(con, "delete_simulation", [int(design_id), template], table=name)
        _insert(con, "simulations", SIM_COLUMNS, parts)
        _insert(con, "simulation_phases", SIM_PHASE_COLUMNS, phases)


def simulations(con) -> dict[int, list[dict]]:
    """{design_id: [simulation summaries, one per template simulated, oldest first]} of the
    stored solve: each {template, actuator, holds, parts: [per-part rows]}."""
    if not set(SIM_TABLES) <= _tables(con):
        return {}
    out: dict[int, dict] = {}
    for r in _rows(con, "select_simulations"):
        key = (int(r["design_id"]), r["template"])
        entry = out.setdefault(key, {"template": r["template"], "actuator": r["actuator"], "holds": True,
                                     "created_at": r["created_at"], "parts": []})
        entry["holds"] = entry["holds"] and bool(r["holds"])
        entry["parts"].append({k: r[k] for k in ("part", "holds", "held", "slip_mm", "slip_deg", "min_force_ratio",
                                                  "failed_phase", "reason", "mass_kg", "image")})
    by_design: dict[int, list[dict]] = {}
    for (design_id, _), entry in out.items():
        by_design.setdefault(design_id, []).append(entry)
    return by_design


_ARROW = {"BIGINT": "int64", "INTEGER": "int32", "DOUBLE": "float64", "BOOLEAN": "bool_", "VARCHAR": "string"}


def _arrow_type(duck: str):
    """The arrow type of a column's DuckDB type (``T`` or ``T[]``)."""
    import pyarrow as pa

    if duck.endswith("[]"):
        return pa.list_(_arrow_type(duck[:-2]))
    return getattr(pa, _ARROW[duck])()


def _insert(con, table: str, cols, rows: list[dict]) -> None:
    """Insert ``rows`` (dicts by column name; missing columns NULL) into ``table``: in one statement
    through an arrow table typed as the columns are (DuckDB's executemany goes row by row), or, where
    a value is not of its column's arrow type (an int or float flag for a BOOLEAN), row by row with
    DuckDB's own casts, as before."""
    if not rows:
        return
    import pyarrow as pa

    names = [c for c, _ in cols]
    values = {c: [_plain(r.get(c)) for r in rows] for c in names}
    try:
        data = pa.table({c: pa.array(values[c], type=_arrow_type(t)) for c, t in cols})
    except (pa.ArrowInvalid, pa.ArrowTypeError):
        con.executemany(statement("insert_row", table=table, columns=", ".join(names),
                                  marks=", ".join("?" for _ in names)), [list(v) for v in zip(*values.values())])
        return
    con.register("_insert_rows", data)
    try:
        run_statement(con, "insert_rows", table=table, columns=", ".join(names), source="_insert_rows")
    finally:
        con.unregister("_insert_rows")


def _plain(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def _rows(con, name: str, params=()) -> list[dict]:
    """The rows of statement ``name`` as dicts keyed by column name."""
    cur = run_statement(con, name, list(params))
    names = [d[0] for d in cur.description]
    return [dict(zip(names, r)) for r in cur.fetchall()]


def last_solve(con) -> dict | None:
    """The stored solve's row, or None when the project was never solved."""
    if not has_tables(con):
        return None
    rows = _rows(con, "select_solves")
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
                        features={f: float(d[f]) for f in FEATURE_NAMES}, parts=parts)


def load_design(project, design_id: int) -> DesignRecord:
    """Design ``design_id`` of the last solve (GripError when there is none such)."""
    con = project.con
    if last_solve(con) is None:
        raise GripError("no designs yet: run `gripdesign solve` first", project.path)
    found = _rows(con, "select_design", [int(design_id)])
    if not found:
        n = run_statement(con, "count_designs").fetchone()[0]
        raise GripError(f"no design {design_id} in the last solve (it has designs 1..{n})" if n else
                        f"no design {design_id}: the last solve found none", project.path)
    parts = _rows(con, "select_design_parts", [int(design_id)])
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
    designs = _rows(con, "select_designs")
    by_id: dict[int, list] = {}
    for r in _rows(con, "select_all_design_parts"):
        by_id.setdefault(int(r["design_id"]), []).append(r)
    verdicts = buildable_verdicts(con)
    cover = [int(i) for i in (solve["cover"] or [])]
    sims = simulations(con)
    designs = [dict(d, simulations=sims.get(int(d["design_id"]), [])) for d in designs]
    full = [d for d in designs if d["complete"]]
    part = [d for d in designs if not d["complete"]]
    if top is not None:
        full = full[:top]
        part = [d for i, d in enumerate(part) if i < top or int(d["design_id"]) in cover]
    templates = list(solve.get("templates") or [])
    return {
        "designs": [_design_json(d, by_id.get(int(d["design_id"]), []), verdicts) for d in full],
        "partial": [_design_json(d, by_id.get(int(d["design_id"]), []), verdicts) for d in part],
        "templates": templates,
        "buildable_counts": {t: sum(1 for v in verdicts.values() for x in v if x["template"] == t and x["passed"])
                             for t in templates},
        "buildable_checked": solve.get("buildable_checked"),
        "best_buildable": best_buildable(con),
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
        "buildable_seconds": solve.get("buildable_seconds"),
        "search_rule": solve.get("search_rule"),
        "stats": {k: solve[k] for k in ("subsets_searched", "max_states", "max_candidates")},
    }


def buildable_verdicts(con) -> dict:
    """{design_id: [verdict dicts, in the project's template order]} of the checked designs."""
    if "design_buildable" not in _tables(con):
        return {}
    out: dict[int, list] = {}
    for r in _rows(con, "select_design_buildable"):
        out.setdefault(int(r["design_id"]), []).append(
            {"template": r["template"], "size": r["size"], "passed": bool(r["passed"]), "failed": list(r["failed"]),
             "margin_deg": r["margin_deg"], "reasons": list(r["reasons"]),
             "forces_n": None if r["forces_n"] is None else list(r["forces_n"]),
             "sizes_tried": list(r["sizes_tried"] or [])})
    return out


def best_buildable(con) -> int | None:
    """The id of the best design some template builds (designs are ranked so), or None."""
    if "design_buildable" not in _tables(con):
        return None
    row = run_statement(con, "best_buildable").fetchone()
    return None if row[0] is None else int(row[0])


def _design_json(d: dict, rows: list[dict], verdicts: dict) -> dict:
    covered = [r for r in rows if r["covered"]]
    checked = int(d["design_id"]) in verdicts
    return {
        "id": int(d["design_id"]),
        "worst_q": d["worst_q"],
        "features": {f: d[f] for f in FEATURE_NAMES},
        "parts": [{"part": r["part"], "grasp_id": int(r["grasp_id"]), "contacts": [int(r["c1"]), int(r["c2"]),
                   int(r["c3"])], "q": r["q"], "verified_q": r["verified_q"]} for r in covered],
        "covers": [r["part"] for r in covered],
        "failed": [{"part": r["part"], "verified_q": r["verified_q"], "q_part": r["q_part"]}
                   for r in rows if not r["covered"]],
        "stored_q": d["stored_q"],
        "buildable": verdicts[int(d["design_id"])] if checked else None,
        "builds_with": [v["template"] for v in verdicts.get(int(d["design_id"]), []) if v["passed"]],
        "simulations": d.get("simulations", []),
    }
