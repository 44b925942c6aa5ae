"""Pure computation on arrays: mesh -> contacts -> wrenches -> quality -> features.

engine/ knows nothing of disk layout, SQL or FreeCAD (docs/internals.md, "Layers").
"""
