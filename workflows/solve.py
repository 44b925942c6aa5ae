"""`gripdesign solve`: search the designs common to the parts, verify them on every part, store them.

docs/design.md §7, "Solution" / "Verification"; docs/search.md, how the search runs. The
search itself (exact, bounded, on a snapshot of the solved parts' shards read with DuckDB
off the catalog) is store.search; this module turns its witnesses into designs
(non-maximum suppression), verifies each on the real surfaces, ranks them, finds partial
covers when nothing covers all parts, and stores the solve. Which templates build the best
designs (and the rule that keeps the search to what some template can build) is
workflows.buildable, called from solve() (docs/gripper.md).
"""
from __future__ import annotations

import contextlib
import itertools
import math
import time
from dataclasses import dataclass, field

import duckdb
import numpy as np

from gripdesign.engine.errors import GripError
from gripdesign.store.search import (MEMORY_ENV, TMP_DIR, LabelRow, SearchResult, SearchWitness, best_labelings,
                                     generations, memory_limit,
                                     search_common, search_connection, search_space)

MAX_WITNESSES = 10  # witnesses of one design tried in verification (docs/design.md §7)
MAX_SUBSETS = 64  # part subsets searched for partial designs when nothing covers all
PARTIAL_PER_SUBSET = 20  # designs of one subset search that are verified and kept


@dataclass(frozen=True)
class SolveRequest:
    """``gripdesign solve`` options: part names (None = all), list length, tolerance overrides."""

    parts: tuple[str, ...] | None = None
    top: int | None = None
    eps_d_pct: float | None = None
    eps_gamma_deg: float | None = None
    eps_phi_deg: float | None = None
    eps_theta_deg: float | None = None


def resolve_tolerances(settings, req: SolveRequest):
    """This solve's tolerances: the project's, with the request's overrides (validated)."""
    from gripdesign.store.settings import Tolerances

    base = settings.tolerances

    def pick(value, flag, scale, default, upper):
        if value is None:
            return default
        if not (isinstance(value, (int, float)) and math.isfinite(value) and 0 < value < upper):
            raise GripError(f"--{flag} must be a number in (0, {upper:g}), got {value!r}")
        return float(value) * scale

    tol = Tolerances(
        eps_d=pick(req.eps_d_pct, "eps-d", 0.01, base.eps_d, 100.0),
        eps_gamma=pick(req.eps_gamma_deg, "eps-gamma", math.pi / 180.0, base.eps_gamma, 90.0),
        eps_phi=pick(req.eps_phi_deg, "eps-phi", math.pi / 180.0, base.eps_phi, 90.0),
        eps_theta=pick(req.eps_theta_deg, "eps-theta", math.pi / 180.0, base.eps_theta, 90.0),
    )
    if tol.eps_d > settings.label_margin * (1.0 + 1e-12):
        raise GripError(f"--eps-d {tol.eps_d * 100:g} % exceeds label_margin_pct = {settings.label_margin * 100:g} "
                        "%, the edge tolerance the stored labelings were built with; raise label_margin_pct in "
                        "gripdesign.toml and add the parts again")
    if min(tol.eps_d, tol.eps_gamma, tol.eps_phi, tol.eps_theta) <= 0:
        raise GripError("tolerances must be positive")
    if tol.eps_theta >= math.pi / 2:
        raise GripError("eps_theta must be below 90 deg (two matched normals' in-plane angles)")
    return tol


def select_parts(rows: list[dict], names) -> list[dict]:
    """The solved parts (all, or those named), checked: at least 2, none with an empty FCGS."""
    if names is not None:
        by_name = {r["name"]: r for r in rows}
        wanted = list(dict.fromkeys(n.strip() for n in names if n.strip()))
        unknown = [n for n in wanted if n not in by_name]
        if unknown:
            known = ", ".join(by_name) or "none"
            raise GripError(f"unknown part {unknown[0]!r} (parts: {known})")
        rows = [by_name[n] for n in wanted]
    if len(rows) < 2:
        raise GripError(f"solve needs at least 2 parts, got {len(rows)}" + ("" if names else
                        " (add parts with `gripdesign add-part FILE`)"))
    scales = {}
    for r in rows:
        scales.setdefault(r["torque_scale"], []).append(r["name"])
    if len(scales) > 1:
        raise GripError("the parts are on different torque scales and are never matched: " + "; ".join(
            f"{s}: {', '.join(n)}" for s, n in scales.items()) + " (add them again on one grasp.torque_scale)")
    for r in rows:
        if int(r["n_grasps"]) == 0:
            best = "" if r["best_q"] is None else f"; its best Q is {r['best_q']:.4g}"
            raise GripError(f"part {r['name']!r} has an empty FCGS (no grasp with Q > {r['q_part']:g}{best}): no "
                            "design can hold it; leave it out with --parts, or add it again with a lower --q-min or "
                            "on another grasp.torque_scale (`gripdesign parts --json` gives its advice)")
    return sorted(rows, key=lambda r: int(r["part_id"]))


@dataclass
class PartResult:
    """A witness verified on one part."""

    row: LabelRow
    verified_q: float
    points: np.ndarray  # (3, 3)
    normals: np.ndarray  # (3, 3)
    rms: float
    covered: bool


@dataclass
class Design:
    """A cluster of taking-part pivot grasps of one search, and its verification."""

    searched: tuple[int, ...]
    pivot: int
    members: list  # SearchWitness, in the order they are tried (at most MAX_WITNESSES)
    size: int = 1  # taking-part pivot grasps in the cluster
    tried: int = 0
    chosen: SearchWitness | None = None
    results: dict = field(default_factory=dict)  # part_id -> PartResult of ``chosen``
    key: tuple = (-1,)

    @property
    def covered(self) -> list[int]:
        return [p for p in self.searched if p in self.results and self.results[p].covered]

    @property
    def holds(self) -> bool:
        """Verified on every part it was searched on."""
        return len(self.covered) == len(self.searched)

    @property
    def worst_q(self) -> float:
        c = self.covered
        return min(self.results[p].verified_q for p in c) if c else 0.0

    @property
    def stored_q(self) -> float:
        c = self.covered
        return min(self.results[p].row.q for p in c) if c else 0.0


class Verifier:
    """Meshes, contacts and bounds of the solved parts; verifies designs in batches."""

    def __init__(self, project, parts: list[dict]):
        """Reads every solved part's mesh and contact points now (the catalog may close after)."""
        self.rows = {int(p["part_id"]): p for p in parts}
        self._mesh = {pid: project.mesh(pid) for pid in self.rows}
        self._contacts = {pid: project.contacts(pid).points for pid in self.rows}
        g = project.settings.grasp
        self.mu, self.s = g.mu, g.cone_sides

    def mesh(self, pid):
        return self._mesh[pid]

    def contacts(self, pid):
        return self._contacts[pid]

    def verify(self, designs: list[Design], tick=None, ahead=None) -> None:
        """Try each design's witnesses in order (at most MAX_WITNESSES) until one holds every part;
        ahead(designs) after each round: the designs that hold so far (they are final)."""
        from gripdesign.engine.verify import verify

        for r in range(MAX_WITNESSES):
            todo = [d for d in designs if not d.holds and len(d.members) > r]
            if not todo:
                break
            trial = {id(d): {} for d in todo}
            for pid in sorted({p for d in todo for p in d.searched}):
                batch = [d for d in todo if pid in d.searched]
                rows = [d.members[r].rows[pid] for d in batch]
                feats = np.stack([d.members[r].configuration for d in batch])
                pts = self.contacts(pid)[np.array([w.contacts for w in rows], dtype=np.int64)]
                v = verify(self.mesh(pid), feats, pts, self.mu, self.s)
                bound = float(self.rows[pid]["q_part"])
                for i, d in enumerate(batch):
                    trial[id(d)][pid] = PartResult(rows[i], float(v.q[i]), v.points[i], v.normals[i],
                                                   float(v.rms[i]), bool(v.q[i] > bound))
            for d in todo:
                res = trial[id(d)]
                covered = [p for p in d.searched if res[p].covered]
                worst = min((res[p].verified_q for p in covered), default=0.0)
                key = (len(covered), worst, d.members[r].score)
                d.tried = r + 1
                if key > d.key:
                    d.key, d.chosen, d.results = key, d.members[r], res
            if tick:
                tick("verify", r + 1, MAX_WITNESSES)
            if ahead:
                ahead([d for d in designs if d.holds])


def designs_of(search: SearchResult, tol, limit: int | None = None) -> list[Design]:
    """Designs of a search by non-maximum suppression of its witnesses (engine.match.suppress).

    Witnesses in descending worst-part stored Q (ties: pivot grasp id); each one not yet
    suppressed starts a design and suppresses every free witness whose configuration is
    within the tolerances of its own. A design's members, tried in that order in
    verification, are its starter and the witnesses it suppressed (at most MAX_WITNESSES);
    designs come best first. ``limit`` keeps that many designs.
    """
    from gripdesign.engine.match import nms_order, suppress

    if len(search) == 0:
        return []
    owner = suppress(search.configurations(), search.scores, search.grasps, tol)
    groups: dict[int, list] = {}
    for i in nms_order(search.scores, search.grasps):  # starters first within their group, members in order
        groups.setdefault(int(owner[i]), []).append(int(i))
    out = [Design(tuple(sorted(search.part_ids)), search.pivot, [search.witness(i) for i in members[:MAX_WITNESSES]],
                  len(members)) for members in groups.values()]  # dicts keep insertion order: starters' order
    return out if limit is None else out[:limit]


def single_part_designs(con, pids: list[int]) -> list[Design]:
    """For each part, a design of its best stored grasp alone (a cover's last resort)."""
    out = []
    for pid in pids:
        rows = best_labelings(con, pid, MAX_WITNESSES)
        members = []
        for r in rows:
            f = np.array(r[6:15], dtype=np.float64)
            from gripdesign.engine.match import normalize_theta

            f = normalize_theta(f[None])[0]
            row = LabelRow(pid, int(r[0]), int(r[1]), (int(r[2]), int(r[3]), int(r[4])), float(r[5]), f)
            members.append(SearchWitness(int(r[0]), float(r[5]), {pid: row}, f.copy(), f.copy()))
        if members:
            out.append(Design((pid,), pid, members))
    return out


def _partial_designs(con, parts, tol, verifier, have: list[Design], tick, loaded) -> tuple[list[Design], int]:
    """Designs of part subsets (largest first), when no design covers every part.

    A subset inside the coverage of a design found so far is skipped (that design
    covers it); at most MAX_SUBSETS searches. Returns the designs and the count.
    """

    pids = [int(p["part_id"]) for p in parts]
    masks = [frozenset(d.covered) for d in have]
    out, searched = [], 0
    for size in range(len(pids) - 1, 1, -1):
        for sub in itertools.combinations(pids, size):
            if searched >= MAX_SUBSETS or any(set(sub) <= m for m in masks):
                continue
            searched += 1
            res = search_common(con, [p for p in parts if int(p["part_id"]) in sub], tol, loaded=loaded)
            found = designs_of(res, tol, limit=PARTIAL_PER_SUBSET)
            verifier.verify(found)
            out += found
            masks += [frozenset(d.covered) for d in found]
            tick("subsets", searched, min(MAX_SUBSETS, 2 ** len(pids)))
    return out, searched


def _rank(designs: list[Design], n_parts: int) -> list[Design]:
    """Complete designs (covering all ``n_parts``) by worst verified Q, then worst stored Q; when
    there is none, the partial ones by parts covered (a design is reported as complete only
    once it verified on every part, and partial designs only when no design covers all
    parts); designs covering nothing are dropped."""
    full = [d for d in designs if len(d.covered) == n_parts]
    part = [d for d in designs if 0 < len(d.covered) < n_parts]
    tie = lambda d: (d.pivot, d.chosen.pivot_grasp, d.searched)  # noqa: E731
    full.sort(key=lambda d: (-d.worst_q, -d.stored_q) + tie(d))
    part.sort(key=lambda d: (-len(d.covered), -d.worst_q, -d.stored_q, -len(d.searched)) + tie(d))
    return full or part


def solve(project_dir, req: SolveRequest, progress=None, message=None, hook=None) -> dict:
    """Search, verify, rank and store the common designs; returns designs.summary().

    ``progress(step, done, total)``; ``message(text)`` gets one-line notes. A
    GripError leaves the project unchanged; a solve that finds nothing is not
    an error (the summary then holds the partial designs and the cover).
    The search reads a snapshot (hard links to the solved parts' shards, made while
    the catalog is open for a moment): add-part and remove-part may run meanwhile.
    """
    from gripdesign.store import designs as store_designs, rules
    from gripdesign.workflows import buildable
    from gripdesign.store.catalog import Project
    from gripdesign.store.locks import project_lock
    from gripdesign.store.templates import project_toml

    if req.top is not None and req.top < 1:
        raise GripError(f"--top must be at least 1, got {req.top}")
    tick = progress or (lambda *a: None)
    t0 = time.perf_counter()
    with contextlib.ExitStack() as stack:
        with Project.open(project_dir, read_only=True, message=message) as pr:
            root = pr.path
            tol = resolve_tolerances(pr.settings, req)
            parts = select_parts(pr.parts(), req.parts)
            pids = [int(p["part_id"]) for p in parts]
            gens = generations(pr.con, pids)
            space = stack.enter_context(search_space(root))
            view = pr.snapshot_view(parts, space)  # the committed labelings files, as now
            settings, origin = pr.settings, project_toml(pr.path)
            view = rules.search_view(view, settings, origin)  # what some allowed template can build
            verifier = Verifier(pr, parts)
        # the check helpers, forked between the catalog and the search connection (no query runs, and
        # the child never touches DuckDB) so that they warm up beside the search; killed when the stack closes
        pool = buildable.check_pool(parts, {pid: verifier.mesh(pid) for pid in pids}, settings, origin)
        if pool is not None:
            stack.enter_context(pool)
        con = stack.enter_context(search_connection(root, view, folder=space))
        if hook:
            hook("search")  # the catalog is closed here
        try:
            ahead = None if pool is None else buildable.check_ahead(pool, parts, settings.gripper.check_top,
                                                                      lambda ds: _rank(ds, len(pids)))
            full, ranked, subsets = _find_designs(con, parts, tol, verifier, tick, hook, ahead)
        except (duckdb.OutOfMemoryException, MemoryError) as exc:
            what = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise GripError(f"the solve ran out of memory ({what}); solve fewer parts at once (--parts), or lower "
                            f"the memory DuckDB may use ({MEMORY_ENV}, now {memory_limit()!r}) to leave more to "
                            f"the search, or free disk space for {TMP_DIR}; the previous designs are kept",
                            root) from None
        except duckdb.InvalidInputException as exc:  # a damaged shard's view branch names the file
            raise GripError(str(exc).splitlines()[0].removeprefix("Invalid Input Error: "), root) from None
        except duckdb.IOException as exc:  # e.g. a full disk
            raise GripError(f"the search could not read or spill its data ({str(exc).splitlines()[0]})",
                            root) from None
        ranked, verdicts, b_seconds = buildable.solve_step(ranked, parts, verifier, settings, origin, tick, pool)
    row = _solve_row(parts, tol, full, ranked, subsets, time.perf_counter() - t0)
    rows_d, rows_p = _design_rows(ranked, {int(p["part_id"]): p["name"] for p in parts}, verifier, len(pids))
    rows_b = buildable.stamp_rows(row, rows_d, ranked, verdicts, settings, b_seconds, origin)
    with project_lock(root, message):
        with Project.open(root) as pr:
            if generations(pr.con, pids) != gens:
                raise GripError("the parts changed while solving (add-part or remove-part ran); solve again",
                                pr.path)
            store_designs.write_solve(pr.con, row, rows_d, rows_p, rows_b, hook=hook)
            return store_designs.summary(pr.con, req.top)


def _find_designs(con, parts, tol, verifier, tick, hook=None, ahead=None):
    """The full search's verified designs; when none covers every part, also partial designs
    of part subsets and single-part designs. Returns (full search, ranked designs, subsets).
    ahead: Verifier.verify's callback for the full search's designs (the check helpers)."""
    pids = [int(p["part_id"]) for p in parts]
    loaded: dict = {}  # each part's labelings and index, read once for every search
    full = search_common(con, parts, tol, progress=tick, loaded=loaded)
    tick("designs", 0, 1)
    found = designs_of(full, tol)
    if hook:
        hook("verify")
    verifier.verify(found, tick, ahead)
    subsets = 0
    if not any(len(d.covered) == len(pids) for d in found):
        more, subsets = _partial_designs(con, parts, tol, verifier, found, tick, loaded)
        found += more
        covered = {p for d in found for p in d.covered}
        singles = single_part_designs(con, [p for p in pids if p not in covered])
        verifier.verify(singles)
        found += singles
    return full, _rank(found, len(pids)), subsets


def _solve_row(parts, tol, full: SearchResult, ranked: list, subsets: int, seconds: float) -> dict:
    """The ``solves`` row, with the smallest cover of the ranked designs (ids are ranks)."""
    from gripdesign.engine.match import smallest_cover

    pids = [int(p["part_id"]) for p in parts]
    bit = {pid: i for i, pid in enumerate(pids)}
    cover = smallest_cover([sum(1 << bit[p] for p in d.covered) for d in ranked], len(pids))
    return {
        "created_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "part_ids": pids,
        "parts": [p["name"] for p in parts], "pivot_part_id": full.pivot, "eps_d": tol.eps_d,
        "eps_gamma": tol.eps_gamma, "eps_phi": tol.eps_phi, "eps_theta": tol.eps_theta,
        "n_taking": len(full), "n_designs": len(ranked),
        "n_complete": sum(len(d.covered) == len(pids) for d in ranked),
        "cover": [] if cover is None else [i + 1 for i in cover.chosen],
        "cover_exact": None if cover is None else cover.exact,
        "cover_lower_bound": None if cover is None else cover.lower_bound,
        "cover_ratio_bound": None if cover is None else cover.ratio_bound, "subsets_searched": subsets,
        "max_states": full.stats.max_states, "max_candidates": full.stats.max_candidates,
        "seconds": round(seconds, 3),
    }


def _design_rows(ranked: list[Design], names: dict, verifier: Verifier, n_parts: int) -> tuple[list, list]:
    from gripdesign.engine.features import FEATURE_NAMES as FEATURES

    rows_d, rows_p = [], []
    for i, d in enumerate(ranked, start=1):
        conf = d.chosen.configuration
        rows_d.append({"design_id": i, "complete": len(d.covered) == n_parts, "n_covered": len(d.covered),
                       "worst_q": d.worst_q, "stored_q": d.stored_q, "pivot_part_id": d.pivot,
                       "pivot_grasp_id": d.chosen.pivot_grasp, "n_pivot_grasps": d.size,
                       "witnesses_tried": d.tried, "searched": list(d.searched),
                       **{f: float(conf[k]) for k, f in enumerate(FEATURES)}})
        for pid in d.searched:
            r = d.results[pid]
            row = {"design_id": i, "part_id": pid, "part": names[pid], "grasp_id": r.row.grasp_id,
                   "perm": r.row.perm, "c1": r.row.contacts[0], "c2": r.row.contacts[1], "c3": r.row.contacts[2],
                   "q": r.row.q, "verified_q": r.verified_q, "q_part": float(verifier.rows[pid]["q_part"]),
                   "covered": r.covered, "fit_rms": r.rms}
            for k in range(3):
                for a, axis in enumerate("xyz"):
                    row[f"{axis}{k + 1}"] = float(r.points[k, a])
                    row[f"n{axis}{k + 1}"] = float(r.normals[k, a])
            rows_p.append(row)
    return rows_d, rows_p
