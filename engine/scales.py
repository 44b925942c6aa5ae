"""The torque scale of a part's wrenches: "rho" (the default), a length L in mm, or "paper".

Three conventions for the wrench ``w_ik`` of pyramid edge k at contact i (docs/torque-scales.md):

- ``"rho"``: ``w = (f, (p - c) x f / rho)``, unit edges f (engine.cones), rho the largest
  distance from the centre of mass c to a mesh vertex (GraspIt!'s maxRadius, Miller & Allen
  2004): dimensionless and scale-invariant.
- a length ``L`` mm: ``w = (f, (p - c) x f / L)``, unit edges (Dex-Net's ``torque_scaling``
  = 1 / L, Mahler et al. 2017).
- ``"paper"``: Sintov & Shapiro's own wrench ``w = (f', (p - c) x f')`` with edges
  ``f' = u + mu (cos(2 pi k/s) t1 + sin(2 pi k/s) t2)`` of unit normal component (Dex-Net's
  and GraspIt!'s edges), force in N and torque in N mm, undivided. ``f' = sqrt(1 + mu^2) f``
  exactly in real arithmetic, so the paper's 3s wrenches are those of L = 1 mm times
  sqrt(1 + mu^2) and ``Q_paper = sqrt(1 + mu^2) Q(unit edges, L = 1 mm)`` (the hull scales
  uniformly; Q is a facet distance).

The exact kernel (engine.quality) works on unit edges and ``r = (p - c) / L`` for any L > 0
(its bounds are homogeneous in r; docs/torque-scales.md goes through each), so every scale
runs it with ``L = length(rho)`` and multiplies its Q by ``factor(mu)``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

MIN_LENGTH_MM, MAX_LENGTH_MM = 1e-3, 1e6  # torque lengths accepted (1 um to 1 km)


@dataclass(frozen=True)
class TorqueScale:
    """One torque scale: kind "rho", "paper" or "length" (then length_mm, in mm)."""

    kind: str = "rho"
    length_mm: float | None = None

    def length(self, rho: float) -> float:
        """The length (mm) the unit-edge kernel divides torques by: rho, L, or 1 mm for "paper"."""
        if self.kind == "rho":
            return float(rho)
        return 1.0 if self.kind == "paper" else float(self.length_mm)

    def factor(self, mu: float) -> float:
        """Q at this scale / Q of the unit-edge kernel: sqrt(1 + mu^2) for "paper", else 1."""
        return math.sqrt(1.0 + mu * mu) if self.kind == "paper" else 1.0

    @property
    def label(self) -> str:
        """The stored and printed form: "rho", "paper" or "<L> mm" (repr of L, so it round-trips)."""
        return f"{self.length_mm!r} mm" if self.kind == "length" else self.kind

    @property
    def setting(self):
        """The value as gripdesign.toml spells it: "rho", "paper" or L (a number of mm)."""
        return self.length_mm if self.kind == "length" else self.kind

    def kernel_bound(self, q: float, mu: float) -> float:
        """The bound the unit-edge kernel decides "Q > ." with so that it keeps every triplet whose Q
        at this scale exceeds q: q itself (factor 1), else q / factor lowered by a relative 1e-12
        (the caller then keeps exactly factor * Q_kernel > q, see keep())."""
        k = self.factor(mu)
        return q if k == 1.0 else q / k * (1.0 - 1e-12)

    def scaled(self, q_kernel: np.ndarray, mu: float) -> np.ndarray:
        """Q at this scale of the kernel's values (the same array when the factor is 1)."""
        k = self.factor(mu)
        return q_kernel if k == 1.0 else q_kernel * k


RHO = TorqueScale("rho")
PAPER = TorqueScale("paper")


def parse_scale(value) -> TorqueScale:
    """A TorqueScale from "rho", "paper", a number of mm, or a stored label "<L> mm".

    Raises ValueError with a one-line reason otherwise.
    """
    if isinstance(value, TorqueScale):
        return value
    if isinstance(value, str):
        text = value.strip()
        if text in ("rho", "paper"):
            return TorqueScale(text)
        if text.endswith(" mm"):
            try:
                return parse_scale(float(text[:-3]))
            except ValueError:
                pass
        raise ValueError(f'{value!r} is not a torque scale (use "rho", "paper" or a length in mm, e.g. 50)')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f'{value!r} is not a torque scale (use "rho", "paper" or a length in mm, e.g. 50)')
    length = float(value)
    if not (math.isfinite(length) and MIN_LENGTH_MM <= length <= MAX_LENGTH_MM):
        raise ValueError(f"torque length {value!r} mm is out of range [{MIN_LENGTH_MM:g}, {MAX_LENGTH_MM:g}]")
    return TorqueScale("length", length)


def q_ceiling(scale: TorqueScale, mu: float) -> float:
    """An upper bound on Q at this scale for every grasp: 1 on unit edges, sqrt(1 + mu^2) on the
    paper's. The pure-force direction a = (e, 0), |e| = 1, has h(a) = max f . e <= |f|, so
    Q <= min(h(a), h(-a)) <= max |f| whatever the torques (docs/torque-scales.md)."""
    return scale.factor(mu)


def scaled_quality(points, normals, tangents, com, rho: float, mu: float, s: int,
                   scale: TorqueScale = RHO) -> np.ndarray:
    """Exact Q of grasps at the torque scale: engine.quality.grasp_quality at L = scale.length(rho),
    times scale.factor(mu). Arguments as grasp_quality (points, normals, tangents (m, 3, 3), mm,
    part frame; com (3,) mm; rho mm). Returns (m,) float64, 0 where not in force closure."""
    from gripdesign.engine.quality import grasp_quality

    q = grasp_quality(points, normals, tangents, com, scale.length(rho), mu, s)
    return scale.scaled(q, mu)
