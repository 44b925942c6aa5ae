"""design.json transforms as FreeCAD placements.

design.json gives, for each part, ``transform``: a 4x4 nested list, row-major,
mapping part-frame mm to gripper-frame mm (x_g = T x_p, homogeneous).  The
part frame is the frame the part was added in: the solid's own shape
coordinates, i.e. without its object Placement (``api.add_parts`` exports
it that way).  So a point of the gripper frame lands in the document at

    x_doc = P_part * T^-1 * x_g

with P_part the part object's global placement.  That product is the
*gripper placement*; a finger whose STL is in the gripper frame gets it as
its Placement.
"""
import math

from GripDesign import GripDesignError

RIGID_TOL = 1e-6  # max |R^T R - I| entry and |det R - 1| accepted as rigid


def _rows(rows, what):
    ok = (isinstance(rows, (list, tuple)) and len(rows) == 4
          and all(isinstance(r, (list, tuple)) and len(r) == 4 for r in rows))
    if not ok:
        raise GripDesignError("%s is not a 4x4 nested list" % what)
    try:
        vals = [[float(v) for v in r] for r in rows]
    except (TypeError, ValueError):
        raise GripDesignError("%s holds a non-number" % what) from None
    if not all(math.isfinite(v) for r in vals for v in r):
        raise GripDesignError("%s holds a non-finite number" % what)
    return vals


def check_rigid(rows, what="transform"):
    """Validate a row-major 4x4 rigid transform (rotation + translation, mm).

    rows: 4 lists of 4 numbers.  Returns them as floats; GripDesignError when
    the last row is not (0, 0, 0, 1) or the 3x3 block is not a proper rotation
    within RIGID_TOL.
    """
    m = _rows(rows, what)
    if max(abs(a - b) for a, b in zip(m[3], (0.0, 0.0, 0.0, 1.0))) > RIGID_TOL:
        raise GripDesignError("%s: last row must be 0 0 0 1" % what)
    r = [row[:3] for row in m[:3]]
    for i in range(3):
        for j in range(3):
            dot = sum(r[k][i] * r[k][j] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > RIGID_TOL:
                raise GripDesignError("%s is not rigid (rotation block not orthonormal)" % what)
    det = (r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
           - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
           + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0]))
    if abs(det - 1.0) > RIGID_TOL:
        raise GripDesignError("%s is a reflection, not a rigid motion" % what)
    return m


def matrix(rows, what="transform"):
    """FreeCAD.Matrix of a row-major 4x4 rigid transform (validated)."""
    import FreeCAD

    m = check_rigid(rows, what)
    return FreeCAD.Matrix(*[v for r in m for v in r])


def placement(rows, what="transform"):
    """FreeCAD.Placement of a row-major 4x4 rigid transform (validated)."""
    import FreeCAD

    return FreeCAD.Placement(matrix(rows, what))


def rows_of(plc):
    """Row-major 4x4 nested list of a FreeCAD.Placement (mm)."""
    a = plc.toMatrix().A
    return [list(a[4 * i:4 * i + 4]) for i in range(4)]


def gripper_placement(part_global, part_to_gripper_rows):
    """Placement of the gripper frame in the document: P_part * T^-1.

    part_global: FreeCAD.Placement of the part object (global).
    part_to_gripper_rows: design.json ``transform`` (part mm -> gripper mm).
    """
    t = placement(part_to_gripper_rows, "design.json transform")
    return part_global.multiply(t.inverse())


def max_abs_diff(p, q):
    """Largest entry difference between two placements' 4x4 matrices (mm / unitless)."""
    a, b = p.toMatrix().A, q.toMatrix().A
    return max(abs(x - y) for x, y in zip(a, b))
