"""Gripper templates: templates/*.toml validated into frozen dataclasses.

A template file is TOML data only (no code, nothing evaluated):
```
name = "centric3"            # = the file's stem
kind = "centric"             # "centric" (sliding jaws) or "palm" (fixed palm, flange, a slide per finger)
description = "..."
[params]                     # every parameter of the kind, mm, degrees and N
stroke_mm = 6.0
...
[sizes.40]                   # optional size series, smallest first: each size overrides [params]
gripper_stroke_mm = 2.5
```
The shipped files are read from the installed package (importlib.resources);
a project overrides parameters in gripdesign.toml under ``[template.NAME]``
(Settings.template_overrides), where ``size = "NAME"`` pins one size. Every value
is type- and range-checked here and the cross-parameter rules (holes fit their
block, the stroke fits the gripper, ...) are enforced for [params] and for every
size; any problem is one GripError line naming the file, the template and the
parameter. The result carries the engine's GripperSpec (mm, rad, N).
``template_series`` lists the sizes a solve or export tries, smallest first
(docs/gripper.md).
"""
from __future__ import annotations

import copy
import functools
import math
import tomllib
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from gripdesign.engine.errors import GripError
from gripdesign.engine.fingers import GripperSpec, PalmSpec, SlideSpec

# name: (type, min, max, unit, meaning). Lengths mm, angles deg (TOML units).
_COMMON = {
    "actuator": (str, ("pneumatic", "position"), None, "", "pneumatic: a set force pushes each finger (the force "
                                                           "balance check applies); position: the actuators hold "
                                                           "their position"),
    "jaw_phase_deg": (float, -360.0, 360.0, "deg", "azimuth of jaw 1's opening direction from the gripper +x axis; "
                                                   "jaws 2 and 3 follow at +120 and +240 deg"),
    "stroke_mm": (float, 0.1, 200.0, "mm", "how far each finger backs off from the grasp for the approach"),
    "block_length_mm": (float, 2.0, 300.0, "mm", "mount block length along the jaw (radial)"),
    "block_width_mm": (float, 2.0, 300.0, "mm", "mount block width across the jaw"),
    "block_height_mm": (float, 1.0, 200.0, "mm", "mount block height above the jaw face"),
    "bolt_count": (int, 0, 4, "", "bolt holes in the block, on the jaw line"),
    "bolt_pitch_mm": (float, 0.0, 300.0, "mm", "distance between neighbouring bolt holes"),
    "bolt_hole_mm": (float, 0.5, 50.0, "mm", "blind hole diameter from the jaw face (tap drill or heat-set insert)"),
    "bolt_depth_mm": (float, 0.5, 200.0, "mm", "blind hole depth"),
    "beam_width_mm": (float, 1.0, 200.0, "mm", "finger cross-section across the jaw"),
    "beam_thickness_mm": (float, 1.0, 200.0, "mm", "finger cross-section along the jaw and in height"),
    "pad_radius_mm": (float, 0.5, 100.0, "mm", "least fingertip pad radius"),
    "pad_radius_max_mm": (float, 0.5, 100.0, "mm", "largest pad radius the generator may give a finger so that "
                                                   "every part's contact lands on its pad"),
    "pad_thickness_mm": (float, 0.2, 50.0, "mm", "least fingertip pad thickness"),
    "pad_thickness_max_mm": (float, 0.2, 50.0, "mm", "largest pad thickness the generator may give a finger so that "
                                                     "the body behind the pad keeps the clearance from every part"),
    "clearance_mm": (float, 0.0, 50.0, "mm", "least gap between finger bodies and parts, and under the parts"),
    "contact_tol_mm": (float, 0.01, 20.0, "mm", "how far a part's contact may sit off its pad face"),
    "carve": (bool, None, None, "", "carve every posed part out of the pads so they conform"),
}
_KINDS = {
    "centric": {
        **_COMMON,
        "actuator": (str, ("position",), None, "", "the coupled jaws close together by one amount and hold the part "
                                                   "by position (one piston drives all three)"),
        "jaw_radius_mm": (float, 0.0, 1000.0, "mm", "radius of the mount block's centre (jaw interface) at the grasp"),
        "gripper_stroke_mm": (float, 0.1, 500.0, "mm", "the gripper's stroke per jaw (its data sheet)"),
        "grip_reserve_mm": (float, 0.0, 100.0, "mm", "jaw travel left past the grasp so the jaws keep squeezing"),
    },
    "palm": {
        **_COMMON,
        "slide_force_n": (float, 0.1, 1e5, "N", "largest set force of a slide (pneumatic: at the supply pressure)"),
        "slide_force_min_n": (float, 0.0, 1e5, "N", "smallest set force a slide's regulator holds reliably"),
        "equal_forces": (bool, None, None, "", "one regulator: the same set force on all three slides"),
        "free_directions": (bool, None, None, "", "choose each finger's closing direction on its own "
                                                  "(else 120 deg apart from jaw_phase_deg)"),
        "slide_stroke_mm": (float, 0.1, 500.0, "mm", "each finger slide's travel"),
        "grip_reserve_mm": (float, 0.0, 100.0, "mm", "slide travel left past the grasp so the finger keeps squeezing"),
        "slide_length_mm": (float, 5.0, 1000.0, "mm", "slide body length along its axis (the closing line)"),
        "slide_width_mm": (float, 2.0, 500.0, "mm", "slide body width"),
        "slide_height_mm": (float, 1.0, 500.0, "mm", "slide body height: palm top to carriage top"),
        "slide_bolt_pitch_mm": (float, 0.0, 1000.0, "mm", "distance of the two palm screws under each slide"),
        "palm_radius_mm": (float, 5.0, 1000.0, "mm", "radius of the palm plate's flange disc"),
        "palm_rim_mm": (float, 0.0, 100.0, "mm", "palm plate rim around each slide body"),
        "palm_thickness_mm": (float, 1.0, 200.0, "mm", "palm disc thickness"),
        "flange_pcd_mm": (float, 5.0, 1000.0, "mm", "flange bolt pitch circle diameter (ISO 9409-1 d1)"),
        "flange_bolts": (int, 3, 16, "", "flange bolts on the pitch circle"),
        "flange_hole_mm": (float, 1.0, 50.0, "mm", "flange bolt clearance hole"),
        "flange_counterbore_mm": (float, 1.0, 80.0, "mm", "flange bolt head counterbore (from the palm top)"),
        "flange_counterbore_depth_mm": (float, 0.0, 100.0, "mm", "flange bolt counterbore depth"),
        "spigot_mm": (float, 1.0, 500.0, "mm", "centring spigot diameter (ISO 9409-1 d2) below the mounting face"),
        "spigot_height_mm": (float, 0.0, 50.0, "mm", "centring spigot height"),
        "pin_mm": (float, 0.5, 30.0, "mm", "dowel pin hole diameter, on the pitch circle"),
        "foot_hole_mm": (float, 0.5, 50.0, "mm", "clearance holes for the finger-foot screws"),
        "foot_counterbore_mm": (float, 1.0, 80.0, "mm", "their counterbores in the palm's underside"),
        "foot_counterbore_depth_mm": (float, 0.0, 100.0, "mm", "their counterbore depth"),
    },
}


@dataclass(frozen=True)
class Template:
    """A validated template: name, kind, description, its parameter values (TOML units,
    in schema order), the defaults from its file, the overridden names, the engine spec."""

    name: str
    kind: str
    description: str
    values: tuple
    defaults: tuple
    overridden: tuple
    spec: GripperSpec
    source: str
    size: str | None = None  # the size these values are (None: [params] as they stand)
    sizes: tuple = ()  # the template's size names, smallest first

    @property
    def label(self) -> str:
        """name, with the size when there is one ("centric3 size 64")."""
        return self.name if self.size is None else f"{self.name} size {self.size}"

    def params(self) -> dict:
        """{parameter: value} in TOML units (mm, deg)."""
        return dict(self.values)

    def rows(self) -> list[dict]:
        """One dict per parameter: name, value, default, unit, min, max, meaning."""
        defaults = dict(self.defaults)
        out = []
        for key, (kind, lo, hi, unit, doc) in _KINDS[self.kind].items():
            row = {"name": key, "value": self.params()[key], "default": defaults[key], "unit": unit,
                   "min": None if kind is str else lo, "max": None if kind is str else hi, "type": kind.__name__,
                   "meaning": doc}
            if kind is str:
                row["choices"] = list(lo)
            out.append(row)
        return out


def _files() -> dict[str, object]:
    """{template name: resource} of the shipped templates/*.toml."""
    root = resources.files("gripdesign.templates")
    return {p.name[:-5]: p for p in sorted(root.iterdir(), key=lambda p: p.name) if p.name.endswith(".toml")}


def template_names() -> list[str]:
    """Names of the shipped templates, sorted."""
    return sorted(_files())


def _value(where: str, origin, key: str, value, spec):
    """Type- and range-check one parameter value."""
    kind, lo, hi, unit, _ = spec
    if kind is str:
        if not isinstance(value, str) or value not in lo:
            raise GripError(f"{where} {key} must be one of {', '.join(repr(c) for c in lo)}, got {value!r}", origin)
        return value
    if kind is bool:
        if not isinstance(value, bool):
            raise GripError(f"{where} {key} must be true or false, got {value!r}", origin)
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
        raise GripError(f"{where} {key} must be {'an integer' if kind is int else 'a number'}, got {value!r}", origin)
    if not math.isfinite(value) or value < lo or value > hi:
        raise GripError(f"{where} {key} = {value!r} is out of range [{lo:g}, {hi:g}]{' ' + unit if unit else ''}",
                        origin)
    return kind(value)


def _read_file(name: str) -> tuple[dict, str]:
    """The parsed TOML of shipped template `name` and its path (GripError if unknown/bad)."""
    files = _files()
    if name not in files:
        raise GripError(f"unknown template {name!r} (known: {', '.join(sorted(files)) or 'none'})")
    res = files[name]
    try:
        text = res.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise GripError(f"template is not valid TOML ({exc})", res) from None
    return copy.deepcopy(_parse(name, text, str(res))), str(res)


@functools.lru_cache(maxsize=32)
def _parse(name: str, text: str, res: str) -> dict:
    """The checked TOML of a template file's text (cached on the text: a solve loads every
    size of every template for each design it checks)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise GripError(f"template is not valid TOML ({exc})", res) from None
    extra = sorted(set(data) - {"name", "kind", "description", "params", "sizes"})
    if extra:
        raise GripError(f"unknown template key {extra[0]!r}", res)
    if data.get("name") != name:
        raise GripError(f"template name {data.get('name')!r} does not match the file name {name!r}", res)
    if data.get("kind") not in _KINDS:
        raise GripError(f"template kind must be one of {', '.join(sorted(_KINDS))}, got {data.get('kind')!r}", res)
    if not isinstance(data.get("params"), dict):
        raise GripError("template has no [params] table", res)
    sizes = data.get("sizes", {})
    if not isinstance(sizes, dict) or not all(isinstance(v, dict) for v in sizes.values()):
        raise GripError("[sizes.NAME] must be tables of parameters", res)
    return data


def _checked(where: str, origin, kind: str, params: dict, complete: bool) -> dict:
    """Validate a params table of `kind` (every key known; all present when complete)."""
    schema = _KINDS[kind]
    for key in params:
        if key not in schema:
            raise GripError(f"{where} unknown parameter {key!r} (known: {', '.join(schema)})", origin)
    if complete:
        missing = [k for k in schema if k not in params]
        if missing:
            raise GripError(f"{where} missing parameter {missing[0]!r}", origin)
    return {k: _value(where, origin, k, v, schema[k]) for k, v in params.items()}


def _rule(ok: bool, where: str, origin, text: str):
    if not ok:
        raise GripError(f"{where} {text}", origin)


def _cross_check(where: str, origin, kind: str, p: dict) -> None:
    """Rules between parameters: holes fit the block, the beam fits the block, stroke fits."""
    span = (p["bolt_count"] - 1) * p["bolt_pitch_mm"] + p["bolt_hole_mm"] if p["bolt_count"] else 0.0
    _rule(span <= p["block_length_mm"] - 2.0, where, origin,
          f"bolt holes span {span:g} mm but block_length_mm = {p['block_length_mm']:g} (1 mm wall each end)")
    _rule(p["bolt_count"] < 2 or p["bolt_pitch_mm"] > p["bolt_hole_mm"], where, origin,
          "bolt_pitch_mm must exceed bolt_hole_mm")
    _rule(p["bolt_hole_mm"] <= p["block_width_mm"] - 2.0 or not p["bolt_count"], where, origin,
          f"bolt_hole_mm = {p['bolt_hole_mm']:g} does not fit block_width_mm = {p['block_width_mm']:g}")
    _rule(p["bolt_depth_mm"] <= p["block_height_mm"] - 1.0 or not p["bolt_count"], where, origin,
          f"bolt_depth_mm = {p['bolt_depth_mm']:g} leaves under 1 mm of block_height_mm = {p['block_height_mm']:g}")
    _rule(p["beam_width_mm"] <= p["block_width_mm"], where, origin, "beam_width_mm must not exceed block_width_mm")
    _rule(p["beam_thickness_mm"] <= p["block_height_mm"], where, origin,
          "beam_thickness_mm must not exceed block_height_mm")
    _rule(p["contact_tol_mm"] < p["pad_radius_mm"], where, origin, "contact_tol_mm must be below pad_radius_mm")
    _rule(p["pad_radius_mm"] <= p["pad_radius_max_mm"], where, origin,
          "pad_radius_mm must not exceed pad_radius_max_mm")
    _rule(p["pad_thickness_mm"] <= p["pad_thickness_max_mm"], where, origin,
          "pad_thickness_mm must not exceed pad_thickness_max_mm")
    if kind == "palm":
        _rule(p["slide_force_min_n"] <= p["slide_force_n"], where, origin,
              "slide_force_min_n must not exceed slide_force_n")
    if kind == "centric":
        need = p["stroke_mm"] + p["grip_reserve_mm"]
        _rule(need <= p["gripper_stroke_mm"], where, origin,
              f"stroke_mm + grip_reserve_mm = {need:g} mm exceeds what the gripper allows "
              f"(gripper_stroke_mm = {p['gripper_stroke_mm']:g})")
    else:
        _palm_rules(where, origin, p)


def _palm_rules(where: str, origin, p: dict) -> None:
    ring = p["flange_pcd_mm"] / 2 + p["flange_counterbore_mm"] / 2
    _rule(ring + 1.0 <= p["palm_radius_mm"], where, origin, "the flange bolt circle does not fit palm_radius_mm")
    _rule(p["flange_hole_mm"] < p["flange_counterbore_mm"] and p["foot_hole_mm"] < p["foot_counterbore_mm"],
          where, origin, "hole diameters must be below their counterbores")
    _rule(p["flange_counterbore_depth_mm"] <= p["palm_thickness_mm"] - 1.0
          and p["foot_counterbore_depth_mm"] <= p["palm_thickness_mm"] - 1.0, where, origin,
          "counterbores must leave 1 mm of palm_thickness_mm")
    _rule(p["spigot_mm"] < p["flange_pcd_mm"] - p["flange_hole_mm"], where, origin,
          "spigot_mm must lie inside the flange bolt holes")
    need = p["stroke_mm"] + p["grip_reserve_mm"]
    _rule(need <= p["slide_stroke_mm"], where, origin,
          f"stroke_mm + grip_reserve_mm = {need:g} mm exceeds what the slides allow "
          f"(slide_stroke_mm = {p['slide_stroke_mm']:g})")
    _rule(p["block_length_mm"] + p["slide_stroke_mm"] <= p["slide_length_mm"], where, origin,
          f"block_length_mm + slide_stroke_mm = {p['block_length_mm'] + p['slide_stroke_mm']:g} mm exceeds "
          f"slide_length_mm = {p['slide_length_mm']:g} (the carriage must stay on the slide)")
    _rule(p["slide_bolt_pitch_mm"] + p["foot_counterbore_mm"] <= p["slide_length_mm"], where, origin,
          "slide_bolt_pitch_mm + foot_counterbore_mm must fit slide_length_mm")
    _rule(p["foot_counterbore_mm"] <= p["slide_width_mm"], where, origin,
          "foot_counterbore_mm must not exceed slide_width_mm")


def _spec(kind: str, p: dict) -> GripperSpec:
    """The engine's GripperSpec (mm, rad) of validated parameters."""
    palm = slide = None
    if kind == "palm":
        palm = PalmSpec(radius=p["palm_radius_mm"], thickness=p["palm_thickness_mm"], flange_pcd=p["flange_pcd_mm"],
                        flange_bolts=p["flange_bolts"], flange_hole=p["flange_hole_mm"],
                        flange_counterbore=p["flange_counterbore_mm"],
                        flange_counterbore_depth=p["flange_counterbore_depth_mm"], spigot=p["spigot_mm"],
                        spigot_height=p["spigot_height_mm"], pin=p["pin_mm"], foot_hole=p["foot_hole_mm"],
                        foot_counterbore=p["foot_counterbore_mm"],
                        foot_counterbore_depth=p["foot_counterbore_depth_mm"])
        slide = SlideSpec(length=p["slide_length_mm"], width=p["slide_width_mm"], height=p["slide_height_mm"],
                          stroke=p["slide_stroke_mm"], bolt_pitch=p["slide_bolt_pitch_mm"])
    travel = p["gripper_stroke_mm"] if kind == "centric" else p["slide_stroke_mm"]
    return GripperSpec(
        kind=kind, jaw_phase=math.radians(p["jaw_phase_deg"]), free_directions=bool(p.get("free_directions", False)),
        stroke=p["stroke_mm"], jaw_radius=p.get("jaw_radius_mm", 0.0), block_length=p["block_length_mm"],
        block_width=p["block_width_mm"], block_height=p["block_height_mm"], bolt_count=p["bolt_count"],
        bolt_pitch=p["bolt_pitch_mm"], bolt_hole=p["bolt_hole_mm"], bolt_depth=p["bolt_depth_mm"],
        beam_width=p["beam_width_mm"], beam_thickness=p["beam_thickness_mm"], pad_radius=p["pad_radius_mm"],
        pad_thickness=p["pad_thickness_mm"], clearance=p["clearance_mm"], contact_tol=p["contact_tol_mm"],
        carve=p["carve"], palm=palm, travel=travel, grip_reserve=p["grip_reserve_mm"],
        pad_radius_max=p["pad_radius_max_mm"], pad_thickness_max=p["pad_thickness_max_mm"], slide=slide,
        palm_rim=p.get("palm_rim_mm", 0.0), actuator=p["actuator"], force_max=p.get("slide_force_n", 0.0),
        force_min=p.get("slide_force_min_n", 0.0), equal_forces=bool(p.get("equal_forces", False)))


def load_template(name: str, overrides: dict | None = None, origin: object | None = None,
                  size: str | None = None) -> Template:
    """Template `name` with `overrides` ({parameter: value}, TOML units) applied.

    size: one of the template's sizes (its [sizes.SIZE] values over [params]); default the
    size the overrides pin ("size" key), else [params] as they stand. origin: where the
    overrides come from (the project's gripdesign.toml), for messages.
    """
    data, source = _read_file(name)
    kind = data["kind"]
    defaults = _checked(f"template {name}:", source, kind, data["params"], complete=True)
    _cross_check(f"template {name}:", source, kind, defaults)
    sizes = {str(k): v for k, v in data.get("sizes", {}).items()}
    if overrides is not None and not isinstance(overrides, dict):
        raise GripError(f"[template.{name}] must be a table of parameters", origin)
    over = dict(overrides or {})
    pinned = over.pop("size", None)
    if pinned is not None and str(pinned) not in sizes:
        raise GripError(f"[template.{name}] size = {pinned!r} is not a size of {name} "
                        f"(sizes: {', '.join(sizes) or 'none'})", origin)
    if size is not None and str(size) not in sizes:
        raise GripError(f"unknown size {size!r} of template {name} (sizes: {', '.join(sizes) or 'none'})")
    chosen = str(size) if size is not None else (str(pinned) if pinned is not None else None)
    base = dict(defaults)
    if chosen is not None:
        where = f"template {name} size {chosen}:"
        base.update(_checked(where, source, kind, sizes[chosen], complete=False))
        _cross_check(where, source, kind, base)
    over = _checked(f"[template.{name}]", origin, kind, over, complete=False)
    values = {**base, **over}
    _cross_check(f"[template.{name}] (with overrides)" if over else f"template {name}:",
                 origin if over else source, kind, values)
    order = list(_KINDS[kind])
    return Template(name=name, kind=kind, description=str(data.get("description", "")),
                    values=tuple((k, values[k]) for k in order), defaults=tuple((k, base[k]) for k in order),
                    overridden=tuple(k for k in order if k in over), spec=_spec(kind, values), source=source,
                    size=chosen, sizes=tuple(sizes))


def _overrides(settings, origin) -> dict:
    """The project's [template.NAME] tables, refused for a template that does not exist."""
    overrides = dict(getattr(settings, "template_overrides", {}) or {})
    known = template_names()
    for key in overrides:
        if key not in known:
            raise GripError(f"[template.{key}]: unknown template {key!r} (known: {', '.join(known)})", origin)
    return overrides


def project_templates(settings, origin: object | None = None) -> list[str]:
    """The templates a project allows, in its order of preference: gripper.template when set
    (it overrides the list), else gripper.templates (each checked to exist)."""
    g = settings.gripper
    names = [g.template] if getattr(g, "template", "") else list(getattr(g, "templates", ()) or ())
    known = template_names()
    for n in names:
        if n not in known:
            raise GripError(f"unknown template {n!r} in the gripper settings (known: {', '.join(known)})", origin)
    _overrides(settings, origin)
    return names


def template_for(settings, name: str | None = None, origin: object | None = None, size: str | None = None) -> Template:
    """The project's template: `name`, else the first the project allows, with its
    [template.NAME] overrides (and the size they pin, unless `size` is given)."""
    overrides = _overrides(settings, origin)
    chosen = name or project_templates(settings, origin)[0]
    return load_template(chosen, overrides.get(chosen), origin=origin, size=size)


def template_series(settings, name: str, size: str | None = None, origin: object | None = None) -> list[Template]:
    """The sizes of template `name` that a solve or export tries, smallest first: only
    `size` when given, else only the size the project pins, else every size (the template
    as it stands when it has no sizes)."""
    overrides = _overrides(settings, origin).get(name)
    first = load_template(name, overrides, origin=origin, size=size)
    if size is not None or first.size is not None or not first.sizes:
        return [first]
    out = []
    for s in first.sizes:  # a size the overrides do not fit (e.g. a stroke beyond its travel) is left out
        try:
            out.append(load_template(name, overrides, origin=origin, size=s))
        except GripError:
            continue
    return out or [first]


def all_templates(settings=None, origin: object | None = None) -> list[Template]:
    """Every shipped template, with the project's overrides when settings are given."""
    if settings is None:
        return [load_template(n) for n in template_names()]
    return [template_for(settings, n, origin) for n in template_names()]


def project_toml(project_dir) -> Path:
    """The path named in override messages."""
    return Path(project_dir) / "gripdesign.toml"
