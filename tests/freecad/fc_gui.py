"""GUI checks of the GripDesign workbench, run by `xvfb-run freecad` (tests/test_freecad.py).

Drives the real workbench commands with the TEST DOUBLE
tests/freecad/fake_gripdesign.py as the gripdesign executable.  File and
question dialogs are replaced by canned answers (commands.ask_directory /
commands.confirm); everything else (QProcess runs, progress dialog, task
panel, report view) is FreeCAD's own.
Environment as for fc_headless.py.
"""
import contextlib
import os
import re
import sys
import time

sys.path.insert(0, os.environ["FC_TEST_DIR"])

import FreeCAD  # noqa: E402
import FreeCADGui as Gui  # noqa: E402
from PySide import QtCore, QtGui  # noqa: E402

from fc_harness import log_calls, run  # noqa: E402

WORK = os.environ["FC_TEST_WORK"]
LOG = os.environ["FAKE_GRIPDESIGN_LOG"]
state = {}


@contextlib.contextmanager
def env(**values):
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def pump(seconds=0.05):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        QtGui.QApplication.processEvents()


def report_text():
    pump()
    view = Gui.getMainWindow().findChild(QtGui.QTextEdit, "Report view")
    return view.toPlainText()


def new_report_lines(before):
    """Report view lines added since `before`, without FreeCAD's 'HH:MM:SS  ' stamps."""
    lines = report_text()[len(before):].splitlines()
    return [re.sub(r"^\d\d:\d\d:\d\d\s+", "", ln) for ln in lines if ln.strip()]


def commands():
    from GripDesign import commands as c

    return c


def make_doc():
    doc = FreeCAD.newDocument("GuiParts")
    box = doc.addObject("Part::Box", "Box")
    box.Placement = FreeCAD.Placement(FreeCAD.Vector(10, 0, 0), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 30))
    cyl = doc.addObject("Part::Cylinder", "Cyl")
    cyl.Label = "Cyl/2"
    cone = doc.addObject("Part::Cone", "Cone")
    doc.recompute()
    return doc, box, cyl, cone


# ---------------------------------------------------------------- tests

def test_workbench_loads_with_its_commands():
    assert FreeCAD.GuiUp
    startup = report_text()
    assert "GripDesign" not in startup and "Traceback" not in startup, startup[-2000:]
    assert "GripDesignWorkbench" in Gui.listWorkbenches()
    Gui.activateWorkbench("GripDesignWorkbench")
    pump()
    assert Gui.activeWorkbench().__class__.__name__ == "GripDesignWorkbench"
    names = set(commands().COMMANDS)
    assert names <= set(Gui.listCommands())
    bar = Gui.getMainWindow().findChild(QtGui.QToolBar, "GripDesign")
    assert bar is not None and len(bar.actions()) == len(commands().TOOLBAR)
    after = report_text()[len(startup):]
    assert "Traceback" not in after and "rror" not in after, after


def test_project_command_creates_a_project():
    c = commands()
    folder = os.path.join(WORK, "gui-project")
    asked = []
    c.ask_directory = lambda title, start: folder
    c.confirm = lambda question: asked.append(question) or True
    Gui.runCommand("GripDesign_Project")
    assert os.path.isfile(os.path.join(folder, "gripdesign.toml"))
    assert asked and folder in asked[0]
    assert c.current_project() == folder
    assert any(call[:2] == ["init", folder] for call in log_calls(LOG))
    state["project"] = folder


def test_add_parts_command_adds_the_selection():
    c = commands()
    doc, box, cyl, cone = make_doc()
    state.update(doc=doc, box=box, cyl=cyl, cone=cone)
    c.preferences().SetInt(c.CONTACTS_KEY, 60)
    Gui.Selection.clearSelection()
    for obj in (box, cyl, cone):
        Gui.Selection.addSelection(obj)
    n = len(log_calls(LOG))
    before = report_text()
    Gui.runCommand("GripDesign_AddParts")
    adds = [call for call in log_calls(LOG)[n:] if call[0] == "add-part"]
    assert len(adds) == 3 and all(call[call.index("--contacts") + 1] == "60" for call in adds)
    assert [o.GripDesignPart for o in (box, cyl, cone)] == ["Box", "Cyl_2", "Cone"]
    assert any("GripDesign: added Box, Cyl_2, Cone" in ln for ln in new_report_lines(before))


def test_solve_command_lists_designs_and_inserts_one():
    c = commands()
    doc, cyl = state["doc"], state["cyl"]
    Gui.Selection.clearSelection()
    Gui.Selection.addSelection(cyl)
    Gui.runCommand("GripDesign_Solve")
    pump()
    panel = c.LAST_PANEL
    assert Gui.Control.activeDialog() and panel is not None
    assert panel.table.rowCount() == 2 and panel.table.columnCount() == 7
    assert panel.table.item(0, 0).text() == "1" and panel.table.item(0, 1).text() == "0.310"
    heads = [panel.table.horizontalHeaderItem(i).text() for i in range(3)]
    assert heads == ["Design", "Worst Q", "Buildable"], heads
    assert panel.table.item(0, 2).text() == "palm3 8"
    assert panel.table.item(1, 2).text() == "no: centric3 closing_in_cone; palm3 fingers_apart"
    assert panel.part_box.currentText() == "Cyl_2"  # the selected solid
    items = [panel.template_box.itemText(i) for i in range(panel.template_box.count())]
    assert items == [c.AUTO_TEMPLATE, "centric3", "palm3"], items
    panel.table.selectRow(1)
    panel.template_box.setCurrentIndex(items.index("centric3"))  # the user picks a template
    n_objects, n_calls = len(doc.Objects), len(log_calls(LOG))
    panel.accept()
    pump()
    assert not Gui.Control.activeDialog()
    (export,) = [call for call in log_calls(LOG)[n_calls:] if call[0] == "export"]
    assert export[1] == "2" and export[export.index("--template") + 1] == "centric3", export
    made = doc.Objects[n_objects:]
    groups = [o for o in made if o.TypeId == "App::DocumentObjectGroup"]
    assert len(groups) == 1 and groups[0].DesignId == 2 and groups[0].PartName == "Cyl_2"
    assert groups[0].Template == "centric3"
    fingers = [o for o in made if o.TypeId == "Part::Feature"]
    assert len(fingers) == 3 and all(f.Shape.isValid() and f.ViewObject.Visibility for f in fingers)


def test_insert_command_reuses_the_last_solve():
    c = commands()
    n = len(log_calls(LOG))
    Gui.runCommand("GripDesign_InsertDesign")
    pump()
    assert Gui.Control.activeDialog() and c.LAST_PANEL.table.rowCount() == 2
    assert not [call for call in log_calls(LOG)[n:] if call[0] == "solve"]
    c.LAST_PANEL.reject()
    pump()
    assert not Gui.Control.activeDialog()


def test_insert_uses_the_designs_first_buildable_template():
    c = commands()
    doc = state["doc"]
    Gui.runCommand("GripDesign_InsertDesign")
    pump()
    panel = c.LAST_PANEL
    panel.table.selectRow(0)  # design 1: palm3 builds it, centric3 does not
    assert panel.template_box.currentText() == c.AUTO_TEMPLATE
    n_objects, n_calls = len(doc.Objects), len(log_calls(LOG))
    panel.accept()
    pump()
    (export,) = [call for call in log_calls(LOG)[n_calls:] if call[0] == "export"]
    assert export[1] == "1" and export[export.index("--template") + 1] == "palm3", export
    group = next(o for o in doc.Objects[n_objects:] if o.TypeId == "App::DocumentObjectGroup")
    assert group.DesignId == 1 and group.Template == "palm3" and group.TemplateSize == "8"


def test_panel_without_designs_explains():
    c = commands()
    project = state["project"]
    c.RESULTS[project] = {"designs": [], "partial": [{"parts": ["Box"]}], "cover": [1, 2]}
    panel = c.show_panel(project)
    pump()
    assert "No design covers every part" in panel.summary.text() and "1, 2" in panel.summary.text()
    n = len(state["doc"].Objects)
    panel.accept()
    assert len(state["doc"].Objects) == n and not Gui.Control.activeDialog()
    c.RESULTS.pop(project)


def test_errors_reach_the_report_view_as_one_line():
    before = report_text()
    with env(FAKE_GRIPDESIGN_FAIL="solve"):
        Gui.runCommand("GripDesign_Solve")
    lines = new_report_lines(before)
    assert lines == ["GripDesign: gripdesign solve failed: the project has no parts"], lines
    assert not Gui.Control.activeDialog()
    before = report_text()
    Gui.Selection.addSelection(state["box"])
    with env(GRIPDESIGN_EXE="/nonexistent/gripdesign"):
        Gui.runCommand("GripDesign_AddParts")
    lines = new_report_lines(before)
    assert lines == [
        "GripDesign: gripdesign executable '/nonexistent/gripdesign' (from environment variable "
        "GRIPDESIGN_EXE) does not exist or is not executable"], lines


def test_long_run_shows_progress_and_keeps_the_gui_alive():
    seen = {"ticks": 0, "values": set(), "labels": set()}

    def tick():
        seen["ticks"] += 1
        for dlg in Gui.getMainWindow().findChildren(QtGui.QProgressDialog):
            if dlg.isVisible():
                seen["values"].add(dlg.value())
                seen["labels"].add(dlg.labelText())

    timer = QtCore.QTimer()
    timer.timeout.connect(tick)
    timer.start(50)
    try:
        with env(FAKE_GRIPDESIGN_SLEEP="2"):
            Gui.runCommand("GripDesign_Solve")
    finally:
        timer.stop()
    assert seen["ticks"] >= 3, "the event loop did not run during the CLI run: %r" % seen
    assert seen["values"] & {50, 60, 70, 80, 90}, seen["values"]
    assert any(lbl.startswith("Solving gui-project") and "working" in lbl for lbl in seen["labels"]), seen
    assert Gui.Control.activeDialog()
    commands().LAST_PANEL.reject()
    pump()


def test_cancel_stops_the_run():
    def cancel():
        for dlg in Gui.getMainWindow().findChildren(QtGui.QProgressDialog):
            if dlg.isVisible():
                dlg.canceled.emit()

    before = report_text()
    QtCore.QTimer.singleShot(400, cancel)
    with env(FAKE_GRIPDESIGN_SLEEP="20"):
        Gui.runCommand("GripDesign_Solve")
    lines = new_report_lines(before)
    assert lines == ["GripDesign: Solving gui-project: cancelled"], lines
    assert not Gui.Control.activeDialog()


run([
    test_workbench_loads_with_its_commands,
    test_project_command_creates_a_project,
    test_add_parts_command_adds_the_selection,
    test_solve_command_lists_designs_and_inserts_one,
    test_insert_command_reuses_the_last_solve,
    test_insert_uses_the_designs_first_buildable_template,
    test_panel_without_designs_explains,
    test_errors_reach_the_report_view_as_one_line,
    test_long_run_shows_progress_and_keeps_the_gui_alive,
    test_cancel_stops_the_run,
])
