"""Buildability in the project: which allowed templates build a design, for solve and export.

Both ``gripdesign solve`` and ``gripdesign export`` judge a design with
``judge_templates``, which calls engine.buildable.judge for each template the
project allows (store.templates.project_templates, in its order of preference)
on that template's sizes (store.templates.template_series), with the same meshes,
friction and part loads: a design solve calls buildable with a template exports
with it (docs/gripper.md).

Solve checks only designs that verified on every part (complete designs), in the order of
worst verified Q, until gripper.buildable_wanted of them are buildable or gripper.check_top
have been checked (gripdesign.toml; 3 and 8 by default); it then ranks the checked designs
that some template builds first (``rank_buildable``), the others after them, each group by
worst verified Q, and stores the verdicts (store.designs). The search itself
reads only the labelings some allowed template can build (store/rules.py ``search_view``, the rules
of docs/gripper.md "Search rules").
"""
from __future__ import annotations

import time

import numpy as np

from gripdesign.engine.buildable import Judgement, judge
from gripdesign.engine.gripper import DesignInputs
from gripdesign.store.rules import search_rule


def part_loads(settings, rows: list[dict]) -> dict:
    """{part name: N} each part's load for the force balance: mass x (gravity + accel) for a
    part added with --mass, else 0 (its mass is unknown)."""
    g = settings.grasp.gravity
    out = {}
    for r in rows:
        mass = r.get("mass")
        out[r["name"]] = 0.0 if mass is None else float(mass) * (g + float(r.get("accel") or 0.0))
    return out


def judge_templates(design, meshes: dict, settings, loads: dict, origin=None, templates: list[str] | None = None,
                    size: str | None = None, first_pass: bool = False, report: bool = True,
                    shared: dict | None = None) -> list[Judgement]:
    """The judgements of the project's templates (or `templates`) on one design, in order.

    size: try only this size of each template (export --size); first_pass: stop at the first
    template that builds the design (export without --template); report=False: solve's
    verdict-only checks (engine.buildable.judge); shared: kept across the designs of one solve
    (the parts' hulls, triangles and solids: engine.gripper.DesignInputs)."""
    from gripdesign.store.templates import project_templates

    names = templates or project_templates(settings, origin)
    cache = {} if shared is None else shared
    inputs = DesignInputs.of(design, meshes, loads, shared)
    out = []
    for name in names:
        series = _series(cache, settings, name, size, origin)
        out.append(judge(design, meshes, series, settings.grasp.mu, inputs=inputs, report=report))
        if first_pass and out[-1].verdict.passed:
            break
    return out


def _series(cache: dict, settings, name: str, size: str | None, origin=None) -> list:
    """store.templates.template_series(settings, name, size, origin), kept in cache (the same
    for every design of a solve)."""
    from gripdesign.store.templates import template_series

    key = ("template series", name, size)
    if key not in cache:
        cache[key] = template_series(settings, name, size, origin)
    return cache[key]


def refusal(design_id: int, judgements: list[Judgement], best: int | None) -> str:
    """The one-line refusal of an export no allowed template can build: per template its
    failing checks, and the best design that some template builds."""
    parts = [f"{j.verdict.label}: {'; '.join(j.verdict.reasons)}" for j in judgements]
    hint = (f"the best buildable design is {best} (`gripdesign export {best}`)" if best is not None else
            "no checked design of the last solve is buildable (see docs/gripper.md for templates and sizes)")
    return f"design {design_id}: no allowed template builds it: {' | '.join(parts)}; {hint} (--force writes it anyway)"


def record_of(design, names: dict, design_id: int):
    """The DesignRecord of a verified solve Design (exactly what export loads from the store)."""
    from gripdesign.engine.features import FEATURE_NAMES as FEATURES
    from gripdesign.store.designs import DesignRecord, PartGrasp

    parts = []
    for pid in design.searched:
        r = design.results[pid]
        if not r.covered:
            continue
        parts.append(PartGrasp(part=names[pid], part_id=int(pid), grasp_id=int(r.row.grasp_id),
                               contacts=np.array(r.row.contacts, dtype=np.int64),
                               points=np.array(r.points, dtype=np.float64), normals=np.array(r.normals, dtype=np.float64),
                               q=float(r.row.q), verified_q=float(r.verified_q)))
    conf = design.chosen.configuration
    return DesignRecord(id=design_id, worst_q=float(design.worst_q),
                        features={f: float(conf[k]) for k, f in enumerate(FEATURES)}, parts=parts)


def judge_record(record, meshes: dict, settings, loads: dict, origin=None, shared: dict | None = None) -> list[dict]:
    """solve's verdict dicts (template order) of one DesignRecord; meshes: {part name: PartMesh}
    (at least the record's parts); shared: kept across the designs of one solve."""
    by_name = {pg.part: meshes[pg.part] for pg in record.parts}
    return [j.verdict.as_dict() for j in judge_templates(record, by_name, settings, loads, origin, report=False,
                                                         shared=shared)]


def _passes(verdicts: list[dict]) -> bool:
    return any(v["passed"] for v in verdicts)


def check_pool(parts: list[dict], meshes: dict, settings, origin=None):
    """The check helpers (workflows.checkpool.Pool), forked now so that each warms up (its
    one-thread manifold3d pool, the parts' solids and hulls, the templates) beside the search;
    None when solve checks no design or none would help (helpers_wanted 0). parts: the solved
    parts' rows; meshes: {part_id: PartMesh}. The pool's judge is the one check_designs uses."""
    from gripdesign.workflows import checkpool

    g = settings.gripper
    helpers = checkpool.helpers_wanted() if g.check_top > 0 and g.buildable_wanted > 0 else 0
    if not helpers:
        return None
    by_name = {p["name"]: meshes[int(p["part_id"])] for p in parts}
    judge, warm = _judge_and_warm(by_name, settings, part_loads(settings, parts), origin)
    import scipy.spatial  # noqa: F401 - imported once here, not again in each helper (the search imports it too)
    from gripdesign.engine.fingers import single_thread_pool

    # the helpers warm up; this process only starts its pool on one thread (its caches fill as
    # it judges, as in a solve without helpers, so that an error comes from the same design)
    return checkpool.Pool(helpers, judge, warm, start_here=single_thread_pool)


def check_ahead(pool, parts: list[dict], top: int, rank):
    """Verifier.verify's `ahead` callback: the designs that verified on every part so far, in
    rank(designs) order (solve's ranking), up to `top` (gripper.check_top) of them, handed to the pool's
    helpers to judge while the verification goes on (a design that holds is final; check_designs
    takes these verdicts, which do not depend on the design's rank id, by id(design))."""
    names = {int(p["part_id"]): p["name"] for p in parts}

    def ahead(designs: list) -> None:
        best = [d for d in rank(designs) if len(d.covered) == len(names)][:top]
        pool.ahead([(id(d), record_of(d, names, 0)) for d in best])

    return ahead


def _judge_and_warm(by_name: dict, settings, loads: dict, origin=None) -> tuple:
    """(judge(record) -> verdict dicts, warm()): judge_record over one `shared` cache, and what
    fills that cache up front (the parts' hulls, triangles and solids, every allowed template's
    sizes), with manifold3d's pool started on one thread (engine.fingers.single_thread_pool)."""
    from gripdesign.engine.fingers import single_thread_pool
    from gripdesign.engine.forces import highs_module
    from gripdesign.store.templates import project_templates

    shared: dict = {}

    def judge(record) -> list[dict]:
        return judge_record(record, by_name, settings, loads, origin, shared)

    def warm() -> None:
        single_thread_pool()
        DesignInputs.warm_shared(by_name, shared)
        for name in project_templates(settings, origin):
            _series(shared, settings, name, None, origin)
        highs_module()

    return judge, warm


def check_designs(ranked: list, n_parts: int, names: dict, meshes: dict, settings, loads: dict, origin=None,
                  top: int | None = None, wanted: int | None = None, tick=None, pool=None) -> dict:
    """{id(design): [verdict dicts in template order]} of the complete designs of `ranked`
    (solve's order), checked in turn until `wanted` (default: settings.gripper.buildable_wanted)
    are buildable or `top` (settings.gripper.check_top) are checked; meshes: {part_id: PartMesh};
    pool: check_pool's helpers (judging the next designs meanwhile; the same verdicts), closed here."""
    top = settings.gripper.check_top if top is None else top
    wanted = settings.gripper.buildable_wanted if wanted is None else wanted
    complete = [d for d in ranked if len(d.covered) == n_parts][:top]
    records = [record_of(d, names, i) for i, d in enumerate(complete, start=1)]
    if pool is not None and pool.helpers and wanted > 0:
        stream = pool.ordered([(id(d), r) for d, r in zip(complete, records)], wanted, _passes)
    else:
        judge = _judge_and_warm({names[p]: meshes[p] for p in names}, settings, loads, origin)[0]
        stream = map(judge, records)
    out, found = {}, 0
    try:
        for i, d in enumerate(complete, start=1):
            if found >= wanted:
                break
            out[id(d)] = next(stream)
            found += _passes(out[id(d)])
            if tick:
                tick("buildable", i, len(complete))
    finally:
        if pool is not None:
            pool.close()  # the helpers killed and reaped
    return out


def rank_buildable(ranked: list, verdicts: dict, n_parts: int) -> list:
    """Complete designs that some template builds first, then the other complete designs,
    each group in the given order (worst verified Q); partial designs after them."""
    def builds(d):
        return any(v["passed"] for v in verdicts.get(id(d), []))

    full = [d for d in ranked if len(d.covered) == n_parts]
    rest = [d for d in ranked if len(d.covered) != n_parts]
    return [d for d in full if builds(d)] + [d for d in full if not builds(d)] + rest


def verdict_rows(ranked: list, verdicts: dict, templates: list[str]) -> list[dict]:
    """design_buildable rows (store.designs.BUILDABLE_COLUMNS) of the ranked designs (ids are ranks)."""
    rows = []
    for i, d in enumerate(ranked, start=1):
        for rank, v in enumerate(verdicts.get(id(d), [])):
            rows.append({"design_id": i, "template": v["template"], "template_rank": rank, "size": v["size"],
                         "passed": v["passed"], "failed": v["failed"], "reasons": v["reasons"],
                         "margin_deg": v["margin_deg"], "forces_n": v["forces_n"], "sizes_tried": v["sizes_tried"]})
    return rows


def solve_step(ranked: list, parts: list[dict], verifier, settings, origin=None, tick=None, pool=None) -> tuple:
    """solve's buildability step: (ranked designs, buildable ones first; verdicts by
    id(design); seconds). parts: the solved parts' rows; verifier: solve's Verifier (meshes);
    pool: check_pool's helpers or None."""
    t0 = time.perf_counter()
    names = {int(p["part_id"]): p["name"] for p in parts}
    meshes = {pid: verifier.mesh(pid) for pid in names}
    verdicts = check_designs(ranked, len(names), names, meshes, settings, part_loads(settings, parts), origin,
                             tick=tick, pool=pool)
    return rank_buildable(ranked, verdicts, len(names)), verdicts, time.perf_counter() - t0


def stamp_rows(row: dict, rows_d: list[dict], ranked: list, verdicts: dict, settings, seconds: float,
               origin=None) -> list[dict]:
    """Add the buildability columns to solve's rows; returns the design_buildable rows."""
    from gripdesign.store.templates import project_templates

    row.update(templates=project_templates(settings, origin), buildable_checked=len(verdicts),
               buildable_seconds=round(seconds, 3), search_rule=search_rule(settings, origin))
    for d, r in zip(ranked, rows_d):
        r["buildable"] = None if id(d) not in verdicts else any(v["passed"] for v in verdicts[id(d)])
    return verdict_rows(ranked, verdicts, row["templates"])
