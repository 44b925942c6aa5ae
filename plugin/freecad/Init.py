# GripDesign addon, application part (runs in FreeCAD and freecadcmd).
#
# Nothing to register without the GUI: scripts use the headless API directly,
#     from GripDesign import api
# (this folder is on sys.path once FreeCAD has loaded the addon from its Mod folder).
# The workbench and its commands are set up in InitGui.py.
