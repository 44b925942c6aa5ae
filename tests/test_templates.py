"""Gripper templates: shipped TOML files, overrides, validation messages (store/templates.py)."""
from __future__ import annotations

import math
import tomllib
from importlib import resources

import pytest
from hypothesis import given, settings, strategies as st

from gripdesign.engine.errors import GripError
from gripdesign.store.settings import parse_settings
from gripdesign.store.templates import (all_templates, load_template, project_templates, template_for,
                                         template_names, template_series)


def test_shipped_templates_are_data_and_load():
    assert template_names() == ["centric3", "palm3"]
    for name in template_names():
        text = resources.files("gripdesign.templates").joinpath(f"{name}.toml").read_text()
        data = tomllib.loads(text)
        assert set(data) == {"name", "kind", "description", "params", "sizes"}
        assert all(isinstance(v, (int, float, bool, str)) for v in data["params"].values())
        t = load_template(name)
        assert t.name == name and t.overridden == () and t.size is None
        assert t.params() == data["params"]
        assert t.sizes == tuple(data["sizes"])
        for size in t.sizes:  # every size is valid and is [params] with its own values over them
            sized = load_template(name, size=size)
            assert sized.size == size and sized.params() == {**data["params"], **data["sizes"][size]}


@pytest.mark.parametrize("name, key", [("centric3", "gripper_stroke_mm"), ("palm3", "slide_stroke_mm")])
def test_sizes_run_smallest_first(name, key):
    t = load_template(name)
    travel = [load_template(name, size=s).params()[key] for s in t.sizes]
    assert travel == sorted(travel) and len(set(travel)) == len(travel)
    assert [x.size for x in template_series(parse_settings("gripdesign.toml", ""), name)] == list(t.sizes)


def test_centric3_sizes_have_the_pzn_plus_strokes_per_jaw():
    strokes = {s: load_template("centric3", size=s).spec.travel for s in load_template("centric3").sizes}
    assert strokes == {"40": 2.5, "50": 4.0, "64": 6.0, "80": 8.0, "100": 10.0, "125": 13.0}
    assert load_template("centric3", size="100").params() == load_template("centric3").params()


def test_palm3_slides_push_with_the_force_of_two_pistons_at_six_bar():
    for size in load_template("palm3").sizes:
        t = load_template("palm3", size=size)
        bore = float(size)
        assert t.spec.actuator == "pneumatic" and not t.spec.equal_forces
        assert t.spec.force_max == pytest.approx(2 * math.pi / 4 * bore ** 2 * 0.6, rel=0.01)
        assert 0 < t.spec.force_min < t.spec.force_max


def test_a_project_pins_a_size_and_export_can_pin_another():
    st_ = parse_settings("gripdesign.toml", '[template.centric3]\nsize = "64"\npad_radius_mm = 4.5\n')
    series = template_series(st_, "centric3")
    assert [t.size for t in series] == ["64"] and series[0].spec.pad_radius == 4.5
    assert series[0].overridden == ("pad_radius_mm",)
    assert [t.size for t in template_series(st_, "centric3", size="80")] == ["80"]
    with pytest.raises(GripError, match=r"size = '63' is not a size of centric3 \(sizes: 40, 50, 64, 80, 100, 125\)"):
        template_series(parse_settings("gripdesign.toml", '[template.centric3]\nsize = "63"\n'), "centric3")
    with pytest.raises(GripError, match=r"unknown size '7' of template palm3"):
        template_series(st_, "palm3", size="7")


def test_sizes_an_override_does_not_fit_are_left_out():
    # a 5 mm approach stroke needs 5.5 mm of jaw stroke: sizes 40 and 50 cannot take it
    st_ = parse_settings("gripdesign.toml", "[template.centric3]\nstroke_mm = 5.0\n")
    assert [t.size for t in template_series(st_, "centric3")] == ["64", "80", "100", "125"]
    st_ = parse_settings("gripdesign.toml", "[template.centric3]\nstroke_mm = 14.0\n")
    with pytest.raises(GripError, match="exceeds what the gripper allows"):
        template_series(st_, "centric3")


def test_project_templates_order_and_override():
    assert project_templates(parse_settings("gripdesign.toml", "")) == ["centric3", "palm3"]
    assert project_templates(parse_settings("gripdesign.toml", '[gripper]\ntemplates = ["palm3"]\n')) == ["palm3"]
    st_ = parse_settings("gripdesign.toml", '[gripper]\ntemplates = ["palm3", "centric3"]\ntemplate = "centric3"\n')
    assert project_templates(st_) == ["centric3"]
    with pytest.raises(GripError, match="unknown template 'jaws9' in the gripper settings"):
        project_templates(parse_settings("gripdesign.toml", '[gripper]\ntemplates = ["palm3", "jaws9"]\n'))
    for bad in ('[]', '["palm3", "palm3"]', '"palm3"', '[1]'):
        with pytest.raises(GripError, match="gripper.templates must be a non-empty list of distinct names"):
            parse_settings("gripdesign.toml", f"[gripper]\ntemplates = {bad}\n")


def test_actuator_is_checked_and_overridable():
    assert load_template("palm3", {"actuator": "position"}).spec.actuator == "position"
    with pytest.raises(GripError, match=r"actuator must be one of 'pneumatic', 'position', got 'hydraulic'"):
        load_template("palm3", {"actuator": "hydraulic"})
    with pytest.raises(GripError, match=r"actuator must be one of 'position', got 'pneumatic'"):
        load_template("centric3", {"actuator": "pneumatic"})
    with pytest.raises(GripError, match="slide_force_min_n must not exceed slide_force_n"):
        load_template("palm3", {"slide_force_min_n": 200.0})


def test_centric3_is_a_three_jaw_centric_gripper():
    t = load_template("centric3")
    s = t.spec
    assert t.kind == "centric" and s.palm is None and not s.free_directions
    assert s.jaw_phase == pytest.approx(math.radians(t.params()["jaw_phase_deg"]), abs=1e-15)
    assert s.stroke + t.params()["grip_reserve_mm"] <= t.params()["gripper_stroke_mm"]
    assert s.bolt_count >= 1 and s.pad_radius > 0 and s.pad_thickness > 0 and s.clearance >= 0


def test_palm3_has_an_iso_9409_1_50_4_m6_flange_and_a_slide_per_finger():
    t = load_template("palm3")
    s = t.spec
    assert s.kind == "palm" and s.free_directions and not s.synchronized
    assert s.palm.flange_pcd == 50.0 and s.palm.flange_bolts == 4
    assert 6.0 < s.palm.flange_hole < 7.0  # M6 clearance
    # the fingers' mount blocks ride on the slides' carriages, on the palm top
    assert s.base_z == s.palm.thickness + s.slide.height
    assert s.travel == s.slide.stroke == t.params()["slide_stroke_mm"]
    assert s.stroke + s.grip_reserve <= s.travel
    assert s.block_length + s.slide.stroke <= s.slide.length
    assert s.pad_radius <= s.pad_radius_max


def test_overrides_apply_and_are_listed():
    t = load_template("centric3", {"pad_radius_mm": 6.5, "carve": False})
    assert t.spec.pad_radius == 6.5 and t.spec.carve is False
    assert t.overridden == ("pad_radius_mm", "carve")
    rows = {r["name"]: r for r in t.rows()}
    assert rows["pad_radius_mm"]["value"] == 6.5 and rows["pad_radius_mm"]["default"] == 5.0
    assert rows["pad_radius_mm"]["unit"] == "mm" and rows["pad_radius_mm"]["min"] == 0.5


def test_template_from_project_settings():
    text = '[gripper]\ntemplate = "palm3"\n\n[template.palm3]\nstroke_mm = 2.0\n\n[template.centric3]\nstroke_mm = 3.0\n'
    st_ = parse_settings("gripdesign.toml", text)
    t = template_for(st_)
    assert t.name == "palm3" and t.spec.stroke == 2.0
    assert template_for(st_, "centric3").spec.stroke == 3.0
    assert [x.spec.stroke for x in all_templates(st_)] == [3.0, 2.0]


@pytest.mark.parametrize("overrides, words", [
    ({"pad_radius_mm": -1.0}, ["pad_radius_mm = -1.0", "out of range", "[0.5, 100] mm"]),
    ({"stroke_mm": 12.0}, ["exceeds what the gripper allows", "gripper_stroke_mm = 10"]),
    ({"pad_radius_mm": "big"}, ["pad_radius_mm must be a number", "'big'"]),
    ({"bolt_count": 2.5}, ["bolt_count must be an integer"]),
    ({"carve": 1}, ["carve must be true or false"]),
    ({"pad_radius": 3.0}, ["unknown parameter 'pad_radius'"]),
    ({"clearance_mm": float("nan")}, ["clearance_mm = nan", "out of range"]),
    ({"bolt_pitch_mm": 40.0}, ["bolt holes span 46.4 mm", "block_length_mm = 30"]),
    ({"beam_width_mm": 20.0}, ["beam_width_mm must not exceed block_width_mm"]),
    ({"stroke_mm": "__import__('os').system('true')"}, ["stroke_mm must be a number"]),
])
def test_bad_override_is_one_clear_line(overrides, words):
    with pytest.raises(GripError) as err:
        load_template("centric3", overrides, origin="proj/gripdesign.toml")
    text = str(err.value)
    assert "\n" not in text and text.startswith("proj/gripdesign.toml: [template.centric3]")
    for w in words:
        assert w in text


def test_palm_rules():
    with pytest.raises(GripError, match="exceeds what the slides allow"):
        load_template("palm3", {"stroke_mm": 25.0})
    with pytest.raises(GripError, match="the carriage must stay on the slide"):
        load_template("palm3", {"slide_length_mm": 40.0})
    with pytest.raises(GripError, match="flange bolt circle does not fit"):
        load_template("palm3", {"palm_radius_mm": 28.0})
    with pytest.raises(GripError, match="unknown parameter 'jaw_radius_mm'"):
        load_template("palm3", {"jaw_radius_mm": 40.0})  # the feet sit where the fingers need them
    with pytest.raises(GripError, match="pad_radius_mm must not exceed pad_radius_max_mm"):
        load_template("palm3", {"pad_radius_mm": 14.0})


def test_unknown_template_names_the_known_ones():
    with pytest.raises(GripError, match=r"unknown template 'jaws9' \(known: centric3, palm3\)"):
        load_template("jaws9")
    st_ = parse_settings("gripdesign.toml", '[gripper]\ntemplate = "jaws9"\n')
    with pytest.raises(GripError, match="unknown template 'jaws9'"):
        template_for(st_)
    st_ = parse_settings("gripdesign.toml", "[template.jaws9]\nstroke_mm = 1.0\n")
    with pytest.raises(GripError, match=r"\[template.jaws9\]: unknown template"):
        template_for(st_, "centric3", origin="gripdesign.toml")


@settings(max_examples=40, deadline=None, derandomize=True)
@given(st.floats(min_value=-200.0, max_value=200.0, allow_nan=False))
def test_pad_radius_range_is_enforced_exactly(value):
    ok = 0.5 <= value <= 100.0 and value > 0.5  # contact_tol_mm (0.5) must stay below the radius
    over = {"pad_radius_mm": value, "pad_radius_max_mm": 100.0}
    if ok:
        assert load_template("centric3", over).spec.pad_radius == value
    else:
        with pytest.raises(GripError):
            load_template("centric3", over)
