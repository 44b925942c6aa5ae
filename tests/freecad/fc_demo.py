"""The demo's best design inserted around the handset, in FreeCAD (tests/test_demo.py).

As a user would: the handset STL is imported into a new document as a solid (Mesh ->
shape -> solid, labelled phone_handset, moved somewhere), the demo project's designs are
listed (`gripdesign designs`), the best one is inserted around it with the REAL CLI, and
the fingers, the gripper body (palm and slides, or housing and base jaws) and the STEP
export of the group are checked (fc_design_checks; the STEP is read back with cascadio by
the test).  Under the GUI (xvfb-run freecad) it also writes a screenshot of the 3D view
to $FC_DEMO_SHOT and checks it shows the gripper.  Environment: FC_TEST_DIR, FC_TEST_WORK,
FC_TEST_RESULT, GRIPDESIGN_EXE, FC_DEMO_PROJECT (the demo's project folder), FC_DEMO_HANDSET
(phone_handset.stl), FC_DEMO_SHOT (optional), FC_DEMO_SIMULATED ("1": the demo ran its
physics check, so the inserted design must carry it).
"""
import json
import os
import sys
import time

sys.path.insert(0, os.environ["FC_TEST_DIR"])

import FreeCAD  # noqa: E402

from fc_design_checks import (FINGER_PIXELS, check_design, fingers_in_picture, look_at_the_grasp,  # noqa: E402
                              shown_pixels)
from fc_harness import record_step, run  # noqa: E402

from GripDesign import api, insert  # noqa: E402

WORK = os.environ["FC_TEST_WORK"]
PROJECT = os.environ["FC_DEMO_PROJECT"]
SHOT = os.environ.get("FC_DEMO_SHOT")
state = {}


def check_simulation(made, best, data, simulated):
    """The demo simulated its export (gripdesign simulate's stored rows): the group and every
    finger carry that physics check's verdict and one line per part; without it, nothing."""
    runs = [r for r in best.get("simulations") or [] if r["template"] == data["template"]["name"]]
    assert bool(runs) == simulated, (simulated, best.get("simulations"))
    for obj in made:
        if not simulated:
            assert "SimulationHolds" not in obj.PropertiesList, obj.Label
            continue
        assert obj.SimulationHolds is runs[-1]["holds"] and obj.SimulationTemplate == data["template"]["name"]
        lines = list(obj.SimulationResults)
        for part in runs[-1]["parts"]:
            assert any(line.startswith(part["part"] + ": " + ("holds" if part["holds"] else "FAILS"))
                       for line in lines), (part, lines)

def test_insert_the_best_design_around_the_handset():
    doc = FreeCAD.newDocument("Demo")
    handset = doc.addObject("Part::Feature", "Handset")
    handset.Shape = insert.mesh_solid(os.environ["FC_DEMO_HANDSET"], refine=False)
    handset.Label = "phone_handset"
    handset.Placement = FreeCAD.Placement(FreeCAD.Vector(200, -50, 30), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 35))
    doc.recompute()
    best = api.designs(PROJECT)["designs"][0]
    assert api.first_buildable(best), best.get("buildable")  # the demo's best design is buildable
    out = os.path.join(WORK, "demo_export")
    start = time.monotonic()
    made = api.insert_design(doc, PROJECT, best["id"], handset, design=best, out_dir=out)
    state["insert_s"] = time.monotonic() - start
    with open(os.path.join(out, "design.json")) as fh:
        data = json.load(fh)
    group = made[0]
    assert group.Template == data["template"]["name"] and group.Buildable
    solids = check_design(made, data, out, group.GripperPlacement.toMatrix(), handset, "phone_handset")
    kinds = [o.Piece for o in solids[3:]]
    assert kinds in (["palm", "slide", "slide", "slide"], ["base jaw", "base jaw", "base jaw", "housing"]), kinds
    check_simulation(made, best, data, os.environ.get("FC_DEMO_SIMULATED") == "1")
    step = api.export_step(group, os.path.join(WORK, "demo_design.step"))
    record_step(step, [o.Shape.Volume for o in solids])
    state.update(doc=doc, group=group, handset=handset, data=data)
    print("inserted design %d (%s size %s) in %.1f s" % (best["id"], group.Template, group.TemplateSize,
                                                           state["insert_s"]))


def test_the_3d_view_shows_the_gripper_around_the_handset():
    import FreeCADGui as Gui
    from PySide import QtGui

    state["handset"].ViewObject.ShapeColor = (0.47, 0.63, 0.82)
    state["handset"].ViewObject.DisplayMode = "Shaded"  # the part's own triangles are not the point
    view = Gui.getDocument(state["doc"].Name).activeView()
    look_at_the_grasp(view, state["group"].GripperPlacement)
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        QtGui.QApplication.processEvents()
    path = SHOT or os.path.join(WORK, "demo_design.png")
    view.saveImage(path, 1200, 760, "White")
    shown, _ = shown_pixels(path)
    assert shown > 0.05 * (300 * 190), shown
    assert fingers_in_picture(path) >= 2, "the fingers are not in the picture"  # one may hide behind the handset
    finger = state["group"].Group[0]  # a close look at finger 1 from outside the gripper: its faces and edges
    state["handset"].ViewObject.Transparency = 60
    outside = state["data"]["jaws"][0]["azimuth_deg"] + 180.0 + 35.0  # toward the gripper axis, a quarter turned
    look_at_the_grasp(view, state["group"].GripperPlacement, outside, 25.0)
    Gui.Selection.clearSelection()
    Gui.Selection.addSelection(finger)
    Gui.SendMsgToActiveView("ViewSelection")
    Gui.Selection.clearSelection()
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        QtGui.QApplication.processEvents()
    close_up = os.path.splitext(path)[0] + "_finger.png"
    view.saveImage(close_up, 800, 760, "White")
    shown, finger_1 = shown_pixels(close_up, FINGER_PIXELS[0])
    assert finger_1 > 0.02 * (200 * 190), finger_1  # finger 1 fills the picture


def test_the_designs_panel_previews_a_picked_design():
    import FreeCADGui as Gui
    from PySide import QtGui

    from GripDesign import commands

    commands.RESULTS[PROJECT] = api.designs(PROJECT)
    Gui.Selection.clearSelection()
    Gui.Selection.addSelection(state["handset"])
    panel = commands.show_panel(PROJECT)
    assert panel.part_box.currentText() == "phone_handset"
    physics = panel.table.item(0, 3).text()  # the demo's physics check of its best design
    assert physics == api.physics_text(panel.designs[0]) and (physics != "-") == (os.environ.get("FC_DEMO_SIMULATED") == "1")
    row = min(1, panel.table.rowCount() - 1)
    panel.table.selectRow(row)  # the user picks a design: exported and drawn around the handset
    QtGui.QApplication.processEvents()
    design, _ = panel.chosen()
    assert panel.preview.shown() and panel.preview.triangles > 1000, panel.preview.triangles
    assert panel.preview.files[:3] == ["finger_1.stl", "finger_2.stl", "finger_3.stl"], panel.preview.files
    assert not panel.picture.pixmap().isNull()  # the export's picture of the grasp
    Gui.Selection.clearSelection()  # (a selected solid is drawn green)
    for obj in state["doc"].Objects:  # only the handset and the preview in view
        if obj is not state["handset"] and obj.ViewObject is not None:
            obj.ViewObject.Visibility = False
    view = Gui.getDocument(state["doc"].Name).activeView()
    look_at_the_grasp(view, state["group"].GripperPlacement)
    path = os.path.join(WORK, "demo_preview.png")
    view.saveImage(path, 900, 600, "White")
    assert fingers_in_picture(path) >= 2, "the preview's fingers are not in the 3D view"
    n = len(state["doc"].Objects)
    panel.reject()
    assert not panel.preview.shown() and len(state["doc"].Objects) == n
    state["preview_design"] = design["id"]


run([test_insert_the_best_design_around_the_handset]
    + ([test_the_3d_view_shows_the_gripper_around_the_handset, test_the_designs_panel_previews_a_picked_design]
       if FreeCAD.GuiUp else []))
