"""Export one design as fabrication-ready fingers, a USD assembly, pictures and design.json.

``export_design`` runs the engine (engine.gripper: pose search, finger strokes,
pads, fingers, slides, palm, checks) and writes, into a temporary folder next
to the target that is then renamed into place:

- finger_1.stl .. finger_3.stl: each finger, closed pose, gripper frame, mm
  (binary STL, outward winding); palm.stl for a palm template;
- gripper.stl: every finger (and the palm) at the closed pose, gripper frame;
- gripper.usda: a USD stage (metersPerUnit 0.001, upAxis Z, default prim
  /Gripper) with the fingers, the palm and its slides (/Gripper/Slides, bought
  parts shown as boxes) and every part in its grasp pose, one
  at a time through the variant set "part", UsdPhysics rigid bodies and
  colliders, and the design's numbers as ``gripdesign:*`` custom attributes;
- part_<name>.png: the gripper holding each part (software z-buffer render);
- carve_<k>_<name>.stl: each part that carves finger k's pad, cut down to the pad's
  neighbourhood, as the finger sees it (gripper frame);
- design.json (see ``design_document``), with "cad": every solid as CAD primitives
  (``cad_document``, engine.cad; the FreeCAD workbench rebuilds the gripper from it).

Whether the template builds the design is engine.buildable.judge's verdict, the same
function solve stores its buildability with (docs/gripper.md). Nothing is written when
the verdict fails (unless force) or any input is bad.
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import re
import shutil
import struct
import tempfile
from pathlib import Path

import numpy as np

from gripdesign.engine import collide
from gripdesign.engine.buildable import Judgement, judge
from gripdesign.engine.errors import GripError
from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.engine.fingers import to_arrays
from gripdesign.engine.palm import body_radius, centric_body, palm_csg
from gripdesign.engine.gripper import GripperBuild, build_gripper, failed_checks
from gripdesign.engine.render import render

__all__ = ["GripperBuild", "build_gripper", "design_document", "export_design", "read_usd_mesh", "read_usd_part",
           "stl_bytes", "usd_variant_names", "write_export", "write_usd"]

GENERATOR = "gripdesign export 1"
CHECK_RULES = {
    "closing_in_cone": "for every part P and finger k the angle between the finger's closing direction d_k and "
                       "P's inward contact normal is at most atan(mu)",
    "closed_contact_only_at_pads": "finger k closed by stroke s_Pk onto part P: the finger minus its pad meets P in "
                                   "at most tolerance_mm3, keeps clearance_mm from it, and its body swept along the "
                                   "closing path from the open pose meets P in at most tolerance_mm3 (the pad may "
                                   "touch; it is carved by the posed parts when the template says carve)",
    "pads_on_contacts": "x = p_Pk - s_Pk d_k - c_k (c_k, m_k the nominal pad face centre and normal): "
                        "|x.m_k| <= contact_tol_mm (the stroke takes up the normal gap), "
                        "|x - (x.m_k) m_k| <= pad_radius_mm[k] - contact_tol_mm (the contact lands on the pad), and "
                        "the distance from p_Pk - s_Pk d_k to the finished finger is <= contact_tol_mm (for an "
                        "uncarved pad also every part's depth into the pad)",
    "jaw_travel": "stroke_mm + s_Pk + grip_reserve_mm <= the actuator's travel, and s_Pk > -stroke_mm",
    "forces_balance": "pneumatic fingers: set forces F_k in the template's range (one for all with equal_forces) "
                      "such that, with f_k . d_k = F_k and every contact force f_k in its friction pyramid, every "
                      "part is in equilibrium under a load of load_capacity_n along each of +-x, +-y, +-z, and "
                      "load_capacity_n / sqrt(3) >= the part's weight x (g + extra acceleration) when its mass is known",
    "open_approach_clear": "each finger backed off stroke_mm along its opening direction, and the palm and slide "
                           "bodies, swept along -z past the mounting face meet no part in more than tolerance_mm3",
    "fingers_apart": "centric: no two fingers overlap closed or open; independent fingers: no two fingers' sweeps "
                     "over their whole travel overlap, nor a sweep and another finger's slide body, nor two slides",
    "fingers_solid": "each finger is one closed solid of positive volume",
}
_COLOURS = {"part": (120, 160, 210), "finger": ((230, 140, 40), (90, 180, 90), (170, 100, 200)),
            "palm": (150, 150, 150), "body": (110, 110, 115), "slide": (70, 75, 85)}


def _posed(vertices: np.ndarray, transform: np.ndarray) -> np.ndarray:
    """Vertices (nv,3) moved by a 4x4 (column-vector) transform."""
    return vertices @ transform[:3, :3].T + transform[:3, 3]


# ----------------------------------------------------------------------------- design.json

def _safe_name(name: str, taken: set) -> str:
    """A file-name-safe, unique version of a part name ([A-Za-z0-9._-], others -> _)."""
    base = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".") or "part"
    out, i = base, 2
    while out.lower() in taken:
        out, i = f"{base}_{i}", i + 1
    taken.add(out.lower())
    return out


def design_document(design, template, build: GripperBuild, mu: float, files: dict, force: bool,
                    verdict=None) -> dict:
    """design.json: `parts` [{part, transform (4x4 row-major, part mm -> gripper mm), verified_q, ...}],
    `fingers` (finger STL names), the configuration, template, jaw assignment, margins, clearances, checks."""
    pose, checks = build.pose, build.checks
    jaws = []
    for f in build.fingers:
        k = f.index
        jaws.append({"finger": k + 1, "jaw": int(pose.jaw_of_finger[k]) + 1, "opening_direction": f.opening.tolist(),
                     "closing_direction": pose.directions[k].tolist(),
                     "azimuth_deg": math.degrees(math.atan2(f.opening[1], f.opening[0])),
                     "pad_centre": f.centre.tolist(), "pad_normal": f.normal.tolist(), "pad_radius_mm": f.pad_radius,
                     "pad_thickness_mm": f.pad_thickness,
                     "riser_radius_mm": f.r_out, "finger_origin": f.origin.tolist(),
                     "jaw_frame": f.jaw_frame.tolist(), "volume_mm3": float(f.solid.volume()),
                     "stroke_per_part_mm": build.strokes[:, k].tolist()})
    for s in build.slides:
        jaws[s.index]["slide"] = {"footprint": s.footprint.tolist(), "palm_screws": s.bolts.tolist(),
                                  "carriage_span_mm": list(s.span)}
    parts = []
    for i, pg in enumerate(design.parts):
        parts.append({"part": pg.part, "part_id": int(pg.part_id), "grasp_id": int(pg.grasp_id),
                      "contacts": [int(c) for c in pg.contacts], "transform": pose.transforms[i].tolist(),
                      "verified_q": float(pg.verified_q), "q": float(pg.q),
                      "points_gripper": pose.points[i].tolist(), "normals_gripper": pose.normals[i].tolist(),
                      "closing_angles_deg": np.degrees(pose.angles[i]).tolist(),
                      "jaw_closure_mm": float(build.closure[i]), "finger_stroke_mm": build.strokes[i].tolist(),
                      "fit_rms_mm": float(pose.fit_rms[i]),
                      "image": files["images"][i]})
    closed, approach, apart = (checks["closed_contact_only_at_pads"], checks["open_approach_clear"],
                               checks["fingers_apart"])
    failed = failed_checks(checks, template.name)
    return {
        "generator": GENERATOR, "design_id": int(design.id), "worst_q": float(design.worst_q),
        "features": {k: float(design.features[k]) for k in FEATURE_NAMES if k in design.features},
        "configuration": {k: float(design.features[k]) for k in FEATURE_NAMES if k in design.features},
        "units": "lengths mm, angles rad unless a key ends in _deg",
        "frame": "gripper frame: origin at the mounting face centre, +z from the gripper toward the part",
        "mu": float(mu),
        "template": {"name": template.name, "kind": template.kind, "description": template.description,
                     "size": template.size, "sizes": list(template.sizes), "params": template.params(),
                     "overridden": list(template.overridden)},
        "buildable": None if verdict is None else verdict.as_dict(),
        "jaws": jaws, "jaw_assignment": [j["jaw"] for j in jaws],
        "approach": {"axis_tilt_deg": math.degrees(pose.tilt), "axis_azimuth_deg": math.degrees(pose.azimuth),
                     "side": pose.side, "search": build.search},
        "closing_margin": {"worst_margin_deg": math.degrees(pose.margin),
                           "worst_angle_deg": math.degrees(float(pose.angles.max())),
                           "friction_half_angle_deg": math.degrees(pose.alpha)},
        "clearance": {"closed_body_min_gap_mm": closed["min_body_gap_mm"],
                      "approach_min_gap_mm": approach["min_gap_mm"], "fingers_min_gap_mm": apart["min_gap_mm"],
                      "gap_search_mm": collide.GAP_SEARCH, "template_clearance_mm": template.spec.clearance},
        "parts": parts, "fingers": files["fingers"], "palm": files.get("palm"),
        "assembly": {"stl": files["gripper"], "usd": files["usd"]},
        "checks": checks, "check_rules": {k: CHECK_RULES[k] for k in checks}, "passed": not failed, "failed": failed,
        "forced": bool(force and failed), "cad": cad_document(build, template.spec),
    }


def cad_document(build: GripperBuild, spec) -> dict:
    """design.json "cad": each finger and each piece of the gripper body (palm and slides, or
    a centric gripper's base jaws and housing) as a tree of CAD primitives (engine.cad),
    gripper frame, mm; a pad's carve names the parts that carve it (and, once written, the
    file of each part's piece near the pad: _write_carve_pieces)."""
    body = []
    if build.palm is not None:
        body.append({"name": "palm", "kind": "palm",
                     "csg": palm_csg(spec, -build.pose.directions, build.slides or None, build.flange_phase)})
    body += [{"name": f"slide {s.index + 1}", "kind": "slide", "csg": s.csg} for s in build.slides]
    if spec.synchronized:  # a base jaw moves with its finger ("finger": k)
        body += centric_body(spec, build.fingers)
    return {"format": "gripdesign-csg 1", "units": "mm", "frame": "gripper",
            "fingers": [f.csg for f in build.fingers], "body": body}


# ----------------------------------------------------------------------------- STL

def stl_bytes(vertices: np.ndarray, faces: np.ndarray) -> bytes:
    """Binary STL of a mesh (vertices (nv,3) mm, faces (nf,3) outward): right-hand normals."""
    tri = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    n = np.divide(n, length, out=np.zeros_like(n), where=length > 0)
    rec = np.zeros(len(tri), dtype=[("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")])
    rec["n"], rec["v"] = n, tri
    header = b"gripdesign binary STL, mm".ljust(80, b" ")
    return header + struct.pack("<I", len(tri)) + rec.tobytes()


def union_arrays(solids: list) -> tuple[np.ndarray, np.ndarray]:
    """(vertices, faces) of the union of several Manifolds (the assembly STL)."""
    from gripdesign.engine.fingers import manifold_module

    m3 = manifold_module()
    return to_arrays(m3.Manifold.batch_boolean(list(solids), m3.OpType.Add))


# ----------------------------------------------------------------------------- USD

def _pxr():
    """The pxr modules, or GripError with the install hint."""
    try:
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt
    except ImportError:
        raise GripError("the USD export needs usd-core: pip install usd-core") from None
    return Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt


def _usd_mesh(stage, path: str, vertices: np.ndarray, faces: np.ndarray, colour, collider: str):
    """A UsdGeom.Mesh with per-face (uniform) normals, extent, colour, collision approximation."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    mesh = UsdGeom.Mesh.Define(stage, path)
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    mesh.CreatePointsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(vertices, dtype=np.float32)))
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(len(faces), 3, dtype=np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(faces.ravel(), dtype=np.int32)))
    mesh.CreateNormalsAttr(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(n, dtype=np.float32)))
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.uniform)
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
    mesh.CreateOrientationAttr(UsdGeom.Tokens.rightHanded)
    mesh.CreateExtentAttr([Gf.Vec3f(*map(float, vertices.min(axis=0))), Gf.Vec3f(*map(float, vertices.max(axis=0)))])
    mesh.CreateDisplayColorAttr([Gf.Vec3f(*[c / 255.0 for c in colour])])
    prim = mesh.GetPrim()
    UsdPhysics.CollisionAPI.Apply(prim)
    UsdPhysics.MeshCollisionAPI.Apply(prim).CreateApproximationAttr(collider)
    return mesh


def _custom(prim, name: str, value) -> None:
    """A gripdesign:<name> custom attribute (double, int, string or double[])."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    if isinstance(value, bool):
        kind = Sdf.ValueTypeNames.Bool
    elif isinstance(value, int):
        kind = Sdf.ValueTypeNames.Int
    elif isinstance(value, float):
        kind = Sdf.ValueTypeNames.Double
    elif isinstance(value, str):
        kind = Sdf.ValueTypeNames.String
    else:
        kind, value = Sdf.ValueTypeNames.DoubleArray, Vt.DoubleArray([float(v) for v in value])
    prim.CreateAttribute(f"gripdesign:{name}", kind, custom=True).Set(value)


def _matrix(transform: np.ndarray):
    """Gf.Matrix4d of a column-vector 4x4 (USD multiplies row vectors: transpose)."""
    Gf = _pxr()[0]
    return Gf.Matrix4d(np.asarray(transform, dtype=np.float64).T.tolist())


def usd_variant_names(names: list[str]) -> list[str]:
    """Valid, unique USD identifiers for the part names (variant names of "part")."""
    Tf = _pxr()[2]
    out, taken = [], set()
    for name in names:
        base = Tf.MakeValidIdentifier(name)
        ident, i = base, 2
        while ident in taken:
            ident, i = f"{base}_{i}", i + 1
        taken.add(ident)
        out.append(ident)
    return out


def write_usd(path: Path, doc: dict, fingers: list, palm, parts: list, slides: list | None = None) -> None:
    """The USD stage (module docstring). fingers: [(vertices, faces)] gripper frame; palm: the
    same or None; parts: [(name, vertices part frame, faces, transform (4,4), verified_q)];
    slides: [(vertices, faces)] the palm's slide bodies (bought parts, shown as boxes)."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    stage = Usd.Stage.CreateNew(str(path))
    UsdGeom.SetStageMetersPerUnit(stage, 0.001)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdPhysics.SetStageKilogramsPerUnit(stage, 1.0)
    root = UsdGeom.Xform.Define(stage, "/Gripper").GetPrim()
    stage.SetDefaultPrim(root)
    scene = UsdPhysics.Scene.Define(stage, "/Gripper/PhysicsScene")
    scene.CreateGravityDirectionAttr(Gf.Vec3f(0.0, 0.0, -1.0))
    scene.CreateGravityMagnitudeAttr(9810.0)  # mm / s^2
    for key in ("design_id", "worst_q", "passed"):
        _custom(root, key, doc[key])
    _custom(root, "template", doc["template"]["name"])
    _custom(root, "featureNames", " ".join(doc["features"]))
    _custom(root, "features", list(doc["features"].values()))
    _custom(root, "closingMarginDeg", doc["closing_margin"]["worst_margin_deg"])
    _custom(root, "jawAssignment", [float(j) for j in doc["jaw_assignment"]])
    UsdGeom.Xform.Define(stage, "/Gripper/Fingers")
    for k, (v, f) in enumerate(fingers):
        mesh = _usd_mesh(stage, f"/Gripper/Fingers/finger_{k + 1}", v, f, _COLOURS["finger"][k], "convexDecomposition")
        prim = mesh.GetPrim()
        UsdPhysics.RigidBodyAPI.Apply(prim).CreateKinematicEnabledAttr(True)
        _custom(prim, "stl", doc["fingers"][k])
        _custom(prim, "jaw", int(doc["jaw_assignment"][k]))
    if palm is not None:
        prim = _usd_mesh(stage, "/Gripper/Palm", palm[0], palm[1], _COLOURS["palm"], "convexDecomposition").GetPrim()
        UsdPhysics.RigidBodyAPI.Apply(prim).CreateKinematicEnabledAttr(True)
    if slides:
        UsdGeom.Xform.Define(stage, "/Gripper/Slides")
        for k, (v, f) in enumerate(slides):
            prim = _usd_mesh(stage, f"/Gripper/Slides/slide_{k + 1}", v, f, _COLOURS["slide"], "convexHull").GetPrim()
            UsdPhysics.RigidBodyAPI.Apply(prim).CreateKinematicEnabledAttr(True)
            _custom(prim, "finger", k + 1)
    _usd_parts(stage, parts)
    stage.GetRootLayer().Save()


def _usd_parts(stage, parts: list) -> None:
    """/Gripper/Part with variant set "part": one variant per part, its mesh in its grasp pose."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    holder = UsdGeom.Xform.Define(stage, "/Gripper/Part").GetPrim()
    vset = holder.GetVariantSets().AddVariantSet("part")
    idents = usd_variant_names([p[0] for p in parts])
    for ident, (name, v, f, transform, q) in zip(idents, parts):
        vset.AddVariant(ident)
        vset.SetVariantSelection(ident)
        with vset.GetVariantEditContext():
            mesh = _usd_mesh(stage, "/Gripper/Part/mesh", v, f, _COLOURS["part"], "convexDecomposition")
            mesh.AddTransformOp().Set(_matrix(transform))
            prim = mesh.GetPrim()
            UsdPhysics.RigidBodyAPI.Apply(prim)
            _custom(prim, "partName", name)
            _custom(prim, "verifiedQ", float(q))
    vset.SetVariantSelection(idents[0])


def read_usd_part(path: Path, variant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices part frame (nv,3), faces (nf,3), transform (4,4) column-vector) of one part variant."""
    Gf, Sdf, Tf, Usd, UsdGeom, UsdPhysics, Vt = _pxr()
    stage = Usd.Stage.Open(str(path))
    stage.SetEditTarget(stage.GetSessionLayer())  # select in the session layer: the file stays as is
    holder = stage.GetPrimAtPath("/Gripper/Part")
    holder.GetVariantSets().GetVariantSet("part").SetVariantSelection(variant)
    mesh = UsdGeom.Mesh(stage.GetPrimAtPath("/Gripper/Part/mesh"))
    xf = UsdGeom.Xformable(mesh).GetLocalTransformation()
    return _mesh_arrays(mesh) + (np.array(xf, dtype=np.float64).T,)


def read_usd_mesh(path: Path, prim_path: str) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (nv,3) f8, faces (nf,3) i8) of a triangle mesh prim of a stage."""
    Usd, UsdGeom = _pxr()[3], _pxr()[4]
    stage = Usd.Stage.Open(str(path))  # keep the stage alive while reading
    return _mesh_arrays(UsdGeom.Mesh(stage.GetPrimAtPath(prim_path)))


def _mesh_arrays(mesh) -> tuple[np.ndarray, np.ndarray]:
    pts = np.array(mesh.GetPointsAttr().Get(), dtype=np.float64)
    idx = np.array(mesh.GetFaceVertexIndicesAttr().Get(), dtype=np.int64).reshape(-1, 3)
    return pts, idx


# ----------------------------------------------------------------------------- pictures

def _body_mesh(spec) -> tuple[np.ndarray, np.ndarray]:
    """A plain cylinder standing for the gripper body below the mounting face (pictures only)."""
    import trimesh

    radius = body_radius(spec)
    height = 0.25 * radius
    body = trimesh.creation.cylinder(radius=radius, height=height, sections=64)
    return np.asarray(body.vertices) - [0.0, 0.0, height / 2 + (spec.palm.spigot_height if spec.palm else 0.0)], \
        np.asarray(body.faces, dtype=np.int64)


def picture_bytes(gripper: list, part: tuple[np.ndarray, np.ndarray], spec, caption: str) -> bytes:
    """PNG bytes: the gripper pieces [(vertices, faces, rgb)], the posed part and a caption."""
    try:
        from PIL import Image, ImageDraw
    except ImportError:
        raise GripError("the pictures need pillow: pip install pillow") from None
    import io

    body = _body_mesh(spec)
    pixels = render([*gripper, (part[0], part[1], _COLOURS["part"]), (body[0], body[1], _COLOURS["body"])])
    image = Image.fromarray(pixels, "RGB")
    ImageDraw.Draw(image).text((10, 10), caption, fill=(0, 0, 0))
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=False)
    return out.getvalue()


# ----------------------------------------------------------------------------- the folder

def _is_previous_export(folder: Path) -> bool:
    """A folder this exporter wrote before (its design.json names the generator)."""
    try:
        data = json.loads((folder / "design.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(data, dict) and str(data.get("generator", "")).startswith("gripdesign export")


def check_target(out_dir, parents: bool = False) -> Path:
    """The absolute output folder, refused (GripError) when it cannot be written safely: a
    file, a non-empty folder that is not a previous export, a missing (unless parents) or
    unwritable parent."""
    out = Path(out_dir).expanduser().absolute()
    if out.exists() and not out.is_dir():
        raise GripError("output folder is a file", out)
    if out.is_dir() and any(out.iterdir()) and not _is_previous_export(out):
        raise GripError("output folder exists and holds files that are not a gripdesign export; "
                        "choose another --out", out)
    parent = out.parent
    while parents and not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise GripError("the output folder's parent does not exist" if not parent.exists()
                        else "the output folder's parent is not a folder", parent)
    if not os.access(parent, os.W_OK | os.X_OK) or (out.is_dir() and not os.access(out, os.W_OK | os.X_OK)):
        raise GripError("output folder is not writable", out)
    return out


def _make_parents(out: Path) -> list[Path]:
    """Create the missing ancestors of out; returns them, deepest first."""
    made = []
    p = out.parent
    while not p.exists():
        made.append(p)
        p = p.parent
    for d in reversed(made):
        d.mkdir()
    return made


def _commit(stage: Path, out: Path) -> None:
    """Rename the finished stage folder into place (replacing an empty folder or a previous export)."""
    old = None
    if out.is_dir():
        if any(out.iterdir()):
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.rmdir(old)
            os.rename(out, old)
        else:
            os.rmdir(out)
    os.rename(stage, out)
    if old is not None:
        shutil.rmtree(old)


def _write_carve_pieces(stage: Path, doc: dict, meshes: dict) -> None:
    """carve_<k>_<name>.stl: each carve entry of finger k's tree as its part cut down to the pad's
    neighbourhood (engine.cad.carve_pieces: the pad minus the piece is the pad minus the part),
    named in the entry as "mesh" (None when nothing of the part is near the pad)."""
    from gripdesign.engine.cad import carve_pieces
    from gripdesign.engine.fingers import to_manifold

    safe = {p["part"]: p["image"][len("part_"):-len(".png")] for p in doc["parts"]}
    solids = {n: to_manifold(np.asarray(meshes[n].vertices), np.asarray(meshes[n].faces), n) for n in safe}
    for k, tree in enumerate(doc["cad"]["fingers"], 1):
        for entry, piece in carve_pieces(tree, solids):
            entry["mesh"] = None if piece.is_empty() else f"carve_{k}_{safe[entry['part']]}.stl"
            if entry["mesh"]:
                (stage / entry["mesh"]).write_bytes(stl_bytes(*to_arrays(piece)))


def _write_all(stage: Path, doc: dict, build: GripperBuild, design, meshes: dict, template) -> None:
    """Every file of the export into the stage folder."""
    fingers = [to_arrays(f.solid) for f in build.fingers]
    for (v, f), name in zip(fingers, doc["fingers"]):
        (stage / name).write_bytes(stl_bytes(v, f))
    palm = to_arrays(build.palm) if build.palm is not None else None
    if palm is not None:
        (stage / doc["palm"]).write_bytes(stl_bytes(*palm))
    solids = [f.solid for f in build.fingers] + ([build.palm] if build.palm is not None else [])
    (stage / doc["assembly"]["stl"]).write_bytes(stl_bytes(*union_arrays(solids)))
    parts = [(pg.part, np.asarray(meshes[pg.part].vertices, dtype=np.float64), np.asarray(meshes[pg.part].faces),
              build.pose.transforms[i], pg.verified_q) for i, pg in enumerate(design.parts)]
    slides = [to_arrays(sl.solid) for sl in build.slides]
    write_usd(stage / doc["assembly"]["usd"], doc, fingers, palm, parts, slides)
    _write_carve_pieces(stage, doc, meshes)
    pieces = [(v, f, _COLOURS["finger"][k]) for k, (v, f) in enumerate(fingers)]
    if palm is not None:
        pieces.append((palm[0], palm[1], _COLOURS["palm"]))
    pieces += [(v, f, _COLOURS["slide"]) for v, f in slides]
    for i, (name, v, f, transform, q) in enumerate(parts):
        caption = f"design {design.id} / {template.name} / part {name} / verified Q {q:.3f}"
        (stage / doc["parts"][i]["image"]).write_bytes(picture_bytes(pieces, (_posed(v, transform), f),
                                                                     template.spec, caption))
    text = json.dumps(doc, indent=2, sort_keys=False, allow_nan=False)
    (stage / "design.json").write_text(text + "\n", encoding="utf-8")


def export_design(design, meshes: dict, template, out_dir, force: bool = False, *, mu: float = 0.6,
                  parents: bool = False, loads: dict | None = None) -> dict:
    """Judge and write design `design` (a DesignRecord) into `out_dir`; returns design.json.

    meshes: {part name: PartMesh} for every part of the design (part frames, mm);
    template: a store.templates.Template, or a list of one template's sizes to try,
    smallest first (store.templates.template_series); mu: the project's friction
    coefficient; loads: {part name: N} for the force balance. The verdict is
    engine.buildable.judge's; see write_export.
    """
    out = check_target(out_dir, parents)
    series = list(template) if isinstance(template, (list, tuple)) else [template]
    return write_export(design, meshes, judge(design, meshes, series, mu, loads), out, force, mu=mu, parents=parents)


def write_export(design, meshes: dict, judgement: Judgement, out_dir, force: bool = False, *, mu: float = 0.6,
                 parents: bool = False) -> dict:
    """Write a judged design into `out_dir`; returns design.json.

    A failing verdict refuses the export (GripError naming the template, its size and the
    failing checks) unless force, which writes the chosen pose's full build; nothing is left
    behind on any error: the files are written into a temporary folder beside out_dir and
    renamed. parents: create out_dir's missing parent folders (removed again on failure).
    """
    out = check_target(out_dir, parents)
    verdict, template = judgement.verdict, judgement.template
    if not verdict.passed and not force:
        raise GripError(f"design {design.id}: export refused, {verdict.label}: {'; '.join(verdict.reasons)} "
                        "(--force writes it anyway)")
    build = judgement.build(mu)
    taken: set = set()
    files = {"fingers": [f"finger_{k + 1}.stl" for k in range(3)], "gripper": "gripper.stl", "usd": "gripper.usda",
             "images": [f"part_{_safe_name(pg.part, taken)}.png" for pg in design.parts]}
    if build.palm is not None:
        files["palm"] = "palm.stl"
    doc = design_document(design, template, build, mu, files, force, verdict)
    made, stage = [], None
    try:
        made = _make_parents(out) if parents else []
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
        os.chmod(stage, 0o777 & ~_umask())
        _write_all(stage, doc, build, design, meshes, template)
        _commit(stage, out)
    except BaseException as exc:
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        for d in made:
            with contextlib.suppress(OSError):
                d.rmdir()
        if isinstance(exc, OSError):
            raise GripError(f"cannot write the export ({exc.strerror or exc})", out) from None
        raise
    return doc


def _umask() -> int:
    """The process umask (read without changing it for longer than the call)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
