"""Checks of a design inserted from a REAL export, shared by fc_roundtrip.py and fc_demo.py
(run inside FreeCAD).

A finger rebuilt from its primitives is one valid closed solid with its exported STL's
volume within VOLUME_TOL, its mount block's underside is ONE planar face (the block's area
less its bolt holes, exactly), and its contact lies on it; the gripper body group holds one
solid per piece of design.json "cad" body (the palm within VOLUME_TOL of palm.stl).
"""
import math
import os

import FreeCAD
import Mesh
import Part

from fc_harness import close

TOUCH_MM = 0.5  # contact point to part surface / to finger surface, at most (mm)
VOLUME_TOL = 0.005  # relative: a rebuilt finger or palm vs its exported STL
BACKGROUND_TOL = 8  # a screenshot pixel within this of white (per channel) is background


def jaw_face(finger, jaw_frame):
    """The faces of a finger (gripper frame) in its mount block's underside plane, facing down."""
    shape = finger.Shape.copy()
    shape.Placement = FreeCAD.Placement()  # the root's Placement is the gripper placement
    z = jaw_frame[2][3]
    out = []
    for face in shape.Faces:
        if face.Surface.__class__.__name__ != "Plane":
            continue
        u0, u1, v0, v1 = face.ParameterRange
        n = face.normalAt((u0 + u1) / 2, (v0 + v1) / 2)
        if n.z < -1 + 1e-9 and abs(face.CenterOfMass.z - z) < 1e-6:
            out.append(face)
    return out


def check_finger(k, finger, stl_path, data, placement, entry, part_obj):
    """Finger k (1-based) of an insertion: rebuilt, sound, flat jaw face, on its contact.
    placement: FreeCAD.Matrix, the gripper frame in the document."""
    assert finger.Geometry.startswith("primitives"), finger.Geometry
    shape = finger.Shape
    assert shape.isValid() and len(shape.Solids) == 1 and shape.Solids[0].isClosed()
    close(shape.Volume / Mesh.Mesh(stl_path).Volume, 1.0, VOLUME_TOL, "finger %d volume vs its STL" % k)
    p = data["template"]["params"]
    (face,) = jaw_face(finger, data["jaws"][k - 1]["jaw_frame"])  # one face, not triangles
    hole = math.pi * (p["bolt_hole_mm"] / 2) ** 2
    close(face.Area, p["block_length_mm"] * p["block_width_mm"] - p["bolt_count"] * hole, 1e-6, "jaw face area")
    assert len(face.Wires) == 1 + p["bolt_count"], len(face.Wires)  # its outline and one circle per hole
    point = placement.multiply(FreeCAD.Vector(*entry["points_gripper"][k - 1]))
    on_part = part_obj.Shape.distToShape(Part.Vertex(point))[0]
    on_finger = shape.distToShape(Part.Vertex(point))[0]
    assert on_part <= TOUCH_MM, "contact %d is %.3f mm off the part" % (k, on_part)
    assert on_finger <= TOUCH_MM, "finger %d is %.3f mm from its contact" % (k, on_finger)


def check_body(group, data, folder):
    """The gripper body group of an inserted design; returns its solids."""
    (body,) = [o for o in group.Group if o.TypeId == "App::DocumentObjectGroup"]
    pieces = [p["kind"] for p in data["cad"]["body"]]
    assert [o.Piece for o in body.Group] == pieces and len(pieces) == 4, pieces
    for o in body.Group:
        assert o.Shape.isValid() and len(o.Shape.Solids) == 1 and o.Shape.Volume > 0, o.Label
    if data.get("palm"):
        close(body.Group[0].Shape.Volume / Mesh.Mesh(os.path.join(folder, data["palm"])).Volume, 1.0, VOLUME_TOL,
              "palm volume vs palm.stl")
    return list(body.Group)


def check_design(made, data, folder, placement, part_obj, name):
    """Every finger and the body of one insertion (made: [group, f1, f2, f3]); returns the
    solids that a STEP export of the group holds."""
    entry = next(p for p in data["parts"] if p["part"] == name)
    group, fingers = made[0], made[1:]
    assert len(fingers) == len(data["fingers"]) == 3
    for k, (finger, stl) in enumerate(zip(fingers, data["fingers"]), 1):
        check_finger(k, finger, os.path.join(folder, stl), data, placement, entry, part_obj)
    return fingers + check_body(group, data, folder)


def look_at_the_grasp(view, grip, azimuth_deg=0.0, elevation_deg=35.0, zoom=0.75):
    """Point the camera at the gripper from the side: the gripper axis up in the picture,
    looking azimuth_deg around it and elevation_deg down (gripper frame), the whole scene
    fitted and then zoomed in by 1 / zoom."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    look = FreeCAD.Vector(math.cos(az) * math.cos(el), math.sin(az) * math.cos(el), -math.sin(el))
    zc = look * -1
    yc = FreeCAD.Vector(0, 0, 1) - zc * zc.z
    yc.normalize()
    xc = yc.cross(zc)
    cam = FreeCAD.Matrix(xc.x, yc.x, zc.x, 0, xc.y, yc.y, zc.y, 0, xc.z, yc.z, zc.z, 0, 0, 0, 0, 1)
    view.setCameraOrientation(grip.Rotation.multiply(FreeCAD.Placement(cam).Rotation))
    view.fitAll()
    camera = view.getCameraNode()
    if hasattr(camera, "height"):  # orthographic, FreeCAD's default
        camera.height.setValue(camera.height.getValue() * zoom)


#: Whether a shaded pixel (r, g, b) has finger 1's, 2's or 3's colour (orange, green, purple).
FINGER_PIXELS = (lambda r, g, b: r > g + 30 and g > b + 30, lambda r, g, b: g > r + 30 and g > b + 30,
                 lambda r, g, b: r > g + 30 and b > g + 30)


def fingers_in_picture(path):
    """How many of the three fingers (by colour) a screenshot shows."""
    return sum(shown_pixels(path, test)[1] > 0 for test in FINGER_PIXELS)


def shown_pixels(path, colour_test=None, step=4):
    """(pixels that are not the white background, pixels passing colour_test(r, g, b)) of a
    screenshot, sampled every `step` pixels."""
    from PySide import QtGui

    image = QtGui.QImage(path)
    assert not image.isNull(), path
    shown = coloured = 0
    for y in range(0, image.height(), step):
        for x in range(0, image.width(), step):
            c = QtGui.QColor(image.pixel(x, y))
            r, g, b = c.red(), c.green(), c.blue()
            if max(255 - r, 255 - g, 255 - b) > BACKGROUND_TOL:
                shown += 1
                coloured += bool(colour_test and colour_test(r, g, b))
    return shown, coloured
