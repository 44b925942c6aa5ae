"""The shipped example parts: reproducible, watertight, the right size, loadable.

The generator (examples/generate.py, installed as gripdesign.examples.generate)
must rebuild every shipped file byte for byte; every part must load as one
closed, outward-wound solid of the documented size; the STEP writer's output
must read back through cascadio (OpenCASCADE) as the same solid.
"""
from __future__ import annotations

from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings, strategies as st

from gripdesign.examples import generate as gen

SHIPPED = Path(gen.__file__).resolve().parent
MAX_BYTES = 300_000
# extents (x, y, z) mm of each part's bounding box, and how many triangles
EXPECTED = {
    "phone_handset.stl": ((181.09, 64.0, 66.53), (1000, 3000)),
    "bottle.stl": ((64.0, 64.0, 160.0), (800, 3000)),
    "banana.stl": ((162.43, 43.33, 57.69), (800, 3000)),
    "bracket.stl": ((100.0, 60.0, 80.0), (200, 3000)),
    "flange.step": ((100.0, 100.0, 50.0), (400, 3000)),
    "handset_real.stl": ((212.76, 56.0, 66.86), (1000, 3000)),
    "bottle_real.stl": ((65.0, 65.0, 205.0), (800, 3000)),
    "banana_real.stl": ((183.65, 35.18, 50.94), (800, 3000)),
    "milk_carton.stl": ((44.0, 44.0, 160.0), (20, 3000)),
}
EXTENT_TOL = 0.05  # mm
STL_PARTS = [name for name in EXPECTED if name.endswith(".stl")]


def step_to_mesh(path: Path, tmp_path: Path) -> trimesh.Trimesh:
    """Load a STEP file through cascadio as one merged mesh in mm."""
    import cascadio

    glb = tmp_path / (path.stem + ".glb")
    assert cascadio.step_to_glb(str(path), str(glb)) == 0
    scene = trimesh.load(str(glb), file_type="glb")
    mesh = scene.to_mesh() if isinstance(scene, trimesh.Scene) else scene
    mesh.apply_scale(1000.0)  # cascadio writes metres
    mesh.merge_vertices()  # cascadio splits the mesh per B-rep face
    return mesh


def assert_closed_solid(mesh: trimesh.Trimesh) -> None:
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.volume > 0.0
    assert len(mesh.split(only_watertight=False)) == 1


@pytest.fixture(scope="module")
def regenerated(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("examples")
    written = gen.generate(out)
    assert sorted(p.name for p in written) == sorted(EXPECTED)
    return out


def test_parts_table_matches_expected():
    assert sorted(gen.PARTS) == sorted(EXPECTED)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_generator_reproduces_shipped_file(regenerated, name):
    shipped = (SHIPPED / name).read_bytes()
    assert (regenerated / name).read_bytes() == shipped, (
        f"{name} differs from the generator's output: run python examples/generate.py")
    assert len(shipped) < MAX_BYTES


def test_check_passes_on_shipped_and_flags_a_changed_file(regenerated, tmp_path):
    assert gen.check(SHIPPED) == []
    assert gen.main(["--check", "--out", str(regenerated)]) == 0
    for name in EXPECTED:
        (tmp_path / name).write_bytes((regenerated / name).read_bytes())
    data = bytearray((tmp_path / "bottle.stl").read_bytes())
    data[100] ^= 0xFF
    (tmp_path / "bottle.stl").write_bytes(bytes(data))
    (tmp_path / "flange.step").unlink()
    assert gen.check(tmp_path) == ["bottle.stl", "flange.step"]
    assert gen.main(["--check", "--out", str(tmp_path)]) == 1


def test_examples_ship_as_package_data():
    folder = resources.files("gripdesign.examples")
    for name in list(EXPECTED) + ["README.md"]:
        assert folder.joinpath(name).is_file(), name
    readme = folder.joinpath("README.md").read_text(encoding="utf-8")
    for name in EXPECTED:
        assert name in readme


@pytest.mark.parametrize("name", STL_PARTS)
def test_stl_part_is_a_closed_solid_of_the_expected_size(name):
    mesh = trimesh.load(str(SHIPPED / name), file_type="stl")
    assert_closed_solid(mesh)
    extents, (lo, hi) = EXPECTED[name]
    np.testing.assert_allclose(mesh.extents, extents, atol=EXTENT_TOL)
    assert lo <= len(mesh.faces) <= hi
    verts, faces = gen.part_mesh(name)
    assert len(mesh.faces) == len(faces)
    assert mesh.volume == pytest.approx(gen.signed_volume(verts, faces), rel=1e-5)


def test_flange_step_loads_through_cascadio_as_the_generated_solid(tmp_path):
    mesh = step_to_mesh(SHIPPED / "flange.step", tmp_path)
    assert_closed_solid(mesh)
    extents, _ = EXPECTED["flange.step"]
    np.testing.assert_allclose(mesh.extents, extents, atol=EXTENT_TOL)
    verts, faces = gen.part_mesh("flange.step")
    assert mesh.volume == pytest.approx(gen.signed_volume(verts, faces), rel=0.01)
    np.testing.assert_allclose(mesh.bounds, [verts.min(axis=0), verts.max(axis=0)], atol=1e-3)
    # genus 7: the bore and six bolt holes
    assert mesh.euler_number == 2 - 2 * 7


def test_step_header_is_fixed_and_units_are_millimetres():
    text = (SHIPPED / "flange.step").read_text(encoding="ascii")
    assert text.startswith("ISO-10303-21;\nHEADER;")
    assert f"'{gen.STEP_TIME_STAMP}'" in text
    assert "AUTOMOTIVE_DESIGN" in text
    assert "SI_UNIT(.MILLI.,.METRE.)" in text
    assert "MANIFOLD_SOLID_BREP" in text and "CLOSED_SHELL" in text
    assert text.rstrip().endswith("END-ISO-10303-21;")


def test_step_merges_coplanar_triangles_into_faces_with_holes(tmp_path):
    plate = trimesh.creation.box((40.0, 30.0, 10.0))
    hole = trimesh.creation.cylinder(radius=5.0, height=20.0, sections=12)
    verts, faces = gen.canonical(*gen.from_manifold(gen.to_manifold((plate.vertices, plate.faces))
                                             - gen.to_manifold((hole.vertices, hole.faces))))
    text = gen.step_bytes(verts, faces, "plate").decode("ascii")
    assert text.count("ADVANCED_FACE(") == 6 + 12  # box sides + the hole's 12 facets
    assert text.count("FACE_BOUND(") == 2  # the hole in the top and bottom faces
    path = tmp_path / "plate.step"
    path.write_text(text, encoding="ascii")
    mesh = step_to_mesh(path, tmp_path)
    assert_closed_solid(mesh)
    assert mesh.volume == pytest.approx(gen.signed_volume(verts, faces), rel=1e-6)


@settings(max_examples=8, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2**31 - 1), count=st.integers(8, 40))
def test_step_round_trip_preserves_a_convex_polyhedron(tmp_path_factory, seed, count):
    rng = np.random.default_rng(seed)
    hull = trimesh.Trimesh(rng.uniform(-30.0, 30.0, (count, 3))).convex_hull
    verts, faces = gen.canonical(hull.vertices, hull.faces)
    folder = tmp_path_factory.mktemp("hull")
    path = folder / "hull.step"
    path.write_bytes(gen.step_bytes(verts, faces, "hull"))
    mesh = step_to_mesh(path, folder)
    assert_closed_solid(mesh)
    assert mesh.volume == pytest.approx(gen.signed_volume(verts, faces), rel=1e-5)


def test_canonical_order_ignores_input_order():
    verts, faces = gen.bottle()
    rng = np.random.default_rng(7)
    perm = rng.permutation(len(verts))
    inverse = np.empty_like(perm)
    inverse[perm] = np.arange(len(perm))
    shuffled = inverse[faces][rng.permutation(len(faces))]
    shuffled = np.roll(shuffled, 1, axis=1)  # same winding, other first vertex
    a = gen.canonical(verts, faces)
    b = gen.canonical(verts[perm], shuffled)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_canonical_rejects_an_open_mesh():
    verts, faces = gen.bottle()
    with pytest.raises(ValueError, match="open"):
        gen.canonical(verts, faces[1:])


def test_stl_bytes_layout():
    verts, faces = gen.part_mesh("bracket.stl")
    data = gen.stl_bytes(verts, faces, "bracket")
    assert len(data) == 84 + 50 * len(faces)
    assert data[:80].startswith(b"gripdesign example bracket")
    assert int.from_bytes(data[80:84], "little") == len(faces)


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_every_example_loads_through_load_part(name):
    from gripdesign.engine.mesh import load_part

    part = load_part(SHIPPED / name)
    assert part.watertight
    assert part.n_bodies == 1
    # STL and cascadio's per-face GLB repeat shared vertices; nothing else may need repair
    assert all(note.startswith("merged ") and note.endswith(" duplicate vertices")
               for note in part.repairs), part.repairs
    verts, faces = gen.part_mesh(name)
    rel = 0.01 if name.endswith(".step") else 1e-5
    assert part.volume == pytest.approx(gen.signed_volume(verts, faces), rel=rel)
    assert len(part.faces) == len(faces)
    extents, _ = EXPECTED[name]
    np.testing.assert_allclose(part.vertices.max(axis=0) - part.vertices.min(axis=0), extents,
                               atol=EXTENT_TOL)
    assert part.rho > max(extents) / 2


PAPER_PARTS = ["phone_handset.stl", "bottle.stl", "banana.stl"]


@pytest.mark.parametrize("name", PAPER_PARTS)
def test_paper_part_keeps_grasps_at_the_papers_q_min(name):
    """The demo runs at the paper's q_min 0.1: every paper part must keep grasps there.

    Slender parts cannot reach Q = 0.1 on the normative scale (docs/design.md §4), so the
    shapes are compact; 200 contacts (the demo uses 400) keep the test short.
    """
    from gripdesign.engine.contacts import sample_contacts
    from gripdesign.engine.mesh import load_part
    from gripdesign.engine.quality import contact_data, enumerate_fcgs

    part = load_part(SHIPPED / name)
    c = sample_contacts(part, 200, 0)
    cd = contact_data(c.points, c.normals, c.tangents, part.com, part.rho, 0.6, 5)
    kept = enumerate_fcgs(cd, 0.1, rho=part.rho)
    assert len(kept.quality) >= 10
    assert kept.quality.min() > 0.1


REAL_PARTS = ["handset_real.stl", "bottle_real.stl", "banana_real.stl"]


@pytest.mark.parametrize("name", REAL_PARTS)
def test_real_size_parts_keep_grasps_on_the_papers_scale(name):
    """`demo --scale paper` runs these at the paper's q_min 0.1 on its own torque scale: each keeps
    1 to 6 % of its triplets there (200 contacts here; the demo uses 400)."""
    from gripdesign.engine.contacts import sample_contacts
    from gripdesign.engine.mesh import load_part
    from gripdesign.engine.quality import contact_data, enumerate_fcgs
    from gripdesign.engine.scales import PAPER

    part = load_part(SHIPPED / name)
    c = sample_contacts(part, 200, 0)
    cd = contact_data(c.points, c.normals, c.tangents, part.com, PAPER.length(part.rho), 0.6, 5)
    kept = enumerate_fcgs(cd, PAPER.kernel_bound(0.1, 0.6), rho=1.0)
    q = PAPER.scaled(kept.quality, 0.6)
    assert 0.01 <= (q > 0.1).sum() / kept.n_triplets <= 0.06
    assert 0.35 < q.max() < PAPER.factor(0.6)
