"""add-part / remove-part: compute a part's FCGS with the engine and store it atomically.

The flow (DESIGN.md, "one-way flow"): load and repair the mesh -> sample N
contacts -> decide every triplet exactly -> keep Q > q_part -> canonical and
admissible labelings -> grid keys -> parquet shards + catalog rows in one
transaction. A part whose file bytes and FCGS-shaping settings are unchanged
is reused, not recomputed.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import re
import time
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.errors import GripError
from gripdesign.engine.features import FEATURE_NAMES, canonical_features, labelings
from gripdesign.engine.grid import cell_indices
from gripdesign.engine.mesh import load_part
from gripdesign.engine.quality import contact_data, enumerate_fcgs
from gripdesign.store import schema
from gripdesign.store.catalog import Project, mesh_bytes, project_lock, sha256_file
from gripdesign.store.settings import MAX_CONTACTS, MIN_CONTACTS, settings_digest

ALGORITHM_VERSION = 1
UNITS = ("mm", "cm", "m", "in")
_NAME_RE = re.compile(r"^[\w][\w.\-+]{0,63}$")


def check_name(name: str, path: Path | None = None) -> str:
    """A part name must be a plain file name: letters, digits, '_', '-', '.', '+', at most 64."""
    norm = unicodedata.normalize("NFC", name)
    if not _NAME_RE.match(norm) or ".." in norm or norm.startswith("."):
        raise GripError(f"part name {name!r} is not a plain file name (letters, digits, '_', '-', '.', '+'; "
                        "at most 64; no '/', '..' or spaces)", path)
    return norm


def default_name(path: Path) -> str:
    stem = unicodedata.normalize("NFC", path.stem)
    clean = re.sub(r"[^\w.\-+]+", "_", stem).strip("._") or "part"
    return clean[:64]


@dataclass(frozen=True)
class AddRequest:
    file: Path
    name: str | None = None
    units: str = "mm"
    contacts: int | None = None
    mass: float | None = None
    accel: float = 0.0
    replace: bool = False
    allow_open: bool = False
    workers: int | None = None


def q_bound(q_min: float, mass: float | None, accel: float, gravity: float, force: float) -> float:
    """q_part = max(q_min, m a / F), a = gravity + the user's extra acceleration (DESIGN.md)."""
    if mass is None:
        return q_min
    return max(q_min, mass * (gravity + accel) / force)


def _validate(req: AddRequest, settings) -> tuple[str, int]:
    path = req.file
    if req.units not in UNITS:
        raise GripError(f"unknown --units {req.units!r} (use one of {', '.join(UNITS)})", path)
    n = settings.grasp.contacts_per_part if req.contacts is None else req.contacts
    if n < MIN_CONTACTS or n > MAX_CONTACTS:
        raise GripError(f"--contacts {n} is out of range: a part needs {MIN_CONTACTS} to {MAX_CONTACTS} contacts", path)
    if req.mass is not None and not (np.isfinite(req.mass) and req.mass > 0):
        raise GripError(f"--mass {req.mass} must be a positive number of kg", path)
    if not np.isfinite(req.accel) or req.accel < 0:
        raise GripError(f"--accel {req.accel} must be a non-negative number of m/s^2", path)
    name = check_name(req.name, path) if req.name is not None else default_name(path)
    return name, n


def _shaping(settings, req: AddRequest, n: int, q_part: float) -> str:
    shaping = dict(settings.fcgs_shaping(), contacts=n, units=req.units, q_part=q_part,
                   allow_open=req.allow_open, algorithm=ALGORITHM_VERSION)
    return settings_digest(shaping)


def compute_fcgs(mesh, n: int, settings, q_part: float, workers=None, progress=None) -> dict:
    """Contacts, kept grasps, labelings and keys of a loaded part (pure computation).

    Returns a dict with contacts (engine Contacts), enumeration, fcgs and labels arrow tables.
    """
    g = settings.grasp
    contacts = sample_contacts(mesh, n, g.seed)
    cd = contact_data(contacts.points, contacts.normals, contacts.tangents, mesh.com, mesh.rho, g.mu, g.cone_sides)
    lim = settings.gripper
    en = enumerate_fcgs(cd, q_part, lim.max_span_mm, lim.min_finger_spacing_mm, rho=mesh.rho, workers=workers,
                        progress=progress)
    labels, feats = canonical_features(contacts.points, contacts.normals, en.triplets)
    grasp_ids = np.arange(len(labels), dtype=np.int64)
    tol = settings.tolerances
    fcgs = _table(schema.FCGS_SCHEMA, grasp_ids, None, labels, en.quality, feats, None, cell_indices(feats, tol))
    gi, perm, lab, lfeat, lengths = labelings(contacts.points, contacts.normals, en.triplets, settings.label_margin)
    ltab = _table(schema.LABELS_SCHEMA, grasp_ids[gi], perm, lab, en.quality[gi], lfeat, lengths,
                  cell_indices(lfeat, tol))
    return {"contacts": contacts, "enumeration": en, "fcgs": fcgs, "labels": ltab}


def _table(sch, grasp_ids, perm, labels, quality, feats, lengths, keys) -> pa.Table:
    cols = {"grasp_id": grasp_ids}
    if perm is not None:
        cols["perm"] = perm
    cols.update(c1=labels[:, 0], c2=labels[:, 1], c3=labels[:, 2], quality=quality)
    cols.update({f: feats[:, i] for i, f in enumerate(FEATURE_NAMES)})
    if lengths is not None:
        cols.update({nm: lengths[:, i] for i, nm in enumerate(schema.LENGTH_NAMES)})
    cols.update({k: keys[:, i] for i, k in enumerate(schema.KEY_NAMES)})
    return pa.table({f.name: pa.array(cols[f.name], type=f.type) for f in sch}, schema=sch)


def _contact_columns(c) -> dict:
    p, nrm, t = c.points, c.normals, c.tangents
    return {"contact_id": np.arange(len(p), dtype=np.int32), "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
            "nx": nrm[:, 0], "ny": nrm[:, 1], "nz": nrm[:, 2], "tx": t[:, 0], "ty": t[:, 1], "tz": t[:, 2],
            "face_id": np.asarray(c.face_ids, dtype=np.int64)}


def summary(row: dict, reused: bool = False, repairs: tuple = ()) -> dict:
    """The one-screen summary of a stored part (also the --json object)."""
    keys = ("name", "part_id", "n_faces", "n_contacts", "n_triplets", "n_fc", "n_grasps", "n_labelings", "best_q",
            "q_part", "rho", "volume", "seconds", "source")
    out = {k: row[k] for k in keys}
    out["com"] = [row["com_x"], row["com_y"], row["com_z"]]
    out["reused"] = reused
    out["repairs"] = list(repairs) if repairs else [r for r in row["repairs"].split("\n") if r]
    return out


def env_hook():
    """Test-only pause point from the environment: GRIPDESIGN_TEST_PAUSE=enumerate|shards|commit.

    On reaching that phase the process writes GRIPDESIGN_TEST_PAUSE_FILE (if set) and sleeps, so a
    test can kill it there. Unset (always, for users): no hook.
    """
    phase = os.environ.get("GRIPDESIGN_TEST_PAUSE")
    if not phase:
        return None
    marker = os.environ.get("GRIPDESIGN_TEST_PAUSE_FILE")

    def hook(at: str) -> None:
        if at == phase:
            if marker:
                Path(marker).write_text(at)
            time.sleep(3600)

    return hook


def add_part(project_dir: Path | None, req: AddRequest, progress=None, message=None, hook=None) -> dict:
    """Compute and store a part's FCGS; returns summary(). GripError on bad input (project unchanged).

    progress(done, total) reports triplets decided; message(text) gets one-line notes;
    hook(phase) is a test-only pause point ("enumerate" after the first block of triplets,
    "shards" after each file written, "commit" before COMMIT); default: env_hook().
    """
    t0 = time.perf_counter()
    hook = hook if hook is not None else env_hook()
    with Project.open(project_dir, read_only=True) as pr:
        settings, root = pr.settings, pr.path
        existing = {p["name"]: p for p in pr.parts()}
    name, n = _validate(req, settings)
    g = settings.grasp
    q_part = q_bound(g.q_min, req.mass, req.accel, g.gravity, g.finger_force_n)
    file = Path(req.file)
    mesh = load_part(file, units=req.units, allow_open=req.allow_open)
    sha = sha256_file(file)
    shaping = _shaping(settings, req, n, q_part)
    old = existing.get(name)
    if old is not None and old["sha256"] == sha and old["shaping"] == shaping:
        return summary(old, reused=True)
    if old is not None and not req.replace:
        raise GripError(f"a part named {name!r} already exists (use --replace, or --name to pick another)", file)
    def tick(done: int, total: int) -> None:
        if progress is not None:
            progress(done, total)
        if hook:
            hook("enumerate")

    res = compute_fcgs(mesh, n, settings, q_part, workers=req.workers, progress=tick)
    en = res["enumeration"]
    row = {
        "name": name, "source": str(file.absolute()), "sha256": sha, "shaping": shaping,
        "n_faces": int(len(mesh.faces)), "n_contacts": n, "n_triplets": en.n_triplets, "n_fc": en.n_fc,
        "n_grasps": int(len(en.quality)), "n_labelings": int(res["labels"].num_rows),
        "best_q": float(en.quality.max()) if len(en.quality) else None,
        "com_x": float(mesh.com[0]), "com_y": float(mesh.com[1]), "com_z": float(mesh.com[2]),
        "rho": float(mesh.rho), "volume": float(mesh.volume), "q_part": float(q_part), "mass": req.mass,
        "accel": req.accel if req.mass is not None else None, "units": req.units,
        "repairs": "\n".join(mesh.repairs), "added_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }
    blob = mesh_bytes(mesh.vertices, mesh.faces, mesh.com, mesh.rho, mesh.volume)
    with project_lock(root, message):
        with Project.open(root) as pr:
            cur = {p["name"]: p for p in pr.parts()}.get(name)
            if cur is not None and not req.replace:
                raise GripError(f"a part named {name!r} already exists (use --replace)", file)
            row["seconds"] = round(time.perf_counter() - t0, 3)
            stored = pr.commit_part(row, _contact_columns(res["contacts"]), res["fcgs"], res["labels"], blob,
                                    replace_id=None if cur is None else cur["part_id"], hook=hook)
    return summary(stored, repairs=mesh.repairs)


def remove_part(project_dir: Path | None, name: str, message=None) -> dict:
    root = Project.open(project_dir, read_only=True)
    path = root.path
    root.close()
    with project_lock(path, message):
        with Project.open(path) as pr:
            return pr.remove_part(name)


def list_parts(project_dir: Path | None) -> list[dict]:
    with Project.open(project_dir, read_only=True) as pr:
        return [summary(p) for p in pr.parts()]


def dumps(obj) -> str:
    return json.dumps(obj, indent=2, default=_json_default)


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)

