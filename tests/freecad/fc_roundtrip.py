"""Round trip through the REAL gripdesign CLI, run by `freecadcmd` (tests/test_freecad.py).

A document with three solids (two primitives and a boolean), added with small
contact counts, solved; the best design is inserted around two of the
parts and the fingers are checked against the exported design.json:
placement = P_part * T^-1 (written out by hand here), finger volumes equal
the STL volumes, and each contact point of design.json (points_gripper),
carried into the document, lies on the part's surface and on its finger.  Environment: FC_TEST_DIR, FC_TEST_WORK, FC_TEST_RESULT,
GRIPDESIGN_EXE (the real executable), FC_RT_CONTACTS (default 60).
"""
import json
import os
import sys

sys.path.insert(0, os.environ["FC_TEST_DIR"])

import FreeCAD  # noqa: E402
import Mesh  # noqa: E402
import Part  # noqa: E402

from fc_harness import close, run  # noqa: E402

from GripDesign import api  # noqa: E402

WORK = os.environ["FC_TEST_WORK"]
CONTACTS = int(os.environ.get("FC_RT_CONTACTS", "60"))
TOUCH_MM = 0.5  # contact point to part surface / to finger surface, at most (mm)
state = {}


def three_solids():
    """Round parts of one family, as a 3-jaw centric gripper likes them: a cylinder,
    an octagonal prism and a tube (a boolean cut), each placed somewhere else."""
    doc = FreeCAD.newDocument("RoundTrip")
    cyl = doc.addObject("Part::Cylinder", "Round")
    cyl.Radius, cyl.Height = 15, 30
    cyl.Placement = FreeCAD.Placement(FreeCAD.Vector(-80, 0, 0), FreeCAD.Rotation(FreeCAD.Vector(0, 0, 1), 20))
    prism = doc.addObject("Part::Prism", "Octagon")
    prism.Polygon, prism.Circumradius, prism.Height = 8, 15.5, 31
    prism.Placement = FreeCAD.Placement(FreeCAD.Vector(0, 60, 5), FreeCAD.Rotation(FreeCAD.Vector(1, 1, 0), 40))
    outer = doc.addObject("Part::Cylinder", "Outer")
    outer.Radius, outer.Height = 15.5, 29
    inner = doc.addObject("Part::Cylinder", "Inner")
    inner.Radius, inner.Height = 5, 29
    tube = doc.addObject("Part::Cut", "Tube")
    tube.Base, tube.Tool = outer, inner
    tube.Placement = FreeCAD.Placement(FreeCAD.Vector(70, -10, 0), FreeCAD.Rotation(FreeCAD.Vector(0, 1, 0), -30))
    doc.recompute()
    return doc, [cyl, prism, tube]


def expected_placement(part_plc, rows):
    """P_part * T^-1 with T^-1 = [R^T, -R^T t] written out by hand."""
    r = [row[:3] for row in rows[:3]]
    t = [rows[i][3] for i in range(3)]
    rt = [[r[k][i] for k in range(3)] for i in range(3)]
    tinv = [-sum(rt[i][k] * t[k] for k in range(3)) for i in range(3)]
    inv = FreeCAD.Matrix(*(rt[0] + [tinv[0]] + rt[1] + [tinv[1]] + rt[2] + [tinv[2]] + [0, 0, 0, 1]))
    return part_plc.toMatrix().multiply(inv)


def test_add_three_solids():
    project = api.init_project(os.path.join(WORK, "roundtrip"))
    doc, solids = three_solids()
    names = api.add_parts(doc, solids, project, contacts=CONTACTS)
    assert names == ["Round", "Octagon", "Tube"], names
    state.update(project=project, doc=doc, solids=solids, names=names)


def test_solve_ranks_designs():
    result = api.solve(state["project"])
    designs = result["designs"]
    assert designs, "no common design for the three parts: %s" % json.dumps(result)[:400]
    built = [d for d in designs if api.first_buildable(d)]
    assert built and designs[:len(built)] == built, [d["buildable"] for d in designs]  # buildable first
    for group in (built, designs[len(built):]):
        worst = [d["worst_q"] for d in group]
        assert worst == sorted(worst, reverse=True), worst
    for d in designs:
        assert sorted(p["part"] for p in d["parts"]) == sorted(state["names"])
        assert all(p["verified_q"] > 0 for p in d["parts"])
    state["best"] = designs[0]


def insert_and_check(index, out):
    doc, best = state["doc"], state["best"]
    obj, name = state["solids"][index], state["names"][index]
    made = api.insert_design(doc, state["project"], best["id"], name, design=best, out_dir=out)
    with open(os.path.join(out, "design.json")) as fh:
        data = json.load(fh)
    entry = next(p for p in data["parts"] if p["part"] == name)
    group, fingers = made[0], made[1:]
    assert len(fingers) == len(data["fingers"]) == 3
    assert data["template"]["name"] == group.Template == api.first_buildable(best)  # Insert uses it
    assert data["passed"]
    close(group.VerifiedQ, entry["verified_q"], 1e-12, "verified q")
    close(group.WorstQ, best["worst_q"], 1e-12, "worst q")
    want = expected_placement(obj.Placement, entry["transform"])
    for k, (finger, stl) in enumerate(zip(fingers, data["fingers"]), 1):
        stl = stl if isinstance(stl, str) else stl.get("stl") or stl.get("file")
        close(finger.Placement.toMatrix().A, want.A, 1e-7, "finger %d placement" % k)
        assert finger.Shape.isValid() and finger.Shape.ShapeType == "Solid"
        mesh_volume = Mesh.Mesh(os.path.join(out, stl)).Volume
        # 1e-5 relative: the STL stores float32 coordinates and Part.Shape.makeShapeFromMesh + sewing
        # moves a vertex by up to ~1e-6 relative on the fingers' many small faces.
        close(finger.Shape.Volume / mesh_volume, 1.0, 1e-5, "finger %d volume vs %s" % (k, stl))
        # finger k's pad is on contact k: that point lies on the part and on the finger
        point = want.multiply(FreeCAD.Vector(*entry["points_gripper"][k - 1]))
        on_part = obj.Shape.distToShape(Part.Vertex(point))[0]
        on_finger = finger.Shape.distToShape(Part.Vertex(point))[0]
        assert on_part <= TOUCH_MM, "contact %d is %.3f mm off %s" % (k, on_part, name)
        assert on_finger <= TOUCH_MM, "finger %d is %.3f mm from its contact on %s" % (k, on_finger, name)
    return made


def test_insert_best_design_around_the_first_part():
    insert_and_check(0, os.path.join(WORK, "export_first"))


def test_insert_best_design_around_another_part():
    insert_and_check(2, os.path.join(WORK, "export_other"))
    state["doc"].saveAs(os.path.join(WORK, "roundtrip.FCStd"))


run([
    test_add_three_solids,
    test_solve_ranks_designs,
    test_insert_best_design_around_the_first_part,
    test_insert_best_design_around_another_part,
])
