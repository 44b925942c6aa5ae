"""Round trip through the REAL gripdesign CLI, run by `freecadcmd` (tests/test_freecad.py).

A document with three solids (two primitives and a boolean), added with small
contact counts, solved; the best design is inserted around two of the
parts and the fingers are checked against the exported design.json:
placement = P_part * T^-1 (written out by hand here) moved by the part's stroke
along the finger's closing direction (closed on it), each finger rebuilt from
its primitives (pads carved by the document's part solids), a valid closed solid
with the STL's volume within 0.5 %, its mount block's underside one planar face
(the block's area less its bolt holes, exact), each contact point of
design.json (points_gripper), carried into the document, on the part's surface
and on its finger; the gripper body group holds its solids; the group exports to
STEP (read back by tests/test_freecad.py with cascadio).  The design is also
inserted into a document holding only one of the parts: the other parts' carves
then come from the export's pieces of them near the pads.  Environment: FC_TEST_DIR, FC_TEST_WORK,
FC_TEST_RESULT, GRIPDESIGN_EXE (the real executable), FC_RT_CONTACTS (default 60).
"""
import json
import os
import sys

sys.path.insert(0, os.environ["FC_TEST_DIR"])

import FreeCAD  # noqa: E402

from fc_design_checks import check_design  # noqa: E402
from fc_harness import close, record_step, run  # noqa: E402

from GripDesign import api  # noqa: E402

WORK = os.environ["FC_TEST_WORK"]
CONTACTS = int(os.environ.get("FC_RT_CONTACTS", "60"))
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


def insert_and_check(index, out, doc=None):
    doc, best = doc or state["doc"], state["best"]
    obj, name = doc.getObject(state["solids"][index].Name), state["names"][index]
    made = api.insert_design(doc, state["project"], best["id"], name, design=best, out_dir=out)
    with open(os.path.join(out, "design.json")) as fh:
        data = json.load(fh)
    entry = next(p for p in data["parts"] if p["part"] == name)
    group, fingers = made[0], made[1:]
    assert len(fingers) == len(data["fingers"]) == 3
    assert data["template"]["name"] == group.Template == api.first_buildable(best)  # Insert uses it
    assert data["passed"] and group.Buildable
    close(group.VerifiedQ, entry["verified_q"], 1e-12, "verified q")
    close(group.WorstQ, best["worst_q"], 1e-12, "worst q")
    want = expected_placement(obj.Placement, entry["transform"])
    for k, finger in enumerate(fingers, 1):  # closed on this part: moved by its stroke along the closing direction
        shift = FreeCAD.Matrix()
        shift.move(FreeCAD.Vector(*data["jaws"][k - 1]["closing_direction"]) * entry["finger_stroke_mm"][k - 1])
        close(finger.Placement.toMatrix().A, want.multiply(shift).A, 1e-7, "finger %d placement" % k)
        close(finger.StrokeMm, entry["finger_stroke_mm"][k - 1], 1e-12, "finger %d stroke" % k)
    solids = check_design(made, data, out, want, obj, name)
    step = api.export_step(group, out + ".step")
    record_step(step, [o.Shape.Volume for o in solids])
    return made, data


def test_insert_best_design_around_the_first_part():
    insert_and_check(0, os.path.join(WORK, "export_first"))


def test_insert_best_design_around_another_part():
    insert_and_check(2, os.path.join(WORK, "export_other"))
    state["doc"].saveAs(os.path.join(WORK, "roundtrip.FCStd"))


def test_parts_missing_from_the_document_carve_with_the_exported_pieces():
    doc = FreeCAD.newDocument("OnePart")
    only = doc.copyObject(state["solids"][1], True)  # the octagonal prism (and nothing else)
    doc.recompute()
    made, data = insert_and_check(1, os.path.join(WORK, "export_one"), doc)
    carvers = [o for o in doc.Objects if o.Name.startswith("GripDesignCarve")]
    carved = {e["part"] for tree in data["cad"]["fingers"] for e in tree["fuse"][1].get("parts", []) if e["mesh"]}
    by_mesh = {o.Label.split("carve by ", 1)[1].split(" (exported piece)")[0] for o in carvers
               if o.TypeId == "Part::Feature"}
    by_link = {o.LinkedObject.GripDesignPart for o in carvers if o.TypeId == "App::Link"}
    assert by_link <= {state["names"][1]} and by_mesh == carved - {state["names"][1]}, (by_link, by_mesh, carved)
    assert only.GripDesignPart == state["names"][1]


def test_editing_the_part_recarves_the_pad():
    doc, part = state["doc"], state["solids"][0]
    group = next(o for o in doc.Objects if o.Name.startswith("GripDesignDesign"))  # inserted around it
    carved = [f for f in group.Group[:3]
              if any(o.TypeId == "App::Link" and o.LinkedObject == part for o in f.OutListRecursive)]
    assert carved, "no pad is carved by the part it was inserted around"
    before = [f.Shape.Volume for f in carved]
    part.Radius = part.Radius.Value + 0.5
    doc.recompute()
    after = [f.Shape.Volume for f in carved]
    assert all(a < b - 1e-3 for a, b in zip(after, before)), (after, before)  # a bigger part carves more
    part.Radius = part.Radius.Value - 0.5
    doc.recompute()
    close([f.Shape.Volume for f in carved], before, 1e-6 * max(before), "pads carved back as they were")


run([
    test_add_three_solids,
    test_solve_ranks_designs,
    test_insert_best_design_around_the_first_part,
    test_insert_best_design_around_another_part,
    test_parts_missing_from_the_document_carve_with_the_exported_pieces,
    test_editing_the_part_recarves_the_pad,
])
