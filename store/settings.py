"""gripdesign.toml: the project's settings, validated into frozen dataclasses.

Units follow docs/design.md §1: lengths in mm, angles in degrees in the TOML (radians
in code), mass in kg, force in N. Unknown keys and wrong types are refused
with one line naming the file, the key and the problem.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from gripdesign.engine.errors import GripError
from gripdesign.engine.scales import RHO, TorqueScale, parse_scale

TOML_NAME = "gripdesign.toml"
MAX_CONTACTS = 5000  # C(5000, 3) = 2.1e10 triplets: beyond that nothing finishes
MIN_CONTACTS = 3
MIN_MU = 0.01  # mu = 0: three frictionless contacts never hold a part (and "auto" tolerances would be 0)
MIN_TOL = 0.01  # smallest tolerance, % or deg: finer is below mesh precision, and grid keys stay int32


def default_eps_angle(mu: float) -> float:
    """Default phi/theta tolerance in radians: 0.8 atan(mu) / sqrt(2) (docs/design.md §7)."""
    return 0.8 * math.atan(mu) / math.sqrt(2.0)


@dataclass(frozen=True)
class GraspSettings:
    mu: float = 0.6
    cone_sides: int = 5
    q_min: float = 0.1
    contacts_per_part: int = 400
    seed: int = 0
    finger_force_n: float = 100.0
    gravity: float = 9.81
    torque_scale: TorqueScale = RHO  # engine.scales: "rho", "paper" or a length in mm


@dataclass(frozen=True)
class Tolerances:
    """Matching tolerances in code units: eps_d relative, angles in radians."""

    eps_d: float
    eps_gamma: float
    eps_phi: float
    eps_theta: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


# [tolerances] as the TOML states them (percent, degrees; "auto" = default_eps_angle(mu))
TOLERANCE_DEFAULTS = {"eps_d_pct": 4.0, "eps_gamma_deg": 4.0, "eps_phi_deg": "auto", "eps_theta_deg": "auto",
                      "label_margin_pct": 10.0}


def tolerances_from(tol: dict, mu: float) -> Tolerances:
    """Tolerances in code units from [tolerances] values (TOML units; keys missing take the defaults)."""
    tol = {**TOLERANCE_DEFAULTS, **tol}
    auto = default_eps_angle(mu)

    def angle(key: str) -> float:
        return auto if tol[key] == "auto" else math.radians(tol[key])

    return Tolerances(eps_d=tol["eps_d_pct"] / 100.0, eps_gamma=math.radians(tol["eps_gamma_deg"]),
                      eps_phi=angle("eps_phi_deg"), eps_theta=angle("eps_theta_deg"))


@dataclass(frozen=True)
class GripperLimits:
    templates: tuple = ("centric3", "palm3")  # allowed templates, in order of preference
    template: str = ""  # when set, the one template used (overrides templates)
    max_span_mm: float = 0.0  # 0 = off
    min_finger_spacing_mm: float = 0.0  # 0 = off
    check_top: int = 8  # complete designs (best worst-part Q first) whose buildability solve checks at most
    buildable_wanted: int = 3  # solve stops checking once this many designs are buildable


@dataclass(frozen=True)
class SimulateSettings:
    """[simulate]: the physics check (docs/simulate.md). A part holds when it stays within slip_mm
    and slip_deg of the fingers through every phase."""

    slip_mm: float = 2.0
    slip_deg: float = 5.0
    density_kg_m3: float = 1000.0  # parts added without --mass
    shake_accel: float = 9.81  # m/s^2, the shake of a part added without --accel
    shake_hz: float = 4.0
    concavity_mm: float = 0.25  # convex pieces reach at most this far beyond a part's or finger's surface
    max_pieces: int = 64  # per mesh
    decomposer: str = "cuts"  # "cuts" (exact plane cuts) or "coacd"


DECOMPOSERS = ("cuts", "coacd")


@dataclass(frozen=True)
class Settings:
    grasp: GraspSettings = field(default_factory=GraspSettings)
    tolerances: Tolerances = field(default_factory=lambda: tolerances_from({}, GraspSettings.mu))
    label_margin: float = TOLERANCE_DEFAULTS["label_margin_pct"] / 100.0  # labelings admissible within this
    # relative edge tolerance are stored
    gripper: GripperLimits = field(default_factory=GripperLimits)
    template_overrides: dict = field(default_factory=dict)  # {template name: {param: value}}
    simulate: SimulateSettings = field(default_factory=SimulateSettings)

    def fcgs_shaping(self) -> dict:
        """The settings that shape a part's FCGS (its stored grasps and keys)."""
        g = self.grasp
        return {
            "mu": g.mu, "cone_sides": g.cone_sides, "q_min": g.q_min, "seed": g.seed,
            "finger_force_n": g.finger_force_n, "gravity": g.gravity,
            "tolerances": self.tolerances.as_dict(), "label_margin": self.label_margin,
            "max_span_mm": self.gripper.max_span_mm,
            "min_finger_spacing_mm": self.gripper.min_finger_spacing_mm,
            # only when not "rho", so that the digests of parts stored before the setting existed stay valid
            **({} if g.torque_scale == RHO else {"torque_scale": g.torque_scale.setting}),
        }


_TOML_HEAD = """\
# gripdesign project settings (the README's Settings table). Lengths in mm, angles in degrees,
# mass in kg, force in N. Every key is optional; these are the defaults.
"""
_TOML_TAIL = """
# Template parameters can be overridden per template, and a size pinned, e.g.
# [template.centric3]
# size = "64"             # else solve and export take the smallest size that builds
# pad_radius_mm = 6.0
"""
# (section, notes under its header, [(key, comment, continuation lines)]); the values are the defaults above
_TOML_KEYS = (
    ("grasp", (), (
        ("mu", "Coulomb friction coefficient at the fingertips", ()),
        ("cone_sides", "sides s of the friction pyramid (paper: 5)", ()),
        ("q_min", "keep grasps with Ferrari-Canny Q > q_min (paper: 0.1)", ()),
        ("contacts_per_part", "contact candidates sampled per part (paper: 400)", ()),
        ("seed", "seed of the contact sampling (same seed, same contacts)", ()),
        ("finger_force_n", "total finger force F: q_part = max(q_min, m a / F)", ()),
        ("gravity", "m/s^2, added to add-part --accel when --mass is given", ()),
        ("torque_scale", "Q's torques: \"rho\" (/ the part's largest com-to-vertex distance, scale-free),",
         ("\"paper\" (the paper's N and N mm, edges n + mu t), or a length in mm (torque / L)",)),
    )),
    ("tolerances", ("A configuration covers a part when some grasp of it is within these of it.",), (
        ("eps_d_pct", "longest edge d, relative (|ln v - ln d| <= ln(1 + eps))", ()),
        ("eps_gamma_deg", "triangle angles gamma1, gamma2, absolute", ()),
        ("eps_phi_deg", "normal-to-plane angles; \"auto\" = 0.8 atan(mu)/sqrt(2) (17.5 deg at mu 0.6)", ()),
        ("eps_theta_deg", "in-plane normal angles, circular; \"auto\" as above", ()),
        ("label_margin_pct", "store every labeling admissible within this edge tolerance (>= eps_d_pct)", ()),
    )),
    ("gripper", (), (
        ("templates", "allowed templates, preferred first (see `gripdesign templates`)", ()),
        ("# template", "use this one template only (overrides templates)", ()),
        ("max_span_mm", "longest contact-triangle edge the gripper reaches; 0 = off", ()),
        ("min_finger_spacing_mm", "shortest edge the fingers' width allows; 0 = off", ()),
        ("check_top", "solve checks the buildability of at most this many complete designs, best first",
         ("(0: none; unchecked designs are judged when exported)",)),
        ("buildable_wanted", "solve stops checking once this many designs are buildable", ()),
    )),
    ("simulate", ("The physics check (`gripdesign simulate`, docs/simulate.md): a part holds when it stays within",
                  "slip_mm and slip_deg of the fingers through every phase."), (
        ("slip_mm", "largest slip of a contact point relative to its finger", ()),
        ("slip_deg", "largest rotation of the part", ()),
        ("density_kg_m3", "mass of parts added without --mass (water; PLA 1240, aluminium 2700)", ()),
        ("shake_accel", "m/s^2, the shake of parts added without --accel (1 g)", ()),
        ("shake_hz", "shake frequency, two cycles per axis", ()),
        ("concavity_mm", "convex pieces reach at most this far beyond a surface", ()),
        ("max_pieces", "convex pieces per mesh at most", ()),
        ("decomposer", "\"cuts\" (exact plane cuts) or \"coacd\"", ()),
    )),
)
_COMMENT_COLUMN = 26


def _toml_value(value) -> str:
    """A default as TOML text (strings and lists of strings quoted as JSON, which TOML reads alike)."""
    if isinstance(value, TorqueScale):
        value = value.setting
    if isinstance(value, (str, list, tuple)):
        return json.dumps(list(value) if isinstance(value, tuple) else value)
    return repr(value)


def _default_value(section: str, key: str):
    """The default of ``section.key`` in TOML units."""
    if section == "tolerances":
        return TOLERANCE_DEFAULTS[key]
    if key == "template":
        return "palm3"  # the commented example
    holder = {"grasp": GraspSettings, "gripper": GripperLimits, "simulate": SimulateSettings}[section]
    return getattr(holder, key)


def _default_toml() -> str:
    """The gripdesign.toml `init` writes: every key with its default and a comment."""
    lines = [_TOML_HEAD]
    for section, notes, keys in _TOML_KEYS:
        lines.append(f"[{section}]")
        lines += [f"# {n}" for n in notes]
        for key, comment, more in keys:
            text = f"{key} = {_toml_value(_default_value(section, key.lstrip('# ')))}"
            pad = _COMMENT_COLUMN - len(text) if len(text) < _COMMENT_COLUMN - 1 else 2
            lines.append(f"{text}{' ' * pad}# {comment}")
            lines += [f"{' ' * _COMMENT_COLUMN}# {m}" for m in more]
        lines.append("")
    return "\n".join(lines[:-1]) + "\n" + _TOML_TAIL


_SCHEMA = {
    "grasp": {
        "mu": (float, MIN_MU, 5.0), "cone_sides": (int, 3, 64), "q_min": (float, 0.0, 10.0),
        "contacts_per_part": (int, MIN_CONTACTS, MAX_CONTACTS), "seed": (int, 0, 2**63 - 1),
        "finger_force_n": (float, 1e-9, 1e9), "gravity": (float, 0.0, 1e4), "torque_scale": (TorqueScale, None, None),
    },
    "tolerances": {
        "eps_d_pct": (float, MIN_TOL, 100.0), "eps_gamma_deg": (float, MIN_TOL, 90.0),
        "eps_phi_deg": (float, MIN_TOL, 90.0), "eps_theta_deg": (float, MIN_TOL, 90.0),
        "label_margin_pct": (float, 0.0, 100.0),
    },
    "gripper": {
        "templates": (list, None, None), "template": (str, None, None), "max_span_mm": (float, 0.0, 1e7),
        "min_finger_spacing_mm": (float, 0.0, 1e7), "check_top": (int, 0, 10_000), "buildable_wanted": (int, 1, 10_000),
    },
    "simulate": {
        "slip_mm": (float, 1e-6, 1e4), "slip_deg": (float, 1e-6, 180.0), "density_kg_m3": (float, 1e-3, 1e5),
        "shake_accel": (float, 0.0, 1e4), "shake_hz": (float, 0.1, 100.0), "concavity_mm": (float, 1e-3, 1e3),
        "max_pieces": (int, 1, 1024), "decomposer": (str, None, None),
    },
}


def _check_value(path: Path, key: str, value, spec):
    kind, lo, hi = spec
    if kind is TorqueScale:
        try:
            return parse_scale(value)
        except ValueError as exc:
            raise GripError(f"setting {key}: {exc}", path) from None
    if kind is list:
        if not isinstance(value, list) or not value or not all(isinstance(v, str) and v for v in value) \
                or len(set(value)) != len(value):
            raise GripError(f"setting {key} must be a non-empty list of distinct names, got {value!r}", path)
        return tuple(value)
    if kind is str:
        if not isinstance(value, str) or not value:
            raise GripError(f"setting {key} must be a non-empty string, got {value!r}", path)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise GripError(f"setting {key} must be a number, got {value!r}", path)
    if kind is int and (not isinstance(value, int)):
        raise GripError(f"setting {key} must be an integer, got {value!r}", path)
    if not math.isfinite(value) or value < lo or value > hi:
        raise GripError(f"setting {key} = {value!r} is out of range [{lo}, {hi}]", path)
    return kind(value)


def _section(path: Path, data: dict, name: str) -> dict:
    raw = data.get(name, {})
    if not isinstance(raw, dict):
        raise GripError(f"[{name}] must be a table", path)
    out = {}
    for key, value in raw.items():
        spec = _SCHEMA[name].get(key)
        if spec is None:
            raise GripError(f"unknown setting {name}.{key} (known: {', '.join(_SCHEMA[name])})", path)
        if value == "auto" and key in ("eps_phi_deg", "eps_theta_deg"):
            out[key] = "auto"
            continue
        out[key] = _check_value(path, f"{name}.{key}", value, spec)
    return out


def parse_settings(path: Path, text: str) -> Settings:
    """Validate the TOML text of ``path`` into :class:`Settings` (GripError on any problem)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GripError(f"not valid TOML ({exc})", path) from None
    for key, value in data.items():
        if key not in _SCHEMA and key != "template":
            if not isinstance(value, dict):
                raise GripError(f"unknown top-level setting {key!r} (settings belong in [grasp], [tolerances], "
                                "[gripper], [simulate] or [template.NAME])", path)
            raise GripError(f"unknown section [{key}] (known: grasp, tolerances, gripper, simulate, template.NAME)",
                            path)
    grasp = GraspSettings(**_section(path, data, "grasp"))
    tol = _section(path, data, "tolerances")
    tolerances = tolerances_from(tol, grasp.mu)
    margin = tol.get("label_margin_pct", TOLERANCE_DEFAULTS["label_margin_pct"]) / 100.0
    if margin < tolerances.eps_d:
        raise GripError(
            f"tolerances.label_margin_pct ({margin * 100:g}) must be >= eps_d_pct ({tolerances.eps_d * 100:g})", path
        )
    gripper = GripperLimits(**_section(path, data, "gripper"))
    overrides = data.get("template", {})
    if not isinstance(overrides, dict) or not all(isinstance(v, dict) for v in overrides.values()):
        raise GripError("[template.NAME] sections must be tables of parameters", path)
    sim = SimulateSettings(**_section(path, data, "simulate"))
    if sim.decomposer not in DECOMPOSERS:
        raise GripError(f"setting simulate.decomposer must be one of {', '.join(DECOMPOSERS)}, got {sim.decomposer!r}",
                        path)
    return Settings(grasp=grasp, tolerances=tolerances, label_margin=margin, gripper=gripper,
                    template_overrides=overrides, simulate=sim)


def load_settings(project_dir: Path) -> Settings:
    path = Path(project_dir) / TOML_NAME
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise GripError("not a gripdesign project (no gripdesign.toml); run `gripdesign init`", project_dir) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GripError(f"cannot read settings ({exc.__class__.__name__})", path) from None
    return parse_settings(path, text)


def settings_digest(obj: dict) -> str:
    """A stable sha256 of a JSON-able dict (sorted keys, repr-exact floats)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True).encode()).hexdigest()


DEFAULT_TOML = _default_toml()
