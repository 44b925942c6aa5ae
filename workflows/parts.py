"""add-part / remove-part: compute a part's FCGS with the engine and store it atomically.

The flow (docs/internals.md, "Data flow"): load and repair the mesh -> sample N
contacts -> decide every triplet exactly -> keep Q > q_part -> canonical and
admissible labelings -> grid keys -> parquet shards + catalog rows in one
transaction. A part whose file bytes and FCGS-shaping settings are unchanged
is reused, not recomputed.
"""
from __future__ import annotations

import contextlib
import datetime as _dt
import math
import re
import time
import unicodedata
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa

from gripdesign.engine.bestq import SAMPLE, best_grasp, sample_best
from gripdesign.engine.contacts import sample_contacts
from gripdesign.engine.errors import GripError
from gripdesign.engine.features import FEATURE_NAMES, grasp_rows
from gripdesign.engine.grid import cell_indices
from gripdesign.engine.mesh import load_part
from gripdesign.engine.quality import Enumeration, contact_data, enumerate_blocks
from gripdesign.engine.scales import PAPER, RHO, parse_scale, q_ceiling
from gripdesign.engine.executors import make_executor, parse_executor
from gripdesign.store import schema
from gripdesign.store.catalog import Project
from gripdesign.store.files import Spool, mesh_bytes, sha256_file
from gripdesign.store.locks import project_lock
from gripdesign.store.settings import MAX_CONTACTS, MIN_CONTACTS, settings_digest

ALGORITHM_VERSION = 1
UNITS = ("mm", "cm", "m", "in")
MAX_NAME = 64
MAX_WORKERS = 256
STREAM_GRASPS = 1 << 18  # kept grasps turned into rows and written at a time (bounds memory)
FEW_GRASPS = 10  # a part keeping fewer grasps than this gets its best Q and the ways out (add-part)
_NAME_RE = re.compile(r"[\w][\w.\-+]{0,%d}" % (MAX_NAME - 1))


def check_name(name: str, path: Path | None = None) -> str:
    """A part name must be a plain file name: letters, digits, '_', '-', '.', '+', at most 64.

    Returns the NFC-normalised name (what the catalog stores). Names never become paths
    (files are named by part_id); the rule keeps them safe to print, quote and type.
    """
    norm = unicodedata.normalize("NFC", name)
    if not _NAME_RE.fullmatch(norm) or ".." in norm:
        raise GripError(f"part name {name!r} is not a plain file name (letters, digits, '_', '-', '.', '+'; "
                        "at most 64; no '/', '..' or spaces)", path)
    return norm


def default_name(path: Path) -> str:
    """The part name taken from a file name: its stem with every other character run turned into '_'."""
    stem = unicodedata.normalize("NFC", path.stem)
    clean = re.sub(r"[^\w.\-+]+", "_", stem)
    clean = re.sub(r"\.{2,}", ".", clean).lstrip("._-+")[:MAX_NAME].rstrip("._") or "part"
    return check_name(clean, path)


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
    executor: str = "local"  # "local" (threads here) or "ray" / "ray=ADDRESS" (engine.executors)
    count_fc: bool = False  # also count the force-closure triplets (n_fc; slower)
    q_min: float | None = None  # this part's q_min (default: the project's grasp.q_min)


def q_bound(q_min: float, mass: float | None, accel: float, gravity: float, force: float) -> float:
    """q_part = max(q_min, m a / F), a = gravity + the user's extra acceleration (docs/design.md §5)."""
    if mass is None:
        return q_min
    return max(q_min, mass * (gravity + accel) / force)


def _validate(req: AddRequest, settings) -> tuple[str, int, tuple]:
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
    if req.q_min is not None and not (np.isfinite(req.q_min) and 0.0 <= req.q_min <= 10.0):
        raise GripError(f"--q-min {req.q_min} must be a number in [0, 10]", path)
    if req.workers is not None and not 1 <= req.workers <= MAX_WORKERS:
        raise GripError(f"--workers {req.workers} is out of range (1 to {MAX_WORKERS})", path)
    executor = parse_executor(req.executor, path)
    name = check_name(req.name, path) if req.name is not None else default_name(path)
    return name, n, executor


def _q_min(settings, req: AddRequest) -> float:
    return settings.grasp.q_min if req.q_min is None else float(req.q_min)


def _shaping(settings, req: AddRequest, n: int, q_part: float) -> str:
    shaping = dict(settings.fcgs_shaping(), q_min=_q_min(settings, req), contacts=n, units=req.units,
                   q_part=q_part, allow_open=req.allow_open, algorithm=ALGORITHM_VERSION)
    return settings_digest(shaping)


def compute_fcgs(mesh, n: int, settings, q_part: float, workers=None, progress=None, executor=None, root=None,
                 count_fc: bool = False, message=None) -> dict:
    """Contacts, kept grasps, labelings and keys of a loaded part, streamed a chunk at a time.

    The kept grasps arrive block by block (engine.quality.enumerate_blocks, on unit edges at the
    torque length of grasp.torque_scale; engine.scales) and every STREAM_GRASPS of them become
    FCGS and labelings rows at once (features, admissible labelings, grid keys), so memory stays
    bounded whatever the part. root: the project folder: the rows go to Spools there
    (store.catalog), else into arrow tables. When nothing is kept, the exact best Q over all
    triplets is searched (engine.bestq; message(text) is told first).
    Returns contacts, n_triplets, n_fc (None unless count_fc), n_grasps, n_labelings,
    best_q and best_triplet (the contacts reaching it, ascending, or None), the scale's
    estimate (see _estimate) and fcgs / labels (Spools, or tables with the Enumeration as
    "enumeration").
    """
    g, lim = settings.grasp, settings.gripper
    contacts = sample_contacts(mesh, n, g.seed)
    length = g.torque_scale.length(mesh.rho)
    cd = contact_data(contacts.points, contacts.normals, contacts.tangents, mesh.com, length, g.mu, g.cone_sides)
    blocks = enumerate_blocks(cd, g.torque_scale.kernel_bound(q_part, g.mu), lim.max_span_mm,
                              lim.min_finger_spacing_mm, rho=length, workers=workers, executor=executor,
                              count_fc=count_fc)
    out = _Rows(root)
    total = math.comb(n, 3)
    try:
        fc = _stream(blocks, out, contacts, settings, q_part, progress, total)
        res = dict(out.result(), contacts=contacts, n_triplets=total, n_fc=fc if count_fc else None)
        if res["n_grasps"] == 0:
            if message is not None:
                message(f"no grasp has Q > {q_part:.4g}; searching the exact best Q over all {total:,} triplets ...")
            best, tri = best_grasp(cd, contacts.points, lim.max_span_mm, lim.min_finger_spacing_mm, rho=length,
                                   workers=workers, executor=executor, progress=progress)
            res.update(best_q=float(g.torque_scale.scaled(np.float64(best), g.mu)) if tri is not None else 0.0,
                       best_triplet=None if tri is None else tuple(int(x) for x in tri))
        if res["n_grasps"] < FEW_GRASPS:
            res["estimate"] = _estimate(mesh, contacts, settings)
    except BaseException:
        out.discard()
        raise
    if "enumeration" in res:
        res["enumeration"] = Enumeration(res["enumeration"].triplets, res["enumeration"].quality, total, res["n_fc"])
    return res


def _stream(blocks, out: "_Rows", contacts, settings, q_part: float, progress, total: int) -> int:
    """Feed the kept grasps of the enumeration's blocks to out, STREAM_GRASPS at a time (the last
    chunk shorter), at the torque scale's Q (on "paper": exactly those above q_part after the
    factor); close out. Returns the blocks' force-closure count."""
    g = settings.grasp
    pend_t, pend_q, held, done, fc = [], [], 0, 0, 0  # kept grasps not yet written, and how many
    for b in blocks:
        tris, qs = b.triplets, g.torque_scale.scaled(b.quality, g.mu)
        if qs is not b.quality:  # the paper's factor: keep exactly the Q above q_part at this scale
            tris, qs = tris[qs > q_part], qs[qs > q_part]
        pend_t.append(tris)
        pend_q.append(qs)
        held += len(qs)
        fc += b.n_fc or 0
        done += b.n_triplets
        if held >= STREAM_GRASPS:
            tris, qs = np.concatenate(pend_t), np.concatenate(pend_q)
            cut = held - held % STREAM_GRASPS
            for lo in range(0, cut, STREAM_GRASPS):
                out.add(contacts, settings, tris[lo:lo + STREAM_GRASPS], qs[lo:lo + STREAM_GRASPS])
            pend_t, pend_q, held = [tris[cut:]], [qs[cut:]], held - cut
        if progress is not None:
            progress(done, total)
    if pend_q:
        out.add(contacts, settings, np.concatenate(pend_t), np.concatenate(pend_q))
    out.close()
    return fc


def _estimate(mesh, contacts, settings) -> dict | None:
    """The best Q of a seeded sample of triplets on the other torque scale worth trying ("paper" for
    "rho" and lengths, "rho" for "paper"): {"torque_scale", "best_q", "sample"}, a hint for the user."""
    g, lim = settings.grasp, settings.gripper
    other = RHO if g.torque_scale == PAPER else PAPER
    cd = contact_data(contacts.points, contacts.normals, contacts.tangents, mesh.com, other.length(mesh.rho), g.mu,
                      g.cone_sides)
    best, _ = sample_best(cd, contacts.points, lim.max_span_mm, lim.min_finger_spacing_mm)
    return {"torque_scale": other.label, "best_q": float(other.scaled(np.float64(best), g.mu)), "sample": SAMPLE}


class _Rows:
    """compute_fcgs's sink: FCGS and labelings rows of consecutive chunks of kept grasps."""

    def __init__(self, root):
        self.root, self.n_grasps, self.n_labelings, self.best_q, self.best_triplet = root, 0, 0, None, None
        self.tables: tuple[list, list] = ([], [])
        self.raw: tuple[list, list] = ([], [])
        self.spools = None if root is None else (Spool(root, schema.FCGS_DIR, schema.FCGS_SCHEMA),
                                                 Spool(root, schema.LABELS_DIR, schema.LABELS_SCHEMA))

    def add(self, contacts, settings, triplets: np.ndarray, quality: np.ndarray) -> None:
        if not len(quality) and self.n_grasps:
            return
        fcgs, labels = chunk_tables(contacts, settings, triplets, quality, self.n_grasps)
        self.n_grasps += len(quality)
        self.n_labelings += labels.num_rows
        if len(quality):
            r = int(np.argmax(quality))  # the first maximum: the lexicographically first triplet reaching it
            if self.best_q is None or quality[r] > self.best_q:
                self.best_q, self.best_triplet = float(quality[r]), tuple(int(x) for x in triplets[r])
        for k, tab in enumerate((fcgs, labels)):
            if self.spools is not None:
                self.spools[k].write(tab)
            else:
                self.tables[k].append(tab)
        if self.spools is None:
            self.raw[0].append(triplets)
            self.raw[1].append(quality)

    def close(self) -> None:
        for sp in self.spools or ():
            sp.close()

    def discard(self) -> None:
        for sp in self.spools or ():
            sp.discard()

    def result(self) -> dict:
        res = dict(n_grasps=self.n_grasps, n_labelings=self.n_labelings, best_q=self.best_q,
                   best_triplet=self.best_triplet)
        if self.spools is not None:
            return dict(res, fcgs=self.spools[0], labels=self.spools[1])
        tris = np.concatenate(self.raw[0]) if self.raw[0] else np.empty((0, 3), dtype=np.int32)
        qs = np.concatenate(self.raw[1]) if self.raw[1] else np.empty(0)
        en = Enumeration(triplets=tris, quality=qs, n_triplets=0, n_fc=None)
        return dict(res, fcgs=pa.concat_tables(self.tables[0]), labels=pa.concat_tables(self.tables[1]),
                    enumeration=en)


def chunk_tables(contacts, settings, triplets: np.ndarray, quality: np.ndarray, first_id: int):
    """FCGS and labelings arrow tables of kept grasps triplets (m, 3) / quality (m,), numbered from first_id."""
    tol = settings.tolerances
    rows = grasp_rows(contacts.points, contacts.normals, triplets, settings.label_margin,
                      keys=lambda f: cell_indices(f, tol))
    grasp_ids = np.arange(first_id, first_id + len(rows.labels), dtype=np.int64)
    cells = rows.keys  # the canonical rows' cells are their perm-0 rows'
    fcgs = _table(schema.FCGS_SCHEMA, grasp_ids, None, rows.labels, quality, rows.features, None,
                  cells[rows.canonical])
    ltab = _table(schema.LABELS_SCHEMA, grasp_ids[rows.grasp], rows.perm, rows.lab, quality[rows.grasp], rows.lfeat,
                  rows.lengths, cells)
    return fcgs, ltab


def _table(sch, grasp_ids, perm, labels, quality, feats, lengths, keys) -> pa.Table:
    cols = {"grasp_id": grasp_ids}
    if perm is not None:
        cols["perm"] = perm
    cols.update(_by_column(("c1", "c2", "c3"), labels), quality=quality)
    cols.update(_by_column(FEATURE_NAMES, feats))
    if lengths is not None:
        cols.update(_by_column(schema.LENGTH_NAMES, lengths))
    cols.update(_by_column(schema.KEY_NAMES, keys))
    return pa.table({f.name: pa.array(cols[f.name], type=f.type) for f in sch}, schema=sch)


def _by_column(names, arr: np.ndarray) -> dict:
    """{name: column} of the (m, len(names)) array, each column contiguous (pa.array copies
    strided views slowly)."""
    return dict(zip(names, np.ascontiguousarray(arr.T)))


def _contact_columns(c) -> dict:
    p, nrm, t = c.points, c.normals, c.tangents
    return {"contact_id": np.arange(len(p), dtype=np.int32), "x": p[:, 0], "y": p[:, 1], "z": p[:, 2],
            "nx": nrm[:, 0], "ny": nrm[:, 1], "nz": nrm[:, 2], "tx": t[:, 0], "ty": t[:, 1], "tz": t[:, 2],
            "face_id": np.asarray(c.face_ids, dtype=np.int64)}


def summary(row: dict, reused: bool = False, repairs: tuple = (), settings=None) -> dict:
    """The one-screen summary of a stored part (also the --json object); with settings, a part
    keeping fewer than FEW_GRASPS grasps also gets its "advice" (see _advice)."""
    keys = ("name", "part_id", "n_faces", "n_contacts", "n_triplets", "n_fc", "n_grasps", "n_labelings", "best_q",
            "q_part", "torque_scale", "mass", "accel", "rho", "volume", "seconds", "source")
    out = {k: row[k] for k in keys}
    out["best_contacts"] = None if row["best_c1"] is None else [row["best_c1"], row["best_c2"], row["best_c3"]]
    out["com"] = [row["com_x"], row["com_y"], row["com_z"]]
    out["reused"] = reused
    out["repairs"] = list(repairs) if repairs else [r for r in row["repairs"].split("\n") if r]
    if settings is not None:
        out.update(_advice(out, settings, None))
    return out


def _advice(part: dict, settings, estimate: dict | None) -> dict:
    """{"advice": lines, "estimate": ...} for a part keeping fewer than FEW_GRASPS grasps (else no
    lines): its best Q and the contacts reaching it, and what would keep grasps: a lower --q-min
    (or a smaller load, when the bound comes from --mass), another torque scale (with the sample
    estimate when one was computed)."""
    n, best, q_part, name = part["n_grasps"], part["best_q"], part["q_part"], part["name"]
    if n >= FEW_GRASPS:
        return {"advice": [], "estimate": estimate}
    g, scale = settings.grasp, parse_scale(part["torque_scale"])
    where = "" if part["best_contacts"] is None else " (contacts " + ", ".join(map(str, part["best_contacts"])) + ")"
    kept = "keeps no grasp" if n == 0 else f"keeps only {n} grasp{'s' if n > 1 else ''}"
    if best is None:
        return {"advice": [f"{name!r} {kept} with Q > {q_part:.4g}; add it again (--replace) to find its best Q"],
                "estimate": estimate}
    if best <= 0.0:
        lines = [f"{name!r} {kept}: none of its {part['n_triplets']:,} triplets is in force closure (best Q 0); "
                 "more contacts (--contacts) or a larger grasp.mu may find some"]
    else:
        passing = "none passes" if n == 0 else f"only {n} pass{'es' if n == 1 else ''}"
        lines = [f"{name!r} {kept}: its best Q is {best:.4g}, the exact maximum over all {part['n_triplets']:,} "
                 f"triplets{where}, and {passing} its bound q_part = {q_part:.4g}"]
        load = q_bound(0.0, part.get("mass"), part.get("accel") or 0.0, g.gravity, g.finger_force_n)
        if load >= best:
            lines.append(f"the bound comes from the load (m a / F = {load:.4g}): a lighter --mass, a smaller --accel "
                         "or a larger grasp.finger_force_n keeps grasps")
        else:
            lines.append(f"a lower bound keeps grasps: add it again with --replace --q-min {_round_down(0.6 * best):g} "
                         f"(any bound below {best:.4g} keeps at least the best one)")
    if scale != PAPER:
        hint = "" if estimate is None or estimate["torque_scale"] != PAPER.label else (
            f"; a sample of {estimate['sample']:,} of this part's triplets reaches Q {estimate['best_q']:.3g} there")
        lines.append('or the paper\'s torque scale: grasp.torque_scale = "paper" in gripdesign.toml (forces in N, '
                     f"torques in N mm: Q is limited by the friction forces, not by the part's slenderness){hint}")
    if scale == RHO:
        lines.append("more contacts rarely help on \"rho\": a slender part's Q stays below about sin(atan mu) r / rho "
                     "(r its section radius, rho its largest centre-of-mass-to-vertex distance)")
    return {"advice": lines, "estimate": estimate}


def _round_down(x: float) -> float:
    """x rounded down to one significant digit (0.0575 -> 0.05)."""
    e = 10.0 ** math.floor(math.log10(x))
    return math.floor(x / e) * e


def add_part(project_dir: Path | None, req: AddRequest, progress=None, message=None, hook=None) -> dict:
    """Compute and store a part's FCGS; returns summary(). GripError on bad input (project unchanged).

    progress(done, total) reports triplets decided; message(text) gets one-line notes;
    hook(phase) is a test-only pause point ("enumerate" after the first block of triplets,
    "shards" after each file written, "commit" before COMMIT, "cleanup" after it, before a
    replaced part's files are removed), injected by tests (tests/bad_inputs/paused_cli.py); None: no pause.
    The catalog is open for writing only while the rows are committed: the computation runs
    unlocked, the files are written under the project lock (readers still see the old state).
    """
    t0 = time.perf_counter()
    with Project.open(project_dir, read_only=True, message=message) as pr:
        settings, root = pr.settings, pr.path
        existing = {p["name"]: p for p in pr.parts()}
        name, n, parsed = _validate(req, settings)
        old = existing.get(name)
        damaged = bool(old is not None and pr.file_problems(old))
    g = settings.grasp
    q_part = q_bound(_q_min(settings, req), req.mass, req.accel, g.gravity, g.finger_force_n)
    file = Path(req.file)
    before = _stamp(file)
    mesh = load_part(file, units=req.units, allow_open=req.allow_open)
    try:
        sha = sha256_file(file)
    except OSError as exc:
        raise GripError(f"cannot read file ({exc.strerror or exc})", file) from None
    if _stamp(file) != before:
        raise GripError("the file changed while it was read; add it again once it is written", file)
    shaping = _shaping(settings, req, n, q_part)
    if _reusable(old, sha, shaping, req.count_fc) and not damaged:
        return summary(old, reused=True, settings=settings)
    if old is not None and not (req.replace or damaged or _reusable(old, sha, shaping, False)):
        raise GripError(f"a part named {name!r} already exists (use --replace, or --name to pick another)", file)
    if damaged and message is not None:
        message(f"the stored files of part {name!r} are damaged; recomputing it")
    top = q_ceiling(g.torque_scale, g.mu)
    if q_part >= top and message is not None:  # legitimate (solve then names the part), but likely a slip
        message(f"note: q_part = {q_part:.4g} is at least {top:.4f}, which no grasp reaches on torque scale "
                f"{g.torque_scale.label}: the FCGS of {name!r} will be empty (check --q-min, --mass, --accel and "
                "finger_force_n)")

    def tick(done: int, total: int) -> None:
        if progress is not None:
            progress(done, total)
        if hook:
            hook("enumerate")

    try:
        with make_executor(req.executor, req.workers, file, message, parsed) as executor:
            res = compute_fcgs(mesh, n, settings, q_part, executor=executor, progress=tick, root=root,
                               count_fc=req.count_fc, message=message)
    except OSError as exc:  # the spools (a store folder that is a file, a full disk, ...)
        raise GripError(f"cannot write {_where(root, exc)} ({exc.strerror or exc})", root) from None
    try:
        row = _part_row(name, file, sha, shaping, n, mesh, res, q_part, req, settings)
        out = _store(root, file, row, res, mesh, req.replace or damaged, t0, message, hook)
        return dict(out, **_advice(out, settings, res.get("estimate")))
    finally:
        res["fcgs"].discard()  # a no-op once staged (renamed into place)
        res["labels"].discard()


def _where(root: Path, exc: OSError) -> str:
    """The project-relative path an OSError names, else "the FCGS shards"."""
    try:
        return str(Path(exc.filename).relative_to(root)) if exc.filename else "the FCGS shards"
    except ValueError:
        return str(exc.filename)


def _reusable(old: dict | None, sha: str, shaping: str, count_fc: bool) -> bool:
    """The stored part answers this request: same file bytes and FCGS-shaping settings (and its
    force-closure count is stored when the request asks for one; an empty part stored before the
    best-Q search, best_q NULL, is computed again to find it)."""
    return (old is not None and old["sha256"] == sha and old["shaping"] == shaping
            and not (count_fc and old["n_fc"] is None) and not (old["n_grasps"] == 0 and old["best_q"] is None))


def _stamp(file: Path):
    """(size, mtime_ns) of the file, or None: taken before loading and after hashing."""
    try:
        st = file.stat()
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns


def _part_row(name, file, sha, shaping, n, mesh, res, q_part, req, settings) -> dict:
    best = res["best_triplet"] or (None, None, None)
    return {
        "name": name, "source": str(file.absolute()), "sha256": sha, "shaping": shaping,
        "n_faces": int(len(mesh.faces)), "n_contacts": n, "n_triplets": res["n_triplets"], "n_fc": res["n_fc"],
        "n_grasps": res["n_grasps"], "n_labelings": res["n_labelings"], "best_q": res["best_q"],
        "com_x": float(mesh.com[0]), "com_y": float(mesh.com[1]), "com_z": float(mesh.com[2]),
        "rho": float(mesh.rho), "volume": float(mesh.volume), "q_part": float(q_part), "mass": req.mass,
        "accel": req.accel if req.mass is not None else None, "units": req.units,
        "repairs": "\n".join(mesh.repairs),
        "added_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "torque_scale": settings.grasp.torque_scale.label, "best_c1": best[0], "best_c2": best[1], "best_c3": best[2],
    }


def _store(root: Path, file: Path, row: dict, res: dict, mesh, replace: bool, t0: float, message, hook) -> dict:
    """Under the project lock: stage the files (catalog read-only), then commit them (read-write)."""
    name = row["name"]
    blob = mesh_bytes(mesh.vertices, mesh.faces, mesh.com, mesh.rho, mesh.volume)
    with project_lock(root, message):
        with Project.open(root, read_only=True, message=message) as pr:
            cur = {p["name"]: p for p in pr.parts()}.get(name)
            counted = row["n_fc"] is not None
            if _reusable(cur, row["sha256"], row["shaping"], counted) and not pr.file_problems(cur):
                return summary(cur, reused=True)  # an identical add-part committed while this one computed
            if cur is not None and not replace and not _reusable(cur, row["sha256"], row["shaping"], False):
                raise GripError(f"a part named {name!r} already exists (use --replace)", file)
            staged = pr.stage_part(res["fcgs"], res["labels"], blob, None if cur is None else cur["part_id"], hook)
        row["seconds"] = round(time.perf_counter() - t0, 3)
        try:
            pr = Project.open(root, message=message)
        except GripError:  # e.g. the catalog stayed busy: take the staged files back
            _remove_staged(root, staged)
            raise
        with pr:
            stored = pr.commit_staged(row, _contact_columns(res["contacts"]), staged, hook=hook)
    return summary(stored, repairs=mesh.repairs)


def _remove_staged(root: Path, staged: dict) -> None:
    for key in ("fcgs_file", "labels_file", "mesh_file"):
        path = root / staged[key]
        with contextlib.suppress(OSError):
            path.unlink()
        with contextlib.suppress(OSError):
            path.parent.rmdir()  # only when empty


def remove_part(project_dir: Path | None, name: str, message=None) -> dict:
    name = unicodedata.normalize("NFC", name)
    with Project.open(project_dir, read_only=True, message=message) as pr:
        path = pr.path
        pr.part(name)  # refuse an unknown name before taking the lock
    with project_lock(path, message):
        with Project.open(path, message=message) as pr:
            return pr.remove_part(name)


def list_parts(project_dir: Path | None, message=None) -> list[dict]:
    with Project.open(project_dir, read_only=True, message=message) as pr:
        return [summary(p, settings=pr.settings) for p in pr.parts()]
