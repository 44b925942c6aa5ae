"""The physics check of an exported design: `gripdesign simulate`, `export --simulate`, `solve --simulate K`.

``simulate_folder`` reads an export back (design.json, finger_k.stl, palm.stl, the slide bodies and
every part's mesh and grasp pose from gripper.usda), so the simulated geometry is the exported
geometry and an export bug shows up here; splits every mesh into convex pieces (engine.convex,
cached under <project>/cache/pieces/ by mesh hash and settings); runs the test sequence on one
MuJoCo model per part (engine.simmodel, engine.simrun); writes sim_<part>.png (the grasp at the end
of the shake: engine.simview) and sim_<part>.xml (the model, for MuJoCo's viewer) into the folder,
adds "simulation" to its design.json (atomically), and stores the rows (store.designs, one
transaction). ``simulate_design`` exports a stored design first; ``simulate_top`` does that for the
best K buildable designs and ranks them. docs/simulate.md explains the model and the figures.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gripdesign.engine.errors import GripError

GENERATOR = "gripdesign simulate 1"
CACHE_DIR = Path("cache") / "pieces"
CUTS_VERSION = "3"  # bump when engine.convex's decomposition or the cache format changes (invalidates the cache)
FIXED_CONCAVITY_MM = 5.0  # palm and slide bodies: a part touches them only once it has failed
IMBALANCE_NOTE = 0.05  # a net set force above this fraction of their sum is named in a failing part's reason


@dataclass(frozen=True)
class SimulateRequest:
    """``gripdesign simulate`` options: the design, its template (default: the project's), the folder."""

    design_id: int
    template: str | None = None
    out: Path | None = None


def require_engine(settings=None) -> None:
    """GripError with the install hint unless MuJoCo (and coacd, when chosen) import."""
    from gripdesign.engine.simmodel import mujoco_module

    mujoco_module()
    if settings is not None and settings.simulate.decomposer == "coacd":
        from gripdesign.engine.convex import coacd_module

        coacd_module()


def actuator_of(template, doc: dict, total_force: float):
    """How this template's fingers are driven (engine.simmodel.Actuation): the ONE place that decides.

    kind: the template's ``actuator`` (templates/*.toml): "pneumatic" (one set force per slide) is
    simulated as a constant force, "position" (the actuators hold their position; centric grippers,
    electric slides) as a force-limited position servo ("electric"). Set forces: the ones the
    buildability check chose (design.json ``checks.forces_balance.forces_n``) when present, else
    total_force / 3 per finger.
    """
    from gripdesign.engine.simmodel import Actuation

    kind = "pneumatic" if template.spec.actuator == "pneumatic" else "electric"
    forces = (doc.get("checks", {}).get("forces_balance") or {}).get("forces_n")
    source = "design.json (checks.forces_balance)"
    if not forces or len(forces) != 3 or any(f is None for f in forces):
        forces, source = [total_force / 3.0] * 3, "grasp.finger_force_n / 3"
    reserve = float(doc["checks"]["jaw_travel"]["grip_reserve_mm"])
    act = Actuation(kind=kind, forces_n=tuple(float(f) for f in forces), synchronized=template.kind == "centric",
                    reserve_mm=max(reserve, 0.1))
    return act, source


# ----------------------------------------------------------------------------- reading the export back

def _read_json(path: Path) -> dict:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GripError("no design.json: not an export folder", path.parent) from None
    except (OSError, ValueError) as exc:
        raise GripError(f"cannot read design.json ({type(exc).__name__})", path) from None
    if not isinstance(doc, dict) or not str(doc.get("generator", "")).startswith("gripdesign export"):
        raise GripError("design.json was not written by gripdesign export", path)
    return doc


def _stl(folder: Path, name: str):
    from gripdesign.engine.mesh import load_part

    if not (folder / name).is_file():
        raise GripError(f"the export lacks {name}", folder)
    return load_part(folder / name)


def read_export(folder: Path) -> dict:
    """{doc, fingers: [PartMesh], palm: PartMesh | None, slides: [(v, f)], parts: [(entry, PartMesh,
    transform (4,4))]} of an export folder, read from its files."""
    from gripdesign.engine.mesh import mesh_from_arrays
    from gripdesign.workflows.writers import read_usd_mesh, read_usd_part, usd_variant_names

    doc = _read_json(folder / "design.json")
    usd = folder / doc["assembly"]["usd"]
    if not usd.is_file():
        raise GripError(f"the export lacks {usd.name}", folder)
    fingers = [_stl(folder, name) for name in doc["fingers"]]
    palm = _stl(folder, doc["palm"]) if doc.get("palm") else None
    slides = [read_usd_mesh(usd, f"/Gripper/Slides/slide_{k + 1}") for k in range(3) if "slide" in doc["jaws"][k]]
    parts = []
    for ident, entry in zip(usd_variant_names([p["part"] for p in doc["parts"]]), doc["parts"]):
        v, f, transform = read_usd_part(usd, ident)
        if not np.allclose(transform, entry["transform"], atol=1e-6):
            raise GripError(f"part {entry['part']!r}: the USD stage and design.json disagree on its grasp pose", usd)
        parts.append((entry, mesh_from_arrays(v, f, source=f"{usd.name}:{ident}"), np.asarray(entry["transform"])))
    return {"doc": doc, "fingers": fingers, "palm": palm, "slides": slides, "parts": parts}


# ----------------------------------------------------------------------------- convex pieces, cached

def _cache_key(vertices: np.ndarray, faces: np.ndarray, method: str, tol: float, max_pieces: int) -> str:
    h = hashlib.sha256(f"{method}:{CUTS_VERSION}:{tol!r}:{max_pieces}".encode())
    h.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def _load_pieces(path: Path):
    from gripdesign.engine.convex import Pieces

    try:
        with np.load(path, allow_pickle=False) as z:
            n = int(z["n"])
            meta = json.loads(str(z["meta"]))
            return Pieces(tuple(z[f"p{i}"] for i in range(n)), float(meta["concavity"]), meta["method"],
                          bool(meta["exact"]), float(meta["depth"]))
    except (OSError, ValueError, KeyError, zipfile.BadZipFile):
        return None


def _save_pieces(path: Path, pieces) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    meta = json.dumps({"concavity": pieces.concavity, "method": pieces.method, "exact": pieces.exact,
                       "depth": pieces.depth})
    arrays = {f"p{i}": h for i, h in enumerate(pieces.hulls)}
    np.savez(buf, n=np.array(len(pieces.hulls)), meta=np.array(meta), **arrays)
    _atomic_write(path, buf.getvalue())


def pieces_for(root: Path, jobs: list, max_pieces: int, method: str, workers: int | None = None, tick=None) -> list:
    """engine.convex.Pieces of every (PartMesh, tol mm) job, in order: the cached ones read back, the
    others (each distinct mesh once) computed by `workers` processes (default: ``default_workers``),
    the largest first, and cached. Each mesh's pieces depend on that mesh alone, so they do not
    depend on the number of workers (tests/test_simulate.py)."""
    keys = [_cache_key(m.vertices, m.faces, method, tol, max_pieces) for m, tol in jobs]
    found = {k: _load_pieces(root / CACHE_DIR / f"{k}.npz") for k in dict.fromkeys(keys)}
    todo = {k: job for k, job in zip(keys, jobs) if found[k] is None}
    order = sorted(todo, key=lambda k: -len(todo[k][0].faces))
    args = [(todo[k][0].vertices, todo[k][0].faces, todo[k][1], max_pieces, method) for k in order]
    workers = min(len(args), workers or default_workers())
    for i, pieces in enumerate(_compute_pieces(args, workers)):
        found[order[i]] = pieces
        (tick or (lambda *a: None))("convex pieces", i + 1, len(args))
        try:
            _save_pieces(root / CACHE_DIR / f"{order[i]}.npz", pieces)
        except OSError:  # a read-only project still simulates, without a cache
            pass
    return [found[k] for k in keys]


def default_workers() -> int:
    """Worker processes for the convex pieces: inside the `gripdesign` command the cores this process
    may run on; 1 (none spawned) elsewhere, since a spawned worker first re-runs the caller's main
    module (a script without an ``if __name__ == "__main__"`` guard, an embedding interpreter)."""
    if Path(getattr(sys.modules.get("__main__"), "__file__", None) or "").name != "gripdesign":
        return 1
    from gripdesign.engine.executors import usable_cores

    return usable_cores()


def _compute_pieces(args: list, workers: int):
    """engine.convex.convex_pieces(*a) for a in args, in order: here, or in `workers` spawned
    processes (spawn, not fork: this process may hold DuckDB's and MuJoCo's threads)."""
    from gripdesign.engine.convex import convex_pieces

    if workers <= 1:
        yield from (convex_pieces(*a) for a in args)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    done = 0
    try:
        with ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            for pieces in pool.map(convex_pieces, *zip(*args)):
                done += 1
                yield pieces
    except BrokenProcessPool:  # no workers here (an embedding interpreter, a script without a __main__ guard)
        yield from (convex_pieces(*a) for a in args[done:])


def _atomic_write(path: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


# ----------------------------------------------------------------------------- the scene

def _all_pieces(root: Path, exp: dict, sim, tick) -> tuple[list, object, list]:
    """(pieces of the fingers, of the palm or None, of the parts) of a read-back export, computed
    together (pieces_for: in parallel over the meshes not in the cache)."""
    jobs = [(m, sim.concavity_mm) for m in exp["fingers"]] + [(m, sim.concavity_mm) for _, m, _ in exp["parts"]]
    jobs += [(exp["palm"], FIXED_CONCAVITY_MM)] if exp["palm"] is not None else []
    found = pieces_for(root, jobs, sim.max_pieces, sim.decomposer, tick=tick)
    k = len(exp["fingers"])
    return found[:k], (found[-1] if exp["palm"] is not None else None), found[k:k + len(exp["parts"])]


def _scene(exp: dict, act, mu: float, finger_pieces: list, palm_pieces):
    """(SimScene, decomposition report {mesh: {...}}) of a read-back export."""
    from gripdesign.engine.simmodel import SimFinger, SimScene

    doc = exp["doc"]
    travel = doc["checks"]["jaw_travel"]
    stroke, reach = float(travel["stroke_mm"]), float(travel["travel_mm"])
    report, fingers, fixed, fixed_meshes = {}, [], [], []
    for k, (mesh, pieces) in enumerate(zip(exp["fingers"], finger_pieces)):
        report[doc["fingers"][k]] = _piece_report(pieces)
        fingers.append(SimFinger(pieces.hulls, mesh.vertices, mesh.faces,
                                 np.asarray(doc["jaws"][k]["closing_direction"], dtype=np.float64), -stroke,
                                 reach - stroke))
    if exp["palm"] is not None:
        report[doc["palm"]] = _piece_report(palm_pieces)
        fixed.append(palm_pieces.hulls)
        fixed_meshes.append((exp["palm"].vertices, exp["palm"].faces))
    for v, f in exp["slides"]:  # boxes: their own hull
        fixed.append((np.asarray(v, dtype=np.float64),))
        fixed_meshes.append((np.asarray(v, dtype=np.float64), np.asarray(f)))
    return SimScene(tuple(fingers), tuple(fixed), tuple(fixed_meshes), act, float(mu)), report


def _piece_report(pieces) -> dict:
    return {"pieces": len(pieces.hulls), "concavity_mm": round(pieces.concavity, 4), "depth_mm": round(pieces.depth, 4),
            "method": pieces.method, "exact_partition": pieces.exact}


def _mass(row: dict, mesh, sim) -> tuple[float, str, float]:
    """(mass kg, where it comes from, shake m/s^2) of a part's catalog row."""
    if row.get("mass") is not None:
        mass, source = float(row["mass"]), "--mass"
    else:
        mass, source = sim.density_kg_m3 * float(mesh.volume) * 1e-9, f"density {sim.density_kg_m3:g} kg/m^3"
    accel = row.get("accel")
    return mass, source, float(accel) if accel else sim.shake_accel


def _sim_part(entry: dict, mesh, pieces, transform, row: dict, sim):
    from gripdesign.engine.simmodel import SimPart

    inv = np.linalg.inv(transform)
    contacts = np.asarray(entry["points_gripper"], dtype=np.float64) @ inv[:3, :3].T + inv[:3, 3]
    mass, source, accel = _mass(row, mesh, sim)
    part = SimPart(entry["part"], pieces.hulls, mesh.vertices, mesh.faces, transform, mass, contacts,
                   np.asarray(entry["finger_stroke_mm"], dtype=np.float64), accel)
    return part, source, _piece_report(pieces)


# ----------------------------------------------------------------------------- verdicts

def imbalance(scene) -> tuple[float, np.ndarray]:
    """(N, unit direction (3,)) of the net of the set forces along the closing directions (0 for
    coupled centric jaws, whose mechanism takes the difference)."""
    if scene.actuation.synchronized:
        return 0.0, np.zeros(3)
    net = sum(f * np.asarray(x.axis) for f, x in zip(scene.actuation.forces_n, scene.fingers))
    size = float(np.linalg.norm(net))
    return size, (net / size if size > 0 else np.zeros(3))


def verdict(run, sim, imbalance_n: float, direction: np.ndarray, total_force: float) -> dict:
    """holds, worst slip and force ratio over the phases, the first failing phase and why."""
    done = [p for p in run.phases if p.simulated]
    slip_mm = max((p.slip_mm for p in done), default=0.0)
    slip_deg = max((p.slip_deg for p in done), default=0.0)
    ratio = min((p.min_force_ratio for p in done), default=0.0)
    failed, reason = None, ""
    diverged = [f"{name} x{n}" for name, n in run.warnings if name in ("BADQACC", "BADQPOS", "BADQVEL")]
    if diverged:
        failed, reason = run.phases[0].name, f"the simulation diverged (MuJoCo warnings {', '.join(diverged)})"
    for p in run.phases if failed is None else ():
        if not p.held:
            failed = p.name
            reason = (f"dropped in {p.name}" if run.dropped_in == p.name or not p.simulated
                      else f"lost a finger's contact in {p.name}")
            break
        if p.slip_mm > sim.slip_mm or p.slip_deg > sim.slip_deg:
            failed = p.name
            reason = (f"slips {p.slip_mm:.2f} mm / {p.slip_deg:.2f} deg by the end of {p.name} "
                      f"(limits {sim.slip_mm:g} mm, {sim.slip_deg:g} deg)")
            break
    if failed is not None:
        if imbalance_n > IMBALANCE_NOTE * total_force:
            reason += (f"; the set forces do not balance: a net {imbalance_n:.1f} N along "
                       f"({direction[0]:.2f}, {direction[1]:.2f}, {direction[2]:.2f}) pushes the part until a "
                       "finger gives way or reaches its end stop")
        elif ratio <= 1.02:
            reason += "; a contact is at its friction limit (force ratio 1)"
    return {"holds": failed is None, "held": all(p.held for p in run.phases), "slip_mm": slip_mm,
            "slip_deg": slip_deg, "min_force_ratio": ratio, "failed_phase": failed, "reason": reason,
            "mujoco_warnings": dict(run.warnings)}


# ----------------------------------------------------------------------------- pictures

def picture(model, scene, part, run, caption: str) -> tuple[bytes, str]:
    """(PNG bytes, renderer) of the part at the end of its sequence (module docstring)."""
    from PIL import Image, ImageDraw

    from gripdesign.engine.render import render
    from gripdesign.engine.simview import offscreen, posed_meshes

    pixels, how = offscreen(model, run.qpos)
    if pixels is None:
        pixels = render(posed_meshes(scene, part, run.final_pose, run.final_q))
        how = f"renderer: gripdesign's software renderer (no OpenGL: {how})"
    image = Image.fromarray(pixels, "RGB")
    ImageDraw.Draw(image).text((10, 10), caption, fill=(0, 0, 0))
    ImageDraw.Draw(image).text((10, image.height - 20), how, fill=(90, 90, 90))
    out = io.BytesIO()
    image.save(out, format="PNG", optimize=False)
    return out.getvalue(), how


def _sim_name(image: str, suffix: str) -> str:
    """sim_<name>.<suffix> beside the export's part_<name>.png."""
    stem = image[len("part_"):] if image.startswith("part_") else image
    return f"sim_{stem.rsplit('.', 1)[0]}.{suffix}"


# ----------------------------------------------------------------------------- the workflow

def _same_design(design, doc: dict, folder: Path) -> None:
    """GripError unless the export is of the stored solve's design (same parts and grasps)."""
    stored = [(int(pg.part_id), int(pg.grasp_id)) for pg in design.parts]
    exported = [(int(p["part_id"]), int(p["grasp_id"])) for p in doc["parts"]]
    if stored != exported:
        raise GripError(f"this export is of a design {design.id} of an earlier solve (its parts or grasps differ "
                        "from the stored design's); export it again", folder)


def _load(project_dir, folder: Path, message):
    """(project root, settings, last solve row, read-back export, template, part rows by id)."""
    from gripdesign.store.catalog import Project
    from gripdesign.store.designs import last_solve, load_design
    from gripdesign.store.templates import project_toml, template_for

    with Project.open(project_dir, read_only=True, message=message) as pr:
        require_engine(pr.settings)
        exp = read_export(folder)
        doc = exp["doc"]
        _same_design(load_design(pr, int(doc["design_id"])), doc, folder)
        template = template_for(pr.settings, doc["template"]["name"], origin=project_toml(pr.path),
                                    size=doc["template"].get("size"))
        rows = {int(p["part_id"]): p for p in pr.parts()}
        for entry in doc["parts"]:
            if int(entry["part_id"]) not in rows:
                raise GripError(f"part {entry['part']!r} is no longer in the project", pr.path)
        return pr.path, pr.settings, last_solve(pr.con), exp, template, rows


def _phase_rows(key: dict, entry: dict, run) -> list[dict]:
    return [dict(key, part_id=int(entry["part_id"]), part=entry["part"], phase_index=i, phase=p.name, held=p.held,
                 slip_mm=p.slip_mm, slip_deg=p.slip_deg, min_force_ratio=p.min_force_ratio, simulated=p.simulated)
            for i, p in enumerate(run.phases)]


@dataclass
class Prepared:
    """An export read back and turned into a scene: what simulate_folder runs (and the benchmark)."""

    root: Path
    settings: object
    solve: dict
    doc: dict
    folder: Path
    scene: object
    force_source: str
    pieces: dict  # mesh name -> its convex pieces report
    pieces_seconds: float  # wall seconds to read or compute them
    parts: list  # [(design.json part entry, engine.simmodel.SimPart, mass source)]


def prepare(project_dir, folder, progress=None, message=None) -> Prepared:
    """Read an export folder of the stored solve back and build its SimScene and SimParts."""
    tick = progress or (lambda *a: None)
    folder = Path(folder).expanduser().absolute()
    root, settings, solve, exp, template, rows = _load(project_dir, folder, message)
    doc, sim = exp["doc"], settings.simulate
    act, force_source = actuator_of(template, doc, settings.grasp.finger_force_n)
    t0 = time.perf_counter()
    finger_pieces, palm_pieces, part_pieces = _all_pieces(root, exp, sim, tick)
    seconds = time.perf_counter() - t0
    scene, pieces = _scene(exp, act, settings.grasp.mu, finger_pieces, palm_pieces)
    parts = []
    for (entry, mesh, transform), found in zip(exp["parts"], part_pieces):
        part, mass_from, report = _sim_part(entry, mesh, found, transform, rows[int(entry["part_id"])], sim)
        pieces[entry["part"]] = report
        parts.append((entry, part, mass_from))
    return Prepared(root, settings, solve, doc, folder, scene, force_source, pieces, seconds, parts)


def _run_parts(prep: Prepared, tick) -> list:
    """Per part: (result dict, its PartRun); the pictures and models written into the folder."""
    from gripdesign.engine.simmodel import build_mjcf, compile_model
    from gripdesign.engine.simrun import run_part

    sim, doc, scene = prep.settings.simulate, prep.doc, prep.scene
    net, direction = imbalance(scene)
    out = []
    for i, (entry, part, mass_from) in enumerate(prep.parts):
        tick("simulate", i, len(prep.parts))
        xml = build_mjcf(scene, part)
        model = compile_model(xml)
        t0 = time.perf_counter()
        run = run_part(model, scene, part, sim.shake_hz)
        seconds = time.perf_counter() - t0
        v = verdict(run, sim, net, direction, float(sum(scene.actuation.forces_n)))
        state = "holds" if v["holds"] else f"FAILS ({v['failed_phase']})"
        caption = (f"design {doc['design_id']} / {doc['template']['name']} / part {entry['part']} after the shake: "
                   f"{state}, slip {v['slip_mm']:.2f} mm {v['slip_deg']:.2f} deg")
        png, how = picture(model, scene, part, run, caption)
        image, model_file = _sim_name(entry["image"], "png"), _sim_name(entry["image"], "xml")
        _atomic_write(prep.folder / image, png)
        _atomic_write(prep.folder / model_file, xml.encode())
        out.append(({"part": entry["part"], "part_id": int(entry["part_id"]), **v, "mass_kg": part.mass_kg,
                     "mass_from": mass_from, "shake_accel": part.accel_ms2, "steps": run.steps,
                     "seconds": round(seconds, 3), "image": image, "model": model_file, "renderer": how,
                     "phases": [p.as_dict() for p in run.phases]}, run))
    tick("simulate", len(prep.parts), len(prep.parts))
    return out


def simulate_folder(project_dir, folder, progress=None, message=None) -> dict:
    """The physics check of an export folder of the stored solve (module docstring); returns the
    "simulation" object it adds to design.json (plus design_id, template and folder)."""
    import mujoco

    from gripdesign.engine.simrun import sequence

    t0 = time.perf_counter()
    prep = prepare(project_dir, folder, progress, message)
    results = _run_parts(prep, progress or (lambda *a: None))
    parts, sim, act, doc = [r for r, _ in results], prep.settings.simulate, prep.scene.actuation, prep.doc
    block = {
        "generator": GENERATOR, "engine": f"MuJoCo {mujoco.__version__}", "design_id": int(doc["design_id"]),
        "template": doc["template"]["name"], "folder": str(prep.folder), "holds": all(p["holds"] for p in parts),
        "thresholds": {"slip_mm": sim.slip_mm, "slip_deg": sim.slip_deg},
        "actuator": {"kind": act.kind, "synchronized": act.synchronized, "set_forces_n": list(act.forces_n),
                     "set_forces_from": prep.force_source, "force_imbalance_n": round(imbalance(prep.scene)[0], 6)},
        "parameters": {**prep.scene.params.as_dict(), "shake_hz": sim.shake_hz, "mu": prep.scene.mu,
                       "sequence": [{"phase": p.name, "seconds": p.duration} for p in sequence(sim.shake_hz)]},
        "decomposition": {"method": sim.decomposer, "concavity_mm": sim.concavity_mm, "max_pieces": sim.max_pieces,
                          "fixed_concavity_mm": FIXED_CONCAVITY_MM, "meshes": prep.pieces,
                          "seconds": round(prep.pieces_seconds, 3)},
        "parts": parts, "seconds": round(time.perf_counter() - t0, 3),
    }
    doc["simulation"] = block
    _atomic_write(prep.folder / "design.json", (json.dumps(doc, indent=2, allow_nan=False) + "\n").encode())
    _store(prep.root, prep.solve, block, [run for _, run in results], message)
    return block


def _store(root: Path, solve: dict, block: dict, runs: list, message) -> None:
    """The simulation rows, in one transaction under the project lock."""
    from gripdesign.store.catalog import Project
    from gripdesign.store.locks import project_lock
    from gripdesign.store.designs import write_simulation

    key = {"solve_id": int(solve["solve_id"]), "design_id": block["design_id"], "template": block["template"]}
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    act = block["actuator"]
    parts, phases = [], []
    for p, run in zip(block["parts"], runs):
        parts.append(dict(key, actuator=act["kind"], **{k: p[k] for k in (
            "part_id", "part", "holds", "held", "slip_mm", "slip_deg", "min_force_ratio", "failed_phase", "reason",
            "mass_kg", "mass_from", "shake_accel", "steps", "seconds", "image")},
            set_forces_n=act["set_forces_n"], force_imbalance_n=act["force_imbalance_n"], folder=block["folder"],
            created_at=now))
        phases += _phase_rows(key, p, run)
    with project_lock(root, message):
        with Project.open(root) as pr:
            write_simulation(pr.con, key["solve_id"], key["design_id"], key["template"], parts, phases)


def simulate_design(project_dir, req: SimulateRequest, progress=None, message=None) -> dict:
    """Export design req.design_id (workflows.export.export_stored_design) and check it (simulate_folder)."""
    from gripdesign.store.catalog import Project
    from gripdesign.workflows.export import export_stored_design

    with Project.open(project_dir, read_only=True, message=message) as pr:
        require_engine(pr.settings)  # before the export: a missing extra costs nothing
    if progress:
        progress(f"exporting design {req.design_id}", 0, 1)
    _, folder = export_stored_design(project_dir, req.design_id, template=req.template, out=req.out)
    return simulate_folder(project_dir, folder, progress, message)


def score(block: dict) -> float | None:
    """How far the worst part of a simulated design came to failing: max over parts of
    max(slip / limit) in mm and deg (<= 1 holds); None when a part was dropped."""
    limits = block["thresholds"]
    worst = 0.0
    for p in block["parts"]:
        if not p["held"]:
            return None
        worst = max(worst, p["slip_mm"] / limits["slip_mm"], p["slip_deg"] / limits["slip_deg"])
    return worst


def _export_buildable(project_dir, design_id: int, message) -> Path | None:
    """The folder of design_id exported with the first allowed template that builds it (the
    project's gripper.templates, smallest size first: workflows.export.export_stored_design), or None."""
    from gripdesign.workflows.export import export_stored_design

    try:
        return export_stored_design(project_dir, design_id)[1]
    except GripError as exc:
        if message:
            message(f"design {design_id}: not buildable ({exc})")
    return None


def simulate_top(project_dir, k: int, progress=None, message=None) -> dict:
    """Export (with the first allowed template that builds it, workflows.buildable) and simulate the best k complete designs of the stored solve, and rank them: holding designs
    first, then by score (ties: solve rank). Returns {"simulated": [...], "ranking": [ids],
    "not_buildable": [ids]}."""
    from gripdesign.store.catalog import Project
    from gripdesign.store.designs import summary

    if k < 1:
        raise GripError(f"--simulate must be at least 1, got {k}")
    with Project.open(project_dir, read_only=True, message=message) as pr:
        require_engine(pr.settings)
        res = summary(pr.con)
    if res is None:
        raise GripError("no designs yet: run `gripdesign solve` first")
    done, skipped = [], []
    for rank, d in enumerate(res["designs"], start=1):
        if len(done) >= k:
            break
        if d.get("buildable") is False:  # solve judged it: no allowed template builds it
            skipped.append(d["id"])
            continue
        folder = _export_buildable(project_dir, d["id"], message)
        if folder is None:
            skipped.append(d["id"])
            continue
        block = simulate_folder(project_dir, folder, progress, message)
        done.append({"design_id": d["id"], "solve_rank": rank, "template": block["template"], "holds": block["holds"],
                     "score": score(block), "folder": block["folder"],
                     "parts": [{k2: p[k2] for k2 in ("part", "holds", "slip_mm", "slip_deg", "min_force_ratio",
                                                      "failed_phase", "reason")} for p in block["parts"]]})
    order = sorted(done, key=lambda r: (not r["holds"], math.inf if r["score"] is None else r["score"],
                                        r["solve_rank"]))
    return {"simulated": done, "ranking": [r["design_id"] for r in order], "not_buildable": skipped}


def demo_simulation(project_dir, folder, message=None) -> dict:
    """The demo's physics check of its export, or {"skipped": why} without the [sim] extra."""
    try:
        require_engine()
    except GripError as exc:
        return {"skipped": str(exc)}
    if message:
        message("simulating the exported design in MuJoCo ...")
    return simulate_folder(project_dir, folder, message=message)
