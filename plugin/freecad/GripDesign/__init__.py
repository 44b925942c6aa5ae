"""GripDesign: the gripdesign FreeCAD addon (workbench + headless API).

The addon never imports gripdesign itself: FreeCAD's Python and numpy are not
the project's, so every computation runs in the ``gripdesign`` command-line
tool as a subprocess, exchanging files (STL in, JSON and STL out).

Modules:
- ``GripDesign.api``       the documented headless API (add_parts, solve, designs, insert_design,
                           insert_export, export_step)
- ``GripDesign.insert``    an export's design into the document: fingers and gripper body
- ``GripDesign.csg``       design.json "cad" trees rebuilt as editable Part features
- ``GripDesign.properties`` the design's numbers, template, checks and physics check as properties
- ``GripDesign.runner``    finds the ``gripdesign`` executable and runs it
- ``GripDesign.transforms`` 4x4 part->gripper transforms as FreeCAD placements
- ``GripDesign.commands``  the GUI commands and the designs panel (imported only when FreeCAD.GuiUp)
- ``GripDesign.preview``   a design drawn in the 3D view before it is inserted (GUI only)
"""
import os

__version__ = "0.1.0"

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
ADDON_DIR = os.path.dirname(PACKAGE_DIR)
ICON_DIR = os.path.join(ADDON_DIR, "icons")
WORKBENCH_ICON = os.path.join(ICON_DIR, "GripDesign.svg")

#: FreeCAD parameter group holding the addon's preferences.
PARAM_PATH = "User parameter:BaseApp/Preferences/Mod/GripDesign"


class GripDesignError(RuntimeError):
    """A user-facing failure: one clear line (no traceback needed)."""

    def __init__(self, message):
        line = " ".join(str(message).split())  # always one line
        super().__init__(line)
        self.message = line


def icon(name):
    """Absolute path of an icon in the addon's icons/ folder."""
    return os.path.join(ICON_DIR, name)
