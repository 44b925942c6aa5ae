"""GripDesign GUI commands and the designs task panel.

Commands (registered by ``register()``, called from the workbench):
- GripDesign_Project        choose a project folder, or create one there
- GripDesign_AddParts       add the selected solids as parts
- GripDesign_Solve          solve and list the designs in a task panel
- GripDesign_InsertDesign   open the designs panel (solving first if needed) to insert one
- GripDesign_SetExecutable  choose the gripdesign executable (preference "Executable")

They call GripDesign.api with a QProcess runner (GripDesign.progress), so
long runs show a progress dialog and the GUI keeps repainting.  A
GripDesignError becomes one line in the report view ("GripDesign: ...").
Everything that needs the GUI sits behind FreeCAD.GuiUp; the module imports
in freecadcmd.
"""
import functools
import os

import FreeCAD

from GripDesign import GripDesignError, icon
from GripDesign import api
from GripDesign.runner import PREF_KEY, preferences

if FreeCAD.GuiUp:
    import FreeCADGui as Gui
    from PySide import QtCore, QtGui

PROJECT_KEY = "Project"        # preference: the current project folder
DEFLECTION_KEY = "Deflection"  # preference: STL linear deflection (mm), default api.DEFAULT_DEFLECTION
CONTACTS_KEY = "Contacts"      # preference: contacts per part, 0 = the project's setting

#: the template choice that inserts a design with its first buildable template
AUTO_TEMPLATE = "first that builds the design"
#: last solve result per project folder (the panel and InsertDesign reuse it)
RESULTS = {}
#: the most recently shown DesignsPanel (tests inspect it)
LAST_PANEL = None


def report_error(message):
    """One clear line in the report view (and the status bar)."""
    line = " ".join(str(message).split())
    FreeCAD.Console.PrintError("GripDesign: %s\n" % line)
    if FreeCAD.GuiUp:
        Gui.getMainWindow().statusBar().showMessage("GripDesign: " + line, 10000)


def report(message):
    FreeCAD.Console.PrintMessage("GripDesign: %s\n" % message)


def guarded(fn):
    """Run a command body; a GripDesignError is reported, not raised."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except GripDesignError as exc:
            report_error(exc.message)
            return None
    return wrapper


def current_project():
    """The project folder chosen with GripDesign_Project (validated)."""
    return api.project_dir(preferences().GetString(PROJECT_KEY, ""))


def set_project(path):
    preferences().SetString(PROJECT_KEY, os.path.abspath(path))


def _runner():
    from GripDesign.progress import QtRunner

    return QtRunner()


def ask_directory(title, start):
    """A folder chosen in a dialog, or '' (module-level so scripts can replace it)."""
    return QtGui.QFileDialog.getExistingDirectory(Gui.getMainWindow(), title, start)


def confirm(question):
    """True when the user answers Yes (module-level so scripts can replace it)."""
    answer = QtGui.QMessageBox.question(Gui.getMainWindow(), "GripDesign", question,
                                        QtGui.QMessageBox.Yes | QtGui.QMessageBox.No)
    return answer == QtGui.QMessageBox.Yes


def _selected_parts():
    return [o for o in Gui.Selection.getSelection()
            if getattr(o, "Shape", None) is not None or o.isDerivedFrom("Mesh::Feature")]


# ---------------------------------------------------------------- commands

class _Command:
    menu, tip, pixmap = "", "", "GripDesign.svg"

    def GetResources(self):
        return {"Pixmap": icon(self.pixmap), "MenuText": self.menu, "ToolTip": self.tip}

    def IsActive(self):
        return True


class SetExecutable(_Command):
    menu = "Set executable..."
    tip = "Choose the gripdesign executable the addon runs (else $GRIPDESIGN_EXE, else PATH)"

    def Activated(self):
        start = preferences().GetString(PREF_KEY, "")
        path, _ = QtGui.QFileDialog.getOpenFileName(Gui.getMainWindow(), "gripdesign executable", start)
        if path:
            preferences().SetString(PREF_KEY, path)
            report("executable set to " + path)


class Project(_Command):
    menu = "Project..."
    tip = "Choose a gripdesign project folder, or create a new project in an empty one"

    @guarded
    def Activated(self):
        start = preferences().GetString(PROJECT_KEY, "") or os.path.expanduser("~")
        path = ask_directory("gripdesign project", start)
        if not path:
            return
        if not os.path.isfile(os.path.join(path, "gripdesign.toml")):
            if not confirm("Create a new gripdesign project in\n%s ?" % path):
                return
            api.init_project(path, runner=_runner())
        set_project(path)
        report("project " + api.project_dir(path))


class AddParts(_Command):
    menu = "Add selected solids"
    tip = "Add the selected solids to the project as parts (named after their labels)"

    def IsActive(self):
        return FreeCAD.ActiveDocument is not None and bool(Gui.Selection.getSelection())

    @guarded
    def Activated(self):
        objs = _selected_parts()
        if not objs:
            raise GripDesignError("select one or more solids first")
        project = current_project()
        prefs = preferences()
        deflection = prefs.GetFloat(DEFLECTION_KEY, api.DEFAULT_DEFLECTION) or api.DEFAULT_DEFLECTION
        contacts = prefs.GetInt(CONTACTS_KEY, 0) or None
        names = api.add_parts(objs[0].Document, objs, project, deflection=deflection,
                              contacts=contacts, runner=_runner())
        RESULTS.pop(project, None)
        report("added %s to %s (STL, deflection %g mm)" % (", ".join(names), project, deflection))


class Solve(_Command):
    menu = "Solve"
    tip = "Find the common gripper designs for all parts of the project and list them"

    @guarded
    def Activated(self):
        project = current_project()
        RESULTS[project] = api.solve(project, runner=_runner())
        report("%d design(s) found" % len(RESULTS[project]["designs"]))
        show_panel(project)


class InsertDesign(_Command):
    menu = "Insert design..."
    tip = "Insert a design's fingers around a part of the active document"

    def IsActive(self):
        return FreeCAD.ActiveDocument is not None

    @guarded
    def Activated(self):
        project = current_project()
        if project not in RESULTS:
            RESULTS[project] = api.solve(project, runner=_runner())
        show_panel(project)


COMMANDS = {
    "GripDesign_Project": Project,
    "GripDesign_AddParts": AddParts,
    "GripDesign_Solve": Solve,
    "GripDesign_InsertDesign": InsertDesign,
    "GripDesign_SetExecutable": SetExecutable,
}
TOOLBAR = ["GripDesign_Project", "GripDesign_AddParts", "GripDesign_Solve", "GripDesign_InsertDesign"]
MENU = TOOLBAR + ["Separator", "GripDesign_SetExecutable"]


def register():
    """Add every command to FreeCAD's command manager (idempotent)."""
    known = set(Gui.listCommands())
    for name, cls in COMMANDS.items():
        if name not in known:
            Gui.addCommand(name, cls())


# ---------------------------------------------------------------- task panel

def show_panel(project):
    """Show the designs of RESULTS[project] in the task panel (needs a document)."""
    global LAST_PANEL
    doc = FreeCAD.ActiveDocument
    if doc is None:
        raise GripDesignError("open or create a document to insert designs into")
    selected = [getattr(o, api.PART_PROPERTY, "") for o in Gui.Selection.getSelection()]
    LAST_PANEL = DesignsPanel(doc, project, RESULTS[project], [s for s in selected if s])
    Gui.Control.closeDialog()
    Gui.Control.showDialog(LAST_PANEL)
    return LAST_PANEL


def _fmt(value, spec="%.3f"):
    return spec % value if isinstance(value, (int, float)) else "-"


class DesignsPanel:
    """Task panel: the ranked designs with the templates that build them; OK inserts the
    chosen one around the chosen part, with the chosen template (by default the design's
    first buildable template)."""

    def __init__(self, doc, project, result, preferred_parts=()):
        self.doc, self.project, self.result = doc, project, result
        self.designs = result.get("designs", [])
        self.parts = sorted({p["part"] for d in self.designs for p in d.get("parts", [])})
        self.form = QtGui.QWidget()
        self.form.setWindowTitle("GripDesign designs")
        layout = QtGui.QVBoxLayout(self.form)
        self.summary = QtGui.QLabel(self._summary_text())
        self.summary.setWordWrap(True)
        layout.addWidget(self.summary)
        self.table = self._table()
        layout.addWidget(self.table)
        layout.addWidget(QtGui.QLabel("Place the fingers around part:"))
        self.part_box = QtGui.QComboBox()
        self.part_box.addItems(self.parts)
        for name in preferred_parts:
            if name in self.parts:
                self.part_box.setCurrentIndex(self.parts.index(name))
                break
        layout.addWidget(self.part_box)
        layout.addWidget(QtGui.QLabel("Gripper template:"))
        self.template_box = QtGui.QComboBox()
        self.templates = [AUTO_TEMPLATE] + list(result.get("templates") or
                                                sorted({v["template"] for d in self.designs
                                                        for v in d.get("buildable") or []}))
        self.template_box.addItems(self.templates)
        layout.addWidget(self.template_box)
        self.force_box = QtGui.QCheckBox("Insert even when an export check fails (--force)")
        layout.addWidget(self.force_box)
        self.inserted = []

    def _summary_text(self):
        if self.designs:
            return ("%d design(s), buildable first, then by worst Q. Pick one and press OK to insert it."
                    % len(self.designs))
        partial = self.result.get("partial") or []
        cover = self.result.get("cover") or []
        return ("No design covers every part. Best partial covers: %d; designs that together cover "
                "every part: %s." % (len(partial), ", ".join(str(c) for c in cover) or "none"))

    def _table(self):
        heads = ["Design", "Worst Q", "Buildable", "d (mm)"] + ["Q " + p for p in self.parts]
        table = QtGui.QTableWidget(len(self.designs), len(heads))
        table.setHorizontalHeaderLabels(heads)
        table.setSelectionBehavior(QtGui.QAbstractItemView.SelectRows)
        table.setSelectionMode(QtGui.QAbstractItemView.SingleSelection)
        table.setEditTriggers(QtGui.QAbstractItemView.NoEditTriggers)
        for row, design in enumerate(self.designs):
            verified = {p["part"]: p.get("verified_q") for p in design.get("parts", [])}
            cells = [str(design.get("id")), _fmt(design.get("worst_q")), api.buildable_text(design),
                     _fmt(design.get("features", {}).get("d"), "%.2f")]
            cells += [_fmt(verified.get(p)) for p in self.parts]
            for col, text in enumerate(cells):
                table.setItem(row, col, QtGui.QTableWidgetItem(text))
        if self.designs:
            table.selectRow(0)
        return table

    def chosen(self):
        """(design dict, part name) currently chosen, or (None, None)."""
        if not self.designs:
            return None, None
        row = max(0, self.table.currentRow())
        return self.designs[row], self.part_box.currentText()

    def chosen_template(self, design):
        """The template to insert `design` with: the one picked, else (the first entry) the
        design's first buildable template (None: gripdesign export chooses)."""
        picked = self.template_box.currentText()
        return api.first_buildable(design) if picked == AUTO_TEMPLATE else picked

    def getStandardButtons(self):
        return int(QtGui.QDialogButtonBox.Ok | QtGui.QDialogButtonBox.Cancel)

    @guarded
    def _insert(self):
        design, part = self.chosen()
        if design is None:
            return True
        template = self.chosen_template(design)
        self.inserted = api.insert_design(self.doc, self.project, design["id"], part, design=design,
                                          force=self.force_box.isChecked(), runner=_runner(), template=template)
        report("inserted design %s around %s (%s, template %s)"
               % (design["id"], part, self.inserted[0].Label, getattr(self.inserted[0], "Template", template)))
        return True

    def accept(self):
        if self._insert():
            Gui.Control.closeDialog()
            if FreeCAD.ActiveDocument is not None:
                Gui.SendMsgToActiveView("ViewFit")
        return True

    def reject(self):
        Gui.Control.closeDialog()
        return True
