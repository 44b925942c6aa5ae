# GripDesign addon, GUI part: the "GripDesign" workbench.
# FreeCAD executes this file (without __file__) when the GUI starts.

import FreeCADGui as Gui


class GripDesignWorkbench(Gui.Workbench):
    """One 3-finger gripper for a family of parts (gripdesign inside FreeCAD)."""

    MenuText = "GripDesign"
    ToolTip = "Design one 3-finger gripper that grasps every selected part (gripdesign)"

    def __init__(self):
        import GripDesign

        self.__class__.Icon = GripDesign.WORKBENCH_ICON

    def Initialize(self):
        from GripDesign import commands

        commands.register()
        self.appendToolbar("GripDesign", commands.TOOLBAR)
        self.appendMenu("GripDesign", commands.MENU)

    def Activated(self):
        pass

    def Deactivated(self):
        pass

    def GetClassName(self):
        return "Gui::PythonWorkbench"


Gui.addWorkbench(GripDesignWorkbench())
