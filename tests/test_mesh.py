"""Part loading (engine/mesh.py): formats, units, repairs, refusals, mass properties."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from gripdesign.engine import mesh as mesh_mod
from gripdesign.engine.errors import GripError
from gripdesign.engine.mesh import OPEN_NOTE, PartMesh, load_part, mesh_from_arrays

BOX_SIZE = (10.0, 20.0, 30.0)
BOX_OFFSET = np.array([1.0, 2.0, 3.0])
BOX_VOLUME = 6000.0
BOX_RHO = float(np.linalg.norm(np.array(BOX_SIZE) / 2))


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture
def box() -> trimesh.Trimesh:
    """10 x 20 x 30 mm box centred at (1, 2, 3)."""
    return trimesh.creation.box(BOX_SIZE).apply_translation(BOX_OFFSET)


@pytest.fixture
def sphere() -> trimesh.Trimesh:
    """Icosphere of radius 10 mm (5120 faces) at the origin."""
    return trimesh.creation.icosphere(subdivisions=4, radius=10.0)


def _write(mesh: trimesh.Trimesh, path, file_type=None):
    data = mesh.export(file_type=file_type or path.suffix[1:])
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def _outward(part: PartMesh, centre) -> np.ndarray:
    """Per-face dot of the right-hand normal with (centroid - centre)."""
    tri = part.vertices[part.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return np.einsum("ij,ij->i", normal, tri.mean(axis=1) - centre)


def _box_step(size=(10.0, 10.0, 10.0), prefix=".MILLI.") -> str:
    """A hand-written AP214 STEP: one MANIFOLD_SOLID_BREP box [0,sx]x[0,sy]x[0,sz].

    Six planar ADVANCED_FACEs, 12 EDGE_CURVEs on LINEs, 8 VERTEX_POINTs; the
    length unit is SI_UNIT(prefix, .METRE.) (".MILLI.", ".CENTI." or "$").
    """
    ents: list[str] = []

    def add(text: str) -> str:
        ents.append(text)
        return f"#{len(ents)}"

    def point(c) -> str:
        return add("CARTESIAN_POINT('',(%.6f,%.6f,%.6f))" % tuple(c))

    def direction(d) -> str:
        return add("DIRECTION('',(%.1f,%.1f,%.1f))" % tuple(d))

    corner = {k: tuple(float(size[i]) * k[i] for i in range(3)) for k in np.ndindex(2, 2, 2)}
    vertex = {k: add(f"VERTEX_POINT('',{point(c)})") for k, c in corner.items()}
    edges: dict = {}

    def oriented_edge(a, b) -> str:
        if (b, a) in edges:
            return add(f"ORIENTED_EDGE('',*,*,{edges[(b, a)]},.F.)")
        d = np.subtract(corner[b], corner[a])
        vec = add(f"VECTOR('',{direction(d / np.linalg.norm(d))},1.0)")
        line = add(f"LINE('',{point(corner[a])},{vec})")
        edges[(a, b)] = add(f"EDGE_CURVE('',{vertex[a]},{vertex[b]},{line},.T.)")
        return add(f"ORIENTED_EDGE('',*,*,{edges[(a, b)]},.T.)")

    faces = []
    for axis in range(3):
        for side in (0, 1):
            o1, o2 = (axis + 1) % 3, (axis + 2) % 3
            loop = []
            for i, j in ((0, 0), (1, 0), (1, 1), (0, 1)):
                k = [0, 0, 0]
                k[axis], k[o1], k[o2] = side, i, j
                loop.append(tuple(k))
            loop = loop if side else loop[::-1]  # counter-clockwise seen from outside
            oes = [oriented_edge(a, b) for a, b in zip(loop, loop[1:] + loop[:1])]
            loop_ref = add(f"EDGE_LOOP('',({','.join(oes)}))")
            bound = add(f"FACE_OUTER_BOUND('',{loop_ref},.T.)")
            normal = np.eye(3)[axis] * (1.0 if side else -1.0)
            place = add(f"AXIS2_PLACEMENT_3D('',{point(corner[loop[0]])},{direction(normal)},"
                        f"{direction(np.eye(3)[o1])})")
            plane = add(f"PLANE('',{place})")
            faces.append(add(f"ADVANCED_FACE('',({bound}),{plane},.T.)"))
    shell = add(f"CLOSED_SHELL('',({','.join(faces)}))")
    brep = add(f"MANIFOLD_SOLID_BREP('box',{shell})")
    origin = add(f"AXIS2_PLACEMENT_3D('',{point((0, 0, 0))},{direction((0, 0, 1))},"
                 f"{direction((1, 0, 0))})")
    lu = add(f"( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT({prefix},.METRE.) )")
    au = add("( NAMED_UNIT(*) PLANE_ANGLE_UNIT() SI_UNIT($,.RADIAN.) )")
    su = add("( NAMED_UNIT(*) SI_UNIT($,.STERADIAN.) SOLID_ANGLE_UNIT() )")
    unc = add(f"UNCERTAINTY_MEASURE_WITH_UNIT(LENGTH_MEASURE(1.E-07),{lu},"
              "'distance_accuracy_value','')")
    ctx = add(f"( GEOMETRIC_REPRESENTATION_CONTEXT(3) GLOBAL_UNCERTAINTY_ASSIGNED_CONTEXT(({unc}))"
              f" GLOBAL_UNIT_ASSIGNED_CONTEXT(({lu},{au},{su})) REPRESENTATION_CONTEXT('',''))")
    shape = add(f"ADVANCED_BREP_SHAPE_REPRESENTATION('',({origin},{brep}),{ctx})")
    app = add("APPLICATION_CONTEXT('automotive design')")
    add(f"APPLICATION_PROTOCOL_DEFINITION('international standard','automotive_design',2000,{app})")
    pc = add(f"PRODUCT_CONTEXT('',{app},'mechanical')")
    product = add(f"PRODUCT('box','box','',({pc}))")
    formation = add(f"PRODUCT_DEFINITION_FORMATION('','',{product})")
    pdc = add(f"PRODUCT_DEFINITION_CONTEXT('part definition',{app},'design')")
    pd = add(f"PRODUCT_DEFINITION('design','',{formation},{pdc})")
    pds = add(f"PRODUCT_DEFINITION_SHAPE('','',{pd})")
    add(f"SHAPE_DEFINITION_REPRESENTATION({pds},{shape})")
    body = "\n".join(f"#{i + 1}={t};" for i, t in enumerate(ents))
    return ("ISO-10303-21;\nHEADER;\nFILE_DESCRIPTION(('box'),'2;1');\n"
            "FILE_NAME('box.step','2024-01-01T00:00:00',(''),(''),'','','');\n"
            "FILE_SCHEMA(('AUTOMOTIVE_DESIGN { 1 0 10303 214 1 1 1 1 }'));\nENDSEC;\n"
            f"DATA;\n{body}\nENDSEC;\nEND-ISO-10303-21;\n")


def _assert_box(part: PartMesh, scale: float = 1.0, tol: float = 1e-9) -> None:
    """Volume, com and rho of the fixture box scaled by `scale`, relative tolerance tol."""
    assert part.watertight and part.n_bodies == 1
    assert part.volume == pytest.approx(BOX_VOLUME * scale**3, rel=tol)
    np.testing.assert_allclose(part.com, BOX_OFFSET * scale, rtol=0, atol=tol * 30 * scale)
    assert part.rho == pytest.approx(BOX_RHO * scale, rel=tol)
    assert np.all(_outward(part, part.com) > 0)


# ----------------------------------------------------------------------------- formats
@pytest.mark.parametrize("name, file_type, tol", [
    ("box.stl", "stl", 1e-7),            # binary STL: float32 coordinates
    ("box.stl", "stl_ascii", 1e-7),
    ("box.obj", "obj", 1e-9),
    ("box.ply", "ply", 1e-7),
    ("box.off", "off", 1e-9),
    ("box.glb", "glb", 1e-7),
    ("BOX.STL", "stl", 1e-7),            # extension case does not matter
])
def test_format_round_trip(tmp_path, box, name, file_type, tol):
    part = load_part(_write(box, tmp_path / name, file_type))
    _assert_box(part, tol=tol)
    assert part.vertices.dtype == np.float64 and part.faces.dtype == np.int64
    assert part.vertices.shape == (8, 3) and part.faces.shape == (12, 3)
    assert not part.vertices.flags.writeable and not part.faces.flags.writeable


def test_stl_records_vertex_merge(tmp_path, box):
    part = load_part(_write(box, tmp_path / "box.stl"))
    assert part.repairs == ("merged 28 duplicate vertices",)  # 36 soup vertices -> 8


def test_gltf_with_external_buffers(tmp_path, box):
    files = box.export(file_type="gltf")
    for fname, data in files.items():
        (tmp_path / fname).write_bytes(data)
    gltf = next(tmp_path.glob("*.gltf"))
    _assert_box(load_part(gltf), tol=1e-7)


def test_scene_geometries_are_concatenated_with_transforms(tmp_path):
    scene = trimesh.Scene()
    unit = trimesh.creation.box((2.0, 2.0, 2.0))
    move = trimesh.transformations.translation_matrix
    scene.add_geometry(unit, node_name="a", transform=move([10, 0, 0]))
    scene.add_geometry(unit, node_name="b", transform=move([0, 0, 0]))
    mirrored = np.diag([-1.0, 1.0, 1.0, 1.0]) @ move([-30, 0, 0])  # x -> 30 - x: mirrored copy at x = 30
    scene.add_geometry(unit, node_name="c", transform=mirrored)
    path = tmp_path / "scene.glb"
    path.write_bytes(scene.export(file_type="glb"))
    part = load_part(path)
    assert part.n_bodies == 3 and part.watertight
    assert part.volume == pytest.approx(24.0, rel=1e-7)
    np.testing.assert_allclose(part.com, [40.0 / 3.0, 0, 0], atol=1e-6)
    assert not any("winding" in r for r in part.repairs)  # mirrored instance stays outward


@pytest.mark.parametrize("suffix", [".step", ".stp", ".STEP"])
def test_step_box_in_mm(tmp_path, suffix):
    path = tmp_path / f"box{suffix}"
    path.write_text(_box_step((10.0, 20.0, 30.0)))
    part = load_part(path)
    assert part.watertight and part.n_bodies == 1
    assert part.faces.shape == (12, 3) and part.vertices.shape == (8, 3)
    assert part.volume == pytest.approx(6000.0, rel=1e-6)  # cascadio writes float32 metres
    np.testing.assert_allclose(part.com, [5.0, 10.0, 15.0], atol=1e-5)
    assert part.rho == pytest.approx(BOX_RHO, rel=1e-6)
    assert "merged 16 duplicate vertices" in part.repairs  # one GLB patch per B-rep face
    assert np.all(_outward(part, part.com) > 0)


@pytest.mark.parametrize("prefix, scale", [(".CENTI.", 10.0), ("$", 1000.0)])
def test_step_carries_its_own_units(tmp_path, prefix, scale):
    path = tmp_path / "cube.step"
    path.write_text(_box_step((1.0, 1.0, 1.0), prefix))
    part = load_part(path, units="in")  # ignored for STEP
    assert part.volume == pytest.approx(scale**3, rel=1e-6)
    np.testing.assert_allclose(part.vertices.max(axis=0), [scale] * 3, rtol=1e-6)
    assert any("ignored" in r for r in part.repairs)


def test_step_garbage_is_refused(tmp_path):
    path = tmp_path / "bad.step"
    path.write_text("ISO-10303-21;\nthis is not a step file\n")
    with pytest.raises(GripError, match="STEP") as err:
        load_part(path)
    assert str(path) in str(err.value)


# ----------------------------------------------------------------------------- units
@pytest.mark.parametrize("units, scale", [("mm", 1.0), ("cm", 10.0), ("m", 1000.0), ("in", 25.4)])
def test_units_scale_to_mm(tmp_path, box, units, scale):
    part = load_part(_write(box, tmp_path / "box.obj"), units=units)
    _assert_box(part, scale=scale, tol=1e-9)


def test_unknown_units_refused(tmp_path, box):
    path = _write(box, tmp_path / "box.obj")
    with pytest.raises(GripError, match="unknown units 'ft'") as err:
        load_part(path, units="ft")
    assert err.value.path == str(path)


# ----------------------------------------------------------------------------- repairs
def test_soup_with_flipped_faces_is_repaired(box):
    tri = box.triangles.copy()             # (12, 3, 3): every face has its own vertices
    tri[[1, 4, 7]] = tri[[1, 4, 7]][:, ::-1]
    part = mesh_from_arrays(tri.reshape(-1, 3), np.arange(36).reshape(12, 3))
    assert "merged 28 duplicate vertices" in part.repairs
    assert "fixed winding of 3 faces" in part.repairs
    _assert_box(part)


def test_inside_out_mesh_is_reversed(sphere):
    part = mesh_from_arrays(sphere.vertices, sphere.faces[:, ::-1])
    assert part.repairs == (f"fixed winding of {len(sphere.faces)} faces",)
    assert part.volume == pytest.approx(sphere.volume, rel=1e-12)
    assert np.all(_outward(part, np.zeros(3)) > 0)


def test_flip_keeps_first_vertex(box):
    faces = box.faces.copy()
    faces[0] = faces[0][::-1]
    part = mesh_from_arrays(box.vertices, faces)
    assert part.faces[0, 0] == faces[0, 0]  # re-wound as (v0, v2, v1)
    np.testing.assert_array_equal(part.faces[1:], box.faces[1:])


def test_degenerate_duplicate_and_unused_are_removed(box):
    v = np.vstack([box.vertices, [[99.0, 99.0, 99.0]]])
    faces = np.vstack([box.faces, box.faces[[2, 5]], box.faces[[3]][:, [1, 0, 2]], [[0, 0, 1]]])
    part = mesh_from_arrays(v, faces)
    assert "removed 1 unused vertices" in part.repairs
    assert "removed 1 degenerate faces" in part.repairs
    assert "removed 3 duplicate faces" in part.repairs
    assert part.faces.shape == (12, 3)
    _assert_box(part)


def test_tolerance_merge_closes_cracks(box):
    tri = box.triangles.reshape(-1, 3).copy()
    tri += np.random.default_rng(3).uniform(-1, 1, tri.shape) * 1e-9  # far below 1e-6 * diag
    part = mesh_from_arrays(tri, np.arange(36).reshape(12, 3))
    assert part.vertices.shape == (8, 3) and part.watertight
    assert part.volume == pytest.approx(BOX_VOLUME, rel=1e-9)


def test_small_hole_is_filled(sphere):
    part = mesh_from_arrays(sphere.vertices, sphere.faces[1:])
    assert "filled 1 small holes (up to 3 edges)" in part.repairs
    assert part.watertight and part.faces.shape == sphere.faces.shape
    assert part.volume == pytest.approx(sphere.volume, rel=1e-12)


def test_small_quad_hole_is_filled():
    fine = trimesh.creation.icosphere(subdivisions=5, radius=10.0)  # edges ~0.35 mm
    adjacency = fine.face_adjacency[0]  # two faces sharing an edge -> a 4-edge hole
    keep = np.setdiff1d(np.arange(len(fine.faces)), adjacency)
    part = mesh_from_arrays(fine.vertices, fine.faces[keep])
    assert "filled 1 small holes (up to 4 edges)" in part.repairs
    assert part.watertight
    assert part.volume == pytest.approx(fine.volume, rel=1e-4)


def test_large_hole_is_not_filled(sphere):
    adjacency = sphere.face_adjacency[0]  # 4 edges, perimeter ~2.9 mm > 5 % of the 34.6 mm diagonal
    keep = np.setdiff1d(np.arange(len(sphere.faces)), adjacency)
    _refused(lambda: mesh_from_arrays(sphere.vertices, sphere.faces[keep], source="s"), "s",
             "4 open edges")


def test_cavity_faces_inward(sphere):
    inner = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    v = np.vstack([sphere.vertices, inner.vertices])
    f = np.vstack([sphere.faces, inner.faces + len(sphere.vertices)])  # both outward as given
    part = mesh_from_arrays(v, f)
    assert part.n_bodies == 2
    assert f"fixed winding of {len(inner.faces)} faces" in part.repairs
    assert part.volume == pytest.approx(sphere.volume - inner.volume, rel=1e-12)
    np.testing.assert_allclose(part.com, 0.0, atol=1e-9)
    outward = _outward(part, np.zeros(3))
    assert np.all(outward[: len(sphere.faces)] > 0) and np.all(outward[len(sphere.faces):] < 0)


def test_two_bodies(box):
    other = trimesh.creation.box((2.0, 2.0, 2.0)).apply_translation([50.0, 0.0, 0.0])
    both = trimesh.util.concatenate([box, other])
    part = mesh_from_arrays(both.vertices, both.faces)
    assert part.n_bodies == 2 and part.watertight
    assert part.volume == pytest.approx(6008.0, rel=1e-12)
    np.testing.assert_allclose(part.com, (6000 * BOX_OFFSET + 8 * np.array([50.0, 0, 0])) / 6008,
                               atol=1e-9)


# ----------------------------------------------------------------------------- analytic values
def test_box_mass_properties(box):
    _assert_box(mesh_from_arrays(box.vertices, box.faces), tol=1e-12)


def test_icosphere_mass_properties(sphere):
    part = mesh_from_arrays(sphere.vertices + [5.0, -7.0, 2.0], sphere.faces)
    assert part.volume == pytest.approx(sphere.volume, rel=1e-12)  # trimesh's own integral
    assert part.volume == pytest.approx(4.0 / 3.0 * np.pi * 1000.0, rel=3e-3)  # inscribed
    np.testing.assert_allclose(part.com, [5.0, -7.0, 2.0], atol=1e-9)
    assert part.rho == pytest.approx(10.0, abs=1e-9)


def test_allow_open_uses_convex_hull(box):
    part = mesh_from_arrays(box.vertices, box.faces[2:], allow_open=True)  # one side missing
    assert not part.watertight
    assert OPEN_NOTE in part.repairs
    assert part.volume == pytest.approx(BOX_VOLUME, rel=1e-12)
    np.testing.assert_allclose(part.com, BOX_OFFSET, atol=1e-12)
    assert np.all(_outward(part, part.com) > 0)


def test_allow_open_keeps_closed_meshes_exact(sphere):
    part = mesh_from_arrays(sphere.vertices, sphere.faces, allow_open=True)
    assert part.watertight and OPEN_NOTE not in part.repairs


# ----------------------------------------------------------------------------- refusals
def _refused(call, path, match):
    with pytest.raises(GripError, match=match) as err:
        call()
    assert str(path) in str(err.value) and err.value.path == str(path)
    assert "\n" not in str(err.value)


def test_open_mesh_refused(tmp_path, box):
    path = _write(trimesh.Trimesh(box.vertices, box.faces[2:], process=False), tmp_path / "o.stl")
    _refused(lambda: load_part(path), path, "not watertight.*4 open edges.*--allow-open")


def test_non_manifold_refused(box):
    other = trimesh.creation.box((10.0, 20.0, 30.0)).apply_translation(BOX_OFFSET + [10.0, 20.0, 0])
    both = trimesh.util.concatenate([box, other])  # share one vertical edge
    _refused(lambda: mesh_from_arrays(both.vertices, both.faces, source="pair"), "pair",
             "non-manifold")


def test_moebius_refused_even_when_open_allowed():
    k = 24
    s = np.linspace(0, 2 * np.pi, k, endpoint=False)
    rows = []
    for w in (-1.0, 1.0):
        rows.append(np.stack([(10 + w * np.cos(s / 2)) * np.cos(s),
                              (10 + w * np.cos(s / 2)) * np.sin(s), w * np.sin(s / 2)], axis=1))
    v = np.vstack(rows)  # vertex i: (s_i, w=-1); k + i: (s_i, w=+1)
    faces = []
    for i in range(k):
        j = (i + 1) % k
        a, b, c, d = i, k + i, (j if j else k), (k + j if j else 0)  # half twist at the seam
        faces += [[a, c, b], [b, c, d]]
    _refused(lambda: mesh_from_arrays(v, np.array(faces), source="strip", allow_open=True),
             "strip", "not orientable")


def test_nan_refused(tmp_path, box):
    v = box.vertices.copy()
    v[3, 1] = np.nan
    _refused(lambda: mesh_from_arrays(v, box.faces, source="nan.obj"), "nan.obj", "NaN")
    v[3, 1] = np.inf
    _refused(lambda: mesh_from_arrays(v, box.faces, source="inf.obj"), "inf.obj", "NaN or infinite")


def test_nan_in_file_refused(tmp_path):
    path = tmp_path / "nan.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n")
    _refused(lambda: load_part(path), path, "NaN")


@pytest.mark.parametrize("name", ["empty.stl", "empty.obj", "empty.step", "empty.glb"])
def test_empty_file_refused(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(b"")
    _refused(lambda: load_part(path), path, "empty")


@pytest.mark.parametrize("name", ["junk.stl", "junk.ply", "junk.glb", "junk.off", "junk.obj",
                                  "junk.gltf", "junk.stp"])
def test_garbage_refused(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(1).integers(0, 256, 3000, dtype=np.uint8).tobytes())
    _refused(lambda: load_part(path), path,
             "cannot read|no triangles|truncated or corrupt|not watertight")


def test_truncated_binary_stl_refused(tmp_path, box):
    data = box.export(file_type="stl")
    path = tmp_path / "cut.stl"
    path.write_bytes(data[:-30])
    _refused(lambda: load_part(path), path,
             r"declares 12 triangles \(684 bytes\) but the file has 654")


def test_truncated_ascii_stl_refused(tmp_path, box):
    text = box.export(file_type="stl_ascii")
    path = tmp_path / "cut.stl"
    path.write_text(text[: len(text) // 2])
    _refused(lambda: load_part(path), path, "truncated")


def test_flat_closed_mesh_refused():
    v = [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]]
    f = [[0, 1, 2], [0, 2, 3], [1, 0, 3], [1, 3, 2]]  # a flattened tetrahedron: closed, volume 0
    _refused(lambda: mesh_from_arrays(v, f, source="flat"), "flat", "zero or negative volume")


def test_squashed_box_refused(box):
    v = box.vertices * [1.0, 1.0, 0.0]
    _refused(lambda: mesh_from_arrays(v, box.faces, source="squashed"), "squashed",
             "zero or negative volume")  # sides degenerate; top and bottom coincide


def test_too_few_faces_refused():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    _refused(lambda: mesh_from_arrays(v, [[0, 2, 1], [0, 1, 3], [1, 2, 3]], source="t3"), "t3",
             "only 3 usable faces")


@pytest.mark.parametrize("faces, match", [
    ([[0, 1, 9]], "out of range"),
    ([[0.5, 1, 2]], "integers"),
    ([[0, 1]], "triangles"),
    (np.zeros((0, 3), dtype=int), "triangles"),
])
def test_bad_arrays_refused(faces, match):
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]
    _refused(lambda: mesh_from_arrays(v, faces, source="arr"), "arr", match)


def test_unknown_extension_refused(tmp_path, box):
    path = tmp_path / "box.xyz"
    path.write_text("0 0 0\n")
    _refused(lambda: load_part(path), path, "unknown part format '.xyz'")


def test_directory_refused(tmp_path):
    path = tmp_path / "folder.stl"
    path.mkdir()
    _refused(lambda: load_part(path), path, "directory")


def test_missing_file_refused(tmp_path):
    path = tmp_path / "nope.stl"
    _refused(lambda: load_part(path), path, "no such file")


def test_point_cloud_refused(tmp_path):
    path = tmp_path / "cloud.ply"
    cloud = trimesh.PointCloud(np.random.default_rng(0).random((20, 3)))
    path.write_bytes(cloud.export(file_type="ply"))
    _refused(lambda: load_part(path), path, "no triangles")


def test_face_limit(monkeypatch, tmp_path, sphere):
    monkeypatch.setattr(mesh_mod, "MAX_FACES", 1000)
    _refused(lambda: mesh_from_arrays(sphere.vertices, sphere.faces, source="big"), "big",
             "5,120 faces, over the 1,000 face limit")
    path = _write(sphere, tmp_path / "big.stl")
    _refused(lambda: load_part(path), path, "5120 triangles, over the 1,000 face limit")


def test_file_size_limit(monkeypatch, tmp_path, box):
    monkeypatch.setattr(mesh_mod, "MAX_FILE_BYTES", 100)
    path = _write(box, tmp_path / "box.stl")
    _refused(lambda: load_part(path), path, "over the 0 MiB limit")


def test_flat_open_mesh_refused_even_when_open_allowed():
    v = [[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0], [5, 5, 0]]
    f = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4]]
    _refused(lambda: mesh_from_arrays(v, f, source="sheet", allow_open=True), "sheet",
             "convex hull has no volume")


def test_unreadable_file_refused(monkeypatch, tmp_path, box):
    path = _write(box, tmp_path / "box.stl")

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(mesh_mod, "open", denied, raising=False)
    _refused(lambda: load_part(path), path, "cannot read file .Permission denied")


def test_string_path_accepted(tmp_path, box):
    _assert_box(load_part(str(_write(box, tmp_path / "box.off"))))
