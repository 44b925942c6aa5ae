"""Headless checks of the GripDesign addon, run by `freecadcmd` (tests/test_freecad.py).

Uses the TEST DOUBLE tests/freecad/fake_gripdesign.py as the gripdesign
executable ($GRIPDESIGN_EXE), so it checks the addon's own work: what it
sends to the CLI, how it reads the CLI's answers, where it places fingers.
Environment: FC_TEST_DIR (this folder), FC_TEST_WORK (a scratch folder),
FAKE_GRIPDESIGN_LOG (the fake's call log), FC_TEST_RESULT.
"""
import contextlib
import math
import os
import sys

sys.path.insert(0, os.environ["FC_TEST_DIR"])

import FreeCAD  # noqa: E402
import Part  # noqa: E402

import fake_gripdesign as fake  # noqa: E402
from fc_harness import close, log_calls, run  # noqa: E402

from GripDesign import GripDesignError, api, runner, transforms  # noqa: E402

WORK = os.environ["FC_TEST_WORK"]
LOG = os.environ["FAKE_GRIPDESIGN_LOG"]
FAKE = os.environ["GRIPDESIGN_EXE"]
_count = [0]


@contextlib.contextmanager
def env(**values):
    old = {k: os.environ.get(k) for k in values}
    for k, v in values.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def new_project():
    _count[0] += 1
    return api.init_project(os.path.join(WORK, "proj%d" % _count[0]))


def raises(fn, *needles):
    try:
        fn()
    except GripDesignError as exc:
        msg = str(exc)
        assert "\n" not in msg, "message is not one line: %r" % msg
        for n in needles:
            assert n in msg, "%r not in %r" % (n, msg)
        return msg
    raise AssertionError("no GripDesignError raised")


def three_solids(name):
    """A document with a placed box, a placed cylinder and a boolean (box minus cylinder)."""
    doc = FreeCAD.newDocument(name)
    box = doc.addObject("Part::Box", "Box")
    box.Length, box.Width, box.Height = 40, 30, 20
    box.Label = "Box #1"
    box.Placement = FreeCAD.Placement(FreeCAD.Vector(5, -7, 3), FreeCAD.Rotation(FreeCAD.Vector(1, 2, 3), 35))
    cyl = doc.addObject("Part::Cylinder", "Cyl")
    cyl.Radius, cyl.Height = 12, 35
    cyl.Label = "Cyl/2"
    cyl.Placement = FreeCAD.Placement(FreeCAD.Vector(100, 20, -4), FreeCAD.Rotation(FreeCAD.Vector(0, 1, 0), -50))
    base = doc.addObject("Part::Box", "Base")
    base.Length, base.Width, base.Height = 30, 30, 30
    hole = doc.addObject("Part::Cylinder", "Hole")
    hole.Radius, hole.Height = 6, 40
    hole.Placement = FreeCAD.Placement(FreeCAD.Vector(15, 15, -5), FreeCAD.Rotation())
    cut = doc.addObject("Part::Cut", "Cut")
    cut.Base, cut.Tool = base, hole
    cut.Placement = FreeCAD.Placement(FreeCAD.Vector(-60, 0, 0), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 90))
    doc.recompute()
    return doc, box, cyl, cut


def calls_since(n, command):
    return [c for c in log_calls(LOG)[n:] if c[0] == command]


# ---------------------------------------------------------------- tests

def test_addon_loaded_from_mod_folder():
    import GripDesign
    import GripDesign.commands as commands

    assert not FreeCAD.GuiUp
    mod = os.path.join(FreeCAD.getUserAppDataDir(), "Mod", "GripDesign")
    assert os.path.islink(mod), mod
    assert mod in sys.path or mod + "/" in sys.path, "FreeCAD did not load the addon from " + mod
    assert os.path.realpath(GripDesign.PACKAGE_DIR) == os.path.realpath(os.path.join(mod, "GripDesign"))
    assert os.path.isfile(GripDesign.WORKBENCH_ICON)
    assert set(commands.COMMANDS) == {"GripDesign_Project", "GripDesign_AddParts", "GripDesign_Solve",
                                      "GripDesign_InsertDesign", "GripDesign_SetExecutable"}


def test_package_xml_is_valid_metadata():
    import GripDesign

    md = FreeCAD.Metadata(os.path.join(GripDesign.ADDON_DIR, "package.xml"))
    assert md.Name == "GripDesign"
    (wb,) = md.Content["workbench"]
    assert wb.Classname == "GripDesignWorkbench"
    assert os.path.isfile(os.path.join(GripDesign.ADDON_DIR, wb.Icon))


def test_part_names_are_plain_file_names():
    assert api.part_name("Bracket #2 (left)") == "Bracket_2_left"
    assert api.part_name("Cyl/2") == "Cyl_2"
    assert api.part_name("..//..") == "part"
    assert api.part_name("Überteil") == "Uberteil"
    assert api.part_name("零件") == "part"
    assert len(api.part_name("x" * 300)) == 64


def test_add_parts_sends_each_solid_in_its_local_frame():
    project = new_project()
    doc, box, cyl, cut = three_solids("AddParts")
    n = len(log_calls(LOG))
    names = api.add_parts(doc, [box, "Cyl", cut], project, contacts=60)
    assert names == ["Box_1", "Cyl_2", "Cut"], names
    calls = calls_since(n, "add-part")
    assert len(calls) == 3
    for call, name in zip(calls, names):
        assert call[1].endswith(name + ".stl"), call
        for flag in (["-p", project], ["--name", name], ["--contacts", "60"]):
            i = call.index(flag[0])
            assert call[i:i + 2] == flag, call
        assert "--json" in call
    parts = fake.load_parts(project)
    assert [p["name"] for p in parts] == names
    assert [getattr(o, api.PART_PROPERTY) for o in (box, cyl, cut)] == names
    assert all(getattr(o, api.PROJECT_PROPERTY) == project for o in (box, cyl, cut))


def test_add_parts_reports_local_bounds():
    project = new_project()
    doc, box, cyl, cut = three_solids("Bounds")
    infos = []
    real_parse = runner.parse_json

    def spy(done, what):
        infos.append(real_parse(done, what))
        return infos[-1]

    runner.parse_json = spy
    try:
        api.add_parts(doc, [box, cyl, cut], project, deflection=0.1)
    finally:
        runner.parse_json = real_parse
    b, c, k = infos
    close(b["bounds_min"] + b["bounds_max"], [0, 0, 0, 40, 30, 20], 1e-4, "box bounds")
    close(c["bounds_min"] + c["bounds_max"], [-12, -12, 0, 12, 12, 35], 0.1 + 1e-4, "cylinder bounds")
    close(k["bounds_min"] + k["bounds_max"], [0, 0, 0, 30, 30, 30], 1e-4, "cut bounds")
    assert b["n_faces"] == 12 and c["n_faces"] > 100 and k["n_faces"] > 12


def test_add_parts_unique_names_and_step():
    project = new_project()
    doc = FreeCAD.newDocument("Twins")
    a = doc.addObject("Part::Box", "A")
    a.Label = "A b"
    b = doc.addObject("Part::Sphere", "B")
    b.Label = "A_b"
    doc.recompute()
    n = len(log_calls(LOG))
    assert api.add_parts(doc, [a, b], project, file_format="step") == ["A_b", "A_b_2"]
    calls = calls_since(n, "add-part")
    assert [os.path.basename(c[1]) for c in calls] == ["A_b.step", "A_b_2.step"]
    assert "--contacts" not in calls[0]


def test_add_parts_refuses_what_is_not_one_solid():
    project = new_project()
    doc = FreeCAD.newDocument("Faces")
    face = doc.addObject("Part::Feature", "Face")
    face.Shape = Part.makeBox(10, 10, 10).Faces[0]
    face.Label = "Flat"
    two = doc.addObject("Part::Feature", "Two")
    two.Shape = Part.makeCompound([Part.makeBox(5, 5, 5), Part.makeSphere(3, FreeCAD.Vector(20, 0, 0))])
    doc.recompute()
    box = doc.addObject("Part::Box", "Fine")
    doc.recompute()
    n = len(log_calls(LOG))
    raises(lambda: api.add_parts(doc, [box, face], project), "'Flat' has 0 solids")
    assert not calls_since(n, "add-part"), "a part was added before the bad one was refused"
    raises(lambda: api.add_parts(doc, [face], project), "'Flat' has 0 solids")
    raises(lambda: api.add_parts(doc, [two], project), "has 2 solids")
    raises(lambda: api.add_parts(doc, [], project), "no solids selected")
    raises(lambda: api.add_parts(doc, ["Nope"], project), "no object named 'Nope'")


def test_solve_returns_the_cli_object():
    project = new_project()
    doc, box, cyl, cut = three_solids("Solve")
    api.add_parts(doc, [box, cyl, cut], project)
    result = api.solve(project)
    assert [d["id"] for d in result["designs"]] == [1, 2]
    assert [p["part"] for p in result["designs"][0]["parts"]] == ["Box_1", "Cyl_2", "Cut"]
    assert result["partial"] == [] and result["cover"] == []


def expected_doc_point(part_plc, rows, x_g):
    """P_part * T^-1 * x_g, with T^-1 = (R^T, -R^T t) written out by hand."""
    r = [row[:3] for row in rows[:3]]
    t = [rows[i][3] for i in range(3)]
    d = [x_g[i] - t[i] for i in range(3)]
    x_p = FreeCAD.Vector(*[sum(r[k][i] * d[k] for k in range(3)) for i in range(3)])
    return part_plc.multVec(x_p)


def box_corners(lo, hi):
    return [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]


def check_fingers(fingers, part_plc, rows):
    for k, finger in enumerate(fingers, 1):
        assert finger.TypeId == "Part::Feature"
        shape = finger.Shape
        assert shape.ShapeType == "Solid" and shape.isValid(), (k, shape.ShapeType)
        lo, hi = fake.finger_box(k)
        close(shape.Volume, 8 * 8 * (50 + 5 * k), 1e-6, "finger %d volume" % k)
        verts = [v.Point for v in shape.Vertexes]
        for corner in box_corners(lo, hi):
            want = expected_doc_point(part_plc, rows, corner)
            gap = min((v - want).Length for v in verts)
            assert gap < 1e-6, "finger %d corner %r is %g mm off" % (k, corner, gap)


def test_insert_design_places_fingers_around_the_part():
    project = new_project()
    doc, box, cyl, cut = three_solids("Insert")
    api.add_parts(doc, [box, cyl, cut], project)
    design = api.solve(project)["designs"][0]
    assert api.first_buildable(design) == "palm3" and api.buildable_text(design) == "palm3 8"
    n_before, n_calls = len(doc.Objects), len(log_calls(LOG))
    objs = api.insert_design(doc, project, design["id"], "Cyl_2", design=design)
    (export,) = calls_since(n_calls, "export")
    assert export[export.index("--template") + 1] == "palm3", export  # the design's first buildable template
    assert objs[0].Template == "palm3" and objs[0].TemplateSize == "8"
    assert len(objs) == 4 and len(doc.Objects) == n_before + 4
    group, fingers = objs[0], objs[1:]
    assert group.TypeId == "App::DocumentObjectGroup"
    assert list(group.Group) == fingers
    rows = fake.canned_transform(1)  # Cyl_2 is the fake's second part
    check_fingers(fingers, cyl.Placement, rows)
    grip = transforms.gripper_placement(cyl.Placement, rows)
    assert transforms.max_abs_diff(group.GripperPlacement, grip) < 1e-9
    for k, f in enumerate(fingers, 1):
        assert f.FingerIndex == k and f.DesignId == 1 and f.PartName == "Cyl_2"
        assert f.ContactId == design["parts"][1]["contacts"][k - 1]
        close(f.VerifiedQ, 0.31, 1e-12, "verified q from design.json")
    assert group.DesignId == 1 and group.Project == project
    close(group.WorstQ, design["worst_q"], 1e-12, "worst q")
    for name in api.FEATURE_NAMES:
        close(getattr(group, name), design["features"][name], 1e-12, name)
    assert group.getGroupOfProperty("gamma1") == "Features"


def test_insert_design_uses_the_global_placement():
    project = new_project()
    doc = FreeCAD.newDocument("Container")
    holder = doc.addObject("App::Part", "Holder")
    holder.Placement = FreeCAD.Placement(FreeCAD.Vector(0, 50, 10), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 45))
    box = doc.addObject("Part::Box", "Inner")
    holder.addObject(box)
    box.Placement = FreeCAD.Placement(FreeCAD.Vector(3, 4, 5), FreeCAD.Rotation(FreeCAD.Vector(1, 0, 0), 20))
    doc.recompute()
    api.add_parts(doc, [box], project)
    n = len(log_calls(LOG))
    objs = api.insert_design(doc, project, 2, box, force=True)  # by object, no solve result
    (export,) = calls_since(n, "export")
    assert export[:2] == ["export", "2"] and "--force" in export and "--template" not in export
    glob = holder.Placement.multiply(box.Placement)
    assert transforms.max_abs_diff(box.getGlobalPlacement(), glob) < 1e-9
    check_fingers(objs[1:], glob, fake.canned_transform(0))
    close(objs[0].WorstQ, 0.3, 1e-12, "worst q = min verified q of design.json")
    assert "gamma1" not in objs[0].PropertiesList  # no features without the solve result


def test_cli_errors_become_one_line():
    project = new_project()
    doc, box, cyl, cut = three_solids("Errors")
    with env(FAKE_GRIPDESIGN_FAIL="add-part"):
        raises(lambda: api.add_parts(doc, [box], project),
               "gripdesign add-part failed: part mesh is open (12 boundary edges)")
    assert api.PART_PROPERTY not in box.PropertiesList  # nothing stamped on failure
    raises(lambda: api.solve(project), "gripdesign solve failed: the project has no parts")
    api.add_parts(doc, [box], project)
    raises(lambda: api.insert_design(doc, project, 99, box), "gripdesign export failed: unknown design id 99")
    raises(lambda: api.insert_design(doc, project, 1, "Ghost"), "no object in document Errors is part 'Ghost'")
    raises(lambda: api.insert_design(doc, project, 1, cyl), "design 1 has no part 'Cyl_2' (it has: Box_1)")
    raises(lambda: api.solve(os.path.join(WORK, "nowhere")), "not a gripdesign project")
    raises(lambda: api.solve(""), "no gripdesign project chosen")
    usage = ("Usage: gripdesign [OPTIONS] COMMAND [ARGS]...\nTry 'gripdesign -h' for help.\n"
             "\u256d\u2500 Error \u2500\u2500\u256e\n"
             "\u2502 No such command 'solve'.   \u2502\n\u2570\u2500\u2500\u256f\n")
    assert runner.error_line(runner.Completed(["x"], 2, "", usage)) == "No such command 'solve'."
    assert runner.error_line(runner.Completed(["x"], 1, "", "")) == "exited with code 1 and no message"


def test_missing_executable_is_a_clear_message():
    project = new_project()
    prefs = runner.preferences()
    with env(GRIPDESIGN_EXE="/nonexistent/gripdesign"):
        raises(lambda: api.solve(project), "'/nonexistent/gripdesign' (from environment variable GRIPDESIGN_EXE)",
               "does not exist")
        prefs.SetString(runner.PREF_KEY, FAKE)  # the preference wins over the variable
        try:
            assert runner.find_executable() == os.path.abspath(FAKE)
        finally:
            prefs.RemString(runner.PREF_KEY)
    with env(GRIPDESIGN_EXE=None, PATH=os.path.join(WORK, "empty-bin")):
        raises(lambda: api.solve(project), "gripdesign executable not found", "GRIPDESIGN_EXE",
               "Mod/GripDesign key Executable")


def test_transforms_must_be_rigid():
    good = fake.canned_transform(2)
    transforms.check_rigid(good)
    scaled = [[2 * v for v in r[:3]] + [r[3]] for r in good[:3]] + [good[3]]
    mirrored = [[-v for v in good[0][:3]] + [good[0][3]]] + good[1:]
    raises(lambda: transforms.check_rigid(scaled), "not rigid")
    raises(lambda: transforms.check_rigid(mirrored), "reflection")
    raises(lambda: transforms.check_rigid(good[:3]), "not a 4x4")
    raises(lambda: transforms.check_rigid([r[:] for r in good[:3]] + [[0, 0, 1, 1]]), "last row")
    raises(lambda: transforms.check_rigid([[math.nan] * 4] * 4), "non-finite")
    plc = transforms.placement(good)
    close(plc.toMatrix().A, [v for r in good for v in r], 1e-12, "placement round trip")


run([
    test_addon_loaded_from_mod_folder,
    test_package_xml_is_valid_metadata,
    test_part_names_are_plain_file_names,
    test_add_parts_sends_each_solid_in_its_local_frame,
    test_add_parts_reports_local_bounds,
    test_add_parts_unique_names_and_step,
    test_add_parts_refuses_what_is_not_one_solid,
    test_solve_returns_the_cli_object,
    test_insert_design_places_fingers_around_the_part,
    test_insert_design_uses_the_global_placement,
    test_cli_errors_become_one_line,
    test_missing_executable_is_a_clear_message,
    test_transforms_must_be_rigid,
])
