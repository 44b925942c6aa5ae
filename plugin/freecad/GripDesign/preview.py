"""A design previewed in the 3D view, without touching the document (GUI only).

``Preview.show(folder, data, placement)`` draws the export's finger and palm STL files as
half-transparent meshes in the active view's scene graph, at the gripper placement around
the chosen part; ``clear()`` takes them away.  Import only when FreeCAD.GuiUp.
"""
import os

import FreeCADGui as Gui

from GripDesign import insert

TRANSPARENCY = 0.35


def _mesh_node(coin, path, rgb):
    import Mesh

    points, facets = Mesh.Mesh(path).Topology
    sep = coin.SoSeparator()
    hints = coin.SoShapeHints()  # outward, counter-clockwise triangles; sharp edges stay sharp
    hints.vertexOrdering = coin.SoShapeHints.COUNTERCLOCKWISE
    hints.creaseAngle = 0.5
    material = coin.SoMaterial()
    material.diffuseColor.setValue(*rgb)
    material.transparency.setValue(TRANSPARENCY)
    coords = coin.SoCoordinate3()
    coords.point.setValues(0, len(points), [[p.x, p.y, p.z] for p in points])
    faces = coin.SoIndexedFaceSet()
    index = []
    for tri in facets:
        index += [int(tri[0]), int(tri[1]), int(tri[2]), -1]
    faces.coordIndex.setValues(0, len(index), index)
    for child in (hints, material, coords, faces):
        sep.addChild(child)
    return sep, len(facets)


def _transform(coin, placement):
    node = coin.SoTransform()
    node.translation.setValue(*placement.Base)
    q = placement.Rotation.Q  # (x, y, z, w)
    node.rotation.setValue(q[0], q[1], q[2], q[3])
    return node


class Preview:
    """The preview of one design in the active 3D view (at most one at a time)."""

    def __init__(self):
        self.node, self.view, self.triangles, self.files = None, None, 0, []

    def show(self, folder, data, placement):
        """Draw the fingers (and palm) of the export in `folder` at `placement`."""
        from pivy import coin

        self.clear()
        doc = Gui.ActiveDocument
        if doc is None or doc.ActiveView is None or not hasattr(doc.ActiveView, "getSceneGraph"):
            return
        root = coin.SoSeparator()
        root.addChild(_transform(coin, placement))
        files = [(f if isinstance(f, str) else f.get("stl"), insert.FINGER_COLOURS[k % 3])
                 for k, f in enumerate(data["fingers"])]
        if data.get("palm"):
            files.append((data["palm"], insert.BODY_COLOURS["palm"]))
        self.triangles, self.files = 0, []
        for name, rgb in files:
            path = os.path.join(folder, name)
            if os.path.isfile(path):
                sep, n = _mesh_node(coin, path, rgb)
                root.addChild(sep)
                self.triangles += n
                self.files.append(name)
        self.view = doc.ActiveView
        self.view.getSceneGraph().addChild(root)
        self.node = root

    def shown(self):
        """Whether the preview is in the view's scene graph now."""
        return self.node is not None and self.view.getSceneGraph().findChild(self.node) >= 0

    def clear(self):
        if self.node is not None:
            try:
                self.view.getSceneGraph().removeChild(self.node)
            except RuntimeError:  # the view was closed meanwhile: nothing left to remove
                pass
        self.node, self.view, self.triangles, self.files = None, None, 0, []
