"""Buildability: can a template, in one of its sizes, build a design? The one verdict.

``judge(design, meshes, series, mu, loads)`` is the only place that decides it: solve
stores its verdicts and export refuses or writes by it, so a design solve calls buildable
with a template exports with it. ``series`` is a template's sizes, smallest first (or the
one pinned size, store.templates.template_series); the verdict names the smallest size
whose checks all pass, else the failure that got furthest. For each size the candidate
poses go through engine.gripper.run_trials (cheap stages first, solids only for poses
that pass them), at most BUILDS_PER_SIZE of them built.

Two exact early-outs decide a template without building anything:
- 120-deg jaws (fixed directions): three closing directions 120 deg apart in a plane
  cannot all lie within alpha = atan(mu) of inward normals u_i, u_j that make an angle
  below 120 deg - 2 alpha (triangle inequality on the sphere: angle(u_i, u_j) >=
  angle(d_i, d_j) - angle(d_i, u_i) - angle(d_j, u_j) = 120 deg - both), so every pose's
  closing margin is at most ``cone_bound`` = alpha - max_{P,i<j} (120 deg -
  angle(u_Pi, u_Pj)) / 2; below 0 no pose passes closing_in_cone (proof in docs/gripper.md).
- The pose search's best margin is the same for every size (the sizes move the parts
  along the axis only), so a template whose best pose misses a cone fails at every size.
Arrays float64, mm, rad.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.gripper import (MAX_TRIES, DesignInputs, GripperBuild, Outcome, failed_checks, full_build,
                                       run_trials)

BUILDS_PER_SIZE = 3  # candidate poses built (solids and collision checks) at most per template size


@dataclass(frozen=True)
class Verdict:
    """Whether `template` builds a design. size: the size that builds it, else the size whose
    failure is reported (None: the template has no sizes, or no size can pass); failed: the failing checks' names (engine.gripper.CHECK_ORDER);
    reasons: one phrase per failing check; margin_deg: the closing margin of the chosen pose
    (failed: the best any pose reaches, or the 120-deg bound); forces_n: the chosen set
    forces (N per finger) of a pneumatic template; sizes_tried: the sizes judged."""

    template: str
    size: str | None
    passed: bool
    failed: tuple
    reasons: tuple
    margin_deg: float
    forces_n: tuple | None
    sizes_tried: tuple

    @property
    def label(self) -> str:
        """The template and size ("palm3 size 8")."""
        return self.template + (f" size {self.size}" if self.size is not None else "")

    def as_dict(self) -> dict:
        """The `designs[].buildable` entry of solve --json."""
        return {"template": self.template, "size": self.size, "passed": self.passed, "failed": list(self.failed),
                "margin_deg": self.margin_deg, "reasons": list(self.reasons),
                "forces_n": None if self.forces_n is None else list(self.forces_n),
                "sizes_tried": list(self.sizes_tried)}


@dataclass(frozen=True)
class Judgement:
    """A verdict with what export needs to write it: the reported size's template and trials
    (outcome is None when the 120-deg bound decided it)."""

    verdict: Verdict
    template: object
    outcome: Outcome | None
    inputs: DesignInputs

    def build(self, mu: float) -> GripperBuild:
        """The chosen trial's GripperBuild with every check (when the 120-deg bound decided
        the verdict, the candidate poses are tried now, for export --force)."""
        outcome = self.outcome
        if outcome is None:
            spec = self.template.spec
            outcome = run_trials(spec, self.inputs.search(spec, mu), self.inputs, mu, MAX_TRIES, BUILDS_PER_SIZE)
        return full_build(self.template.spec, outcome, self.inputs, mu)


def cone_bound(inputs: DesignInputs, mu: float) -> dict:
    """The closing margin bound of 120-deg jaws (module docstring): {bound rad, part, contacts
    (1-based), pair angle rad} of the pair that limits it."""
    u = -inputs.normals  # (m,3,3) inward, part frames (angles within a part need no pose)
    best = None
    for i, j in ((0, 1), (1, 2), (0, 2)):
        ang = np.arccos(np.clip(np.einsum("pc,pc->p", u[:, i], u[:, j]), -1.0, 1.0))
        p = int(np.argmin(ang))
        bound = math.atan(mu) - (2.0 * math.pi / 3.0 - float(ang[p])) / 2.0
        if best is None or bound < best["bound"]:
            best = {"bound": bound, "part": inputs.names[p], "contacts": (i + 1, j + 1), "angle": float(ang[p])}
    return best


def _bound_check(bound: dict, mu: float) -> dict:
    """The closing_in_cone check dict of a design the 120-deg bound rules out."""
    return {"ok": False, "margin_deg": math.degrees(bound["bound"]), "free_directions": False,
            "friction_half_angle_deg": math.degrees(math.atan(mu)), "part": bound["part"],
            "contacts": list(bound["contacts"]), "pair_angle_deg": math.degrees(bound["angle"]),
            "rule": "margin <= atan(mu) - (120 deg - angle(u_i, u_j)) / 2 for every part and pair of contacts"}


def judge(design, meshes: dict, series: list, mu: float, loads: dict | None = None,
          inputs: DesignInputs | None = None, max_tries: int = MAX_TRIES,
          builds_per_size: int = BUILDS_PER_SIZE, report: bool = True) -> Judgement:
    """The verdict of one template on one design (module docstring).

    design: a DesignRecord; meshes: {part name: PartMesh}; series: the template's sizes to
    try, smallest first (store.templates.Template objects, one template); mu: friction
    coefficient; loads: {part name: N} each part's load for the force balance (default 0);
    inputs: the design's DesignInputs when the caller judges several templates; report=False
    (solve) leaves out of the checks the figures that decide none of them (the verdict is
    the same; Judgement.build then rebuilds the chosen pose with them)."""
    inputs = inputs or DesignInputs.of(design, meshes, loads)
    first = series[0]
    if not first.spec.free_directions:
        bound = cone_bound(inputs, mu)
        if bound["bound"] < 0.0:
            checks = {"closing_in_cone": _bound_check(bound, mu)}
            verdict = Verdict(first.name, None, False, ("closing_in_cone",),
                              tuple(failed_checks(checks, first.name)), math.degrees(bound["bound"]), None, ())
            return Judgement(verdict, first, None, inputs)
    searches, results = {}, []
    for tmpl in series:
        key = (tmpl.spec.jaw_phase, tmpl.spec.free_directions, tmpl.spec.synchronized)
        if key not in searches:
            searches[key] = inputs.search(tmpl.spec, mu)
        search = searches[key]
        outcome = run_trials(tmpl.spec, search, inputs, mu, max_tries, builds_per_size, report)
        results.append((tmpl, outcome, search))
        if outcome.passed or search.best_margin < 0.0:  # no size closes in the cones: the first says so
            break
    if results[-1][1].passed:
        tmpl, outcome, search = results[-1]
    else:
        tmpl, outcome, search = min(results, key=lambda r: (-r[1].chosen.stage, len(r[1].chosen.failed),
                                                            results.index(r)))
    return Judgement(_verdict(tmpl, outcome, search, results), tmpl, outcome, inputs)


def _verdict(tmpl, outcome: Outcome, search, results: list) -> Verdict:
    chosen = outcome.chosen
    forces = chosen.checks.get("forces_balance", {}).get("forces_n")
    margin = chosen.pose.margin if outcome.passed else search.best_margin
    every_size = search.best_margin < 0.0  # no pose closes inside the cones: no size is to blame
    return Verdict(template=tmpl.name, size=None if every_size else tmpl.size, passed=outcome.passed,
                   failed=tuple(chosen.failed), reasons=tuple(failed_checks(chosen.checks, tmpl.name)),
                   margin_deg=math.degrees(margin), forces_n=None if forces is None else tuple(float(f) for f in forces),
                   sizes_tried=() if every_size else tuple(r[0].size for r in results if r[0].size is not None))
