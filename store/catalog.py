"""The project on disk: gripdesign.toml, the DuckDB catalog and the parquet shards.

Writes are atomic: shard and mesh files are written under temporary names,
flushed and renamed; the catalog rows and the views that list the committed
shard files change in one DuckDB transaction. A crash at any point leaves the
previous state visible (files of an unfinished write are debris that
``check --repair`` removes). A project lock file serialises writers.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import os
import time
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from gripdesign.engine.errors import GripError
from gripdesign.engine.grid import cell_widths
from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.store import schema
from gripdesign.store.settings import DEFAULT_TOML, TOML_NAME, Settings, load_settings, parse_settings

LOCK_NAME = ".gripdesign.lock"
LOCK_WAIT_S = float(os.environ.get("GRIPDESIGN_LOCK_WAIT", "600"))


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write data to path via a temporary name in the same folder, fsync, rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def parquet_bytes(table: pa.Table) -> bytes:
    """Deterministic parquet bytes of a table (no timestamps, fixed options)."""
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd", row_group_size=1 << 20, write_statistics=True,
                   store_schema=False)
    return buf.getvalue()


def mesh_bytes(vertices: np.ndarray, faces: np.ndarray, com: np.ndarray, rho: float, volume: float) -> bytes:
    """The part's stored mesh (float64 mm, int64 faces) as deterministic .npy-in-npz-free bytes."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(vertices, dtype=np.float64), allow_pickle=False)
    np.save(buf, np.ascontiguousarray(faces, dtype=np.int64), allow_pickle=False)
    np.save(buf, np.concatenate([np.asarray(com, dtype=np.float64), [float(rho), float(volume)]]),
            allow_pickle=False)
    return buf.getvalue()


def read_mesh_bytes(data: bytes) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, float]:
    buf = io.BytesIO(data)
    v = np.load(buf, allow_pickle=False)
    f = np.load(buf, allow_pickle=False)
    extra = np.load(buf, allow_pickle=False)
    return v, f, extra[:3], float(extra[3]), float(extra[4])


@contextlib.contextmanager
def project_lock(path: Path, message=None):
    """Exclusive writer lock on the project; calls message(text) once if it has to wait."""
    fh = open(path / LOCK_NAME, "a+")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if message is not None:
                message(f"waiting for another gripdesign process to finish writing {path} ...")
            deadline = time.monotonic() + LOCK_WAIT_S
            while True:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise GripError("project busy: another gripdesign process holds the lock", path) from None
                    time.sleep(0.1)
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def find_project(start: Path | None) -> Path:
    """The project folder: ``start`` itself, or the nearest ancestor of the cwd holding gripdesign.toml."""
    if start is not None:
        p = Path(start).expanduser().absolute()
        if not (p / TOML_NAME).is_file():
            raise GripError("not a gripdesign project (no gripdesign.toml); run `gripdesign init`", p)
        return p
    here = Path.cwd().absolute()
    for p in (here, *here.parents):
        if (p / TOML_NAME).is_file():
            return p
    raise GripError("not inside a gripdesign project (no gripdesign.toml here or above); use -p DIR or run "
                    "`gripdesign init`", here)


class Project:
    """An open project: settings plus a DuckDB connection to the catalog."""

    def __init__(self, path: Path, settings: Settings, con: duckdb.DuckDBPyConnection, read_only: bool):
        self.path = path
        self.settings = settings
        self.con = con
        self.read_only = read_only

    # -- lifecycle -----------------------------------------------------------------
    @classmethod
    def init(cls, path: Path) -> "Project":
        """Create a project in ``path`` (created if missing); refuse an existing project or a file."""
        path = Path(path).expanduser().absolute()
        if path.exists() and not path.is_dir():
            raise GripError("exists and is not a folder", path)
        if (path / TOML_NAME).exists():
            raise GripError("already a gripdesign project", path)
        if (path / schema.DB_NAME).exists():
            raise GripError(f"holds a {schema.DB_NAME} but no {TOML_NAME}; refusing to overwrite it", path)
        settings = parse_settings(path / TOML_NAME, DEFAULT_TOML)
        try:
            path.mkdir(parents=True, exist_ok=True)
            for sub in (schema.FCGS_DIR, schema.LABELS_DIR, schema.MESH_DIR):
                (path / sub).mkdir(exist_ok=True)
            con = duckdb.connect(str(path / schema.DB_NAME))
        except (OSError, duckdb.Error) as exc:
            raise GripError(f"cannot create project ({exc})", path) from None
        project = cls(path, settings, con, read_only=False)
        project._configure()
        with project.transaction():
            for stmt in schema.ddl():
                con.execute(stmt)
            con.execute("INSERT INTO meta VALUES ('schema_version', ?), ('next_generation', '1')",
                        [str(schema.SCHEMA_VERSION)])
            project._write_grid()
            project._refresh_views()
        atomic_write_bytes(path / TOML_NAME, DEFAULT_TOML.encode())
        return project

    @classmethod
    def open(cls, path: Path | None = None, read_only: bool = False) -> "Project":
        """Open the project at ``path`` (or the one containing the cwd)."""
        root = find_project(path)
        settings = load_settings(root)
        db = root / schema.DB_NAME
        if not db.is_file():
            raise GripError(f"project has no {schema.DB_NAME} catalog (damaged project?)", root)
        con = None
        for attempt in range(50):
            try:
                con = duckdb.connect(str(db), read_only=read_only)
                break
            except duckdb.IOException as exc:
                if "lock" not in str(exc).lower() or attempt == 49:
                    raise GripError(f"cannot open catalog ({str(exc).splitlines()[0]})", db) from None
                time.sleep(0.1)
            except duckdb.Error as exc:
                raise GripError(f"cannot open catalog ({str(exc).splitlines()[0]})", db) from None
        project = cls(root, settings, con, read_only=read_only)
        project._configure()
        try:
            have = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        except duckdb.Error:
            have = None
        if have is None:
            con.close()
            raise GripError("catalog is not a gripdesign catalog", db)
        return project

    def _configure(self) -> None:
        self.con.execute("SET threads = 2")
        self.con.execute("SET preserve_insertion_order = true")

    def close(self) -> None:
        with contextlib.suppress(duckdb.Error):
            self.con.close()

    def __enter__(self) -> "Project":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @contextlib.contextmanager
    def transaction(self):
        """One DuckDB transaction: commit on success, roll back on any exception."""
        self.con.execute("BEGIN TRANSACTION")
        try:
            yield self.con
        except BaseException:
            with contextlib.suppress(duckdb.Error):
                self.con.execute("ROLLBACK")
            raise
        self.con.execute("COMMIT")

    # -- views and grid ------------------------------------------------------------
    def _write_grid(self) -> None:
        widths, counts = cell_widths(self.settings.tolerances)
        self.con.execute("DELETE FROM grid")
        for name, w, c in zip(FEATURE_NAMES, widths, counts):
            self.con.execute("INSERT INTO grid VALUES (?, ?, ?)", [name, float(w), int(c)])

    def _refresh_views(self) -> None:
        rows = self.con.execute("SELECT fcgs_file, labels_file FROM parts ORDER BY part_id").fetchall()
        self.con.execute(schema.view_sql("fcgs", [str(self.path / r[0]) for r in rows], schema.FCGS_SCHEMA))
        self.con.execute(schema.view_sql("labelings", [str(self.path / r[1]) for r in rows],
                                         schema.LABELS_SCHEMA))

    # -- reading -------------------------------------------------------------------
    def parts(self) -> list[dict]:
        """All part rows as dicts, ordered by part_id."""
        cur = self.con.execute(f"SELECT {', '.join(schema.PART_NAMES)} FROM parts ORDER BY part_id")
        return [dict(zip(schema.PART_NAMES, row)) for row in cur.fetchall()]

    def part(self, name: str) -> dict:
        cur = self.con.execute(f"SELECT {', '.join(schema.PART_NAMES)} FROM parts WHERE name = ?", [name])
        row = cur.fetchone()
        if row is None:
            known = ", ".join(p["name"] for p in self.parts()) or "none"
            raise GripError(f"no part named {name!r} (parts: {known})", self.path)
        return dict(zip(schema.PART_NAMES, row))

    def part_by_id(self, part_id: int) -> dict:
        cur = self.con.execute(f"SELECT {', '.join(schema.PART_NAMES)} FROM parts WHERE part_id = ?", [part_id])
        row = cur.fetchone()
        if row is None:
            raise GripError(f"no part with id {part_id}", self.path)
        return dict(zip(schema.PART_NAMES, row))

    def mesh(self, part_id: int):
        """The part's stored (repaired) mesh as a PartMesh (vertices mm, part frame)."""
        from gripdesign.engine.mesh import OPEN_NOTE, PartMesh

        row = self.part_by_id(part_id)
        v, f, com, rho, volume = read_mesh_bytes((self.path / row["mesh_file"]).read_bytes())
        repairs = tuple(r for r in row["repairs"].split("\n") if r)
        return PartMesh(vertices=v, faces=f, com=com, rho=rho, volume=volume, repairs=repairs,
                        watertight=OPEN_NOTE not in repairs, n_bodies=1)

    def contacts(self, part_id: int):
        """The part's stored contacts as engine Contacts (rows ordered by contact_id)."""
        from gripdesign.engine.contacts import Contacts

        arr = self.con.execute(
            f"SELECT {', '.join(schema.CONTACT_NAMES[2:])} FROM contacts WHERE part_id = ? ORDER BY contact_id",
            [part_id]).fetchnumpy()
        pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
        nrm = np.stack([arr["nx"], arr["ny"], arr["nz"]], axis=1)
        tan = np.stack([arr["tx"], arr["ty"], arr["tz"]], axis=1)
        return Contacts(points=pts, normals=nrm, tangents=tan, face_ids=np.asarray(arr["face_id"], dtype=np.int64))

    def fcgs_table(self, part_id: int) -> pa.Table:
        """The part's FCGS rows (canonical labeling) as an arrow table, ordered by grasp_id."""
        rel = self.con.sql("SELECT * FROM fcgs WHERE part_id = $pid ORDER BY grasp_id", params={"pid": int(part_id)})
        return rel.to_arrow_table()

    # -- writing -------------------------------------------------------------------
    def next_generation(self) -> int:
        return int(self.con.execute("SELECT value FROM meta WHERE key = 'next_generation'").fetchone()[0])

    def commit_part(self, row: dict, contacts: dict, fcgs: pa.Table, labels: pa.Table, mesh: bytes,
                    replace_id: int | None, hook=None) -> dict:
        """Write a part's files atomically and catalogue it in one transaction.

        row: the parts row without file columns; contacts: {column: array}; fcgs, labels:
        arrow tables in schema.FCGS_SCHEMA / LABELS_SCHEMA; mesh: mesh_bytes(...). Returns the row.
        hook(phase) is a test-only pause point: "shards" after each file, "commit" just before COMMIT.
        """
        gen = self.next_generation()
        pid = replace_id if replace_id is not None else self._new_part_id()
        files = {
            "fcgs_file": f"{schema.FCGS_DIR}/part_id={pid}/g{gen}.parquet",
            "labels_file": f"{schema.LABELS_DIR}/part_id={pid}/g{gen}.parquet",
            "mesh_file": f"{schema.MESH_DIR}/part_id={pid}/g{gen}.npy",
        }
        blobs = {"fcgs_file": parquet_bytes(fcgs), "labels_file": parquet_bytes(labels), "mesh_file": mesh}
        for key, rel in files.items():
            atomic_write_bytes(self.path / rel, blobs[key])
            if hook:
                hook("shards")
        row = dict(row, part_id=pid, generation=gen, **files,
                   fcgs_sha256=sha256_bytes(blobs["fcgs_file"]), labels_sha256=sha256_bytes(blobs["labels_file"]),
                   mesh_sha256=sha256_bytes(mesh))
        old = self.part_by_id(replace_id) if replace_id is not None else None
        with self.transaction() as con:
            if old is not None:
                con.execute("DELETE FROM contacts WHERE part_id = ?", [pid])
                con.execute("DELETE FROM parts WHERE part_id = ?", [pid])
            marks = ", ".join("?" for _ in schema.PART_NAMES)
            con.execute(f"INSERT INTO parts ({', '.join(schema.PART_NAMES)}) VALUES ({marks})",
                        [row[c] for c in schema.PART_NAMES])
            ctab = pa.table({"part_id": np.full(len(contacts["x"]), pid, dtype=np.int64), **contacts})
            con.register("_new_contacts", ctab)
            con.execute(f"INSERT INTO contacts SELECT {', '.join(schema.CONTACT_NAMES)} FROM _new_contacts")
            con.unregister("_new_contacts")
            con.execute("UPDATE meta SET value = ? WHERE key = 'next_generation'", [str(gen + 1)])
            self._refresh_views()
            if hook:
                hook("commit")
        if old is not None:
            self._remove_files(old)
        return row

    def _new_part_id(self) -> int:
        got = self.con.execute("SELECT max(part_id) FROM parts").fetchone()[0]
        return 1 if got is None else int(got) + 1

    def _remove_files(self, row: dict) -> None:
        for key in ("fcgs_file", "labels_file", "mesh_file"):
            with contextlib.suppress(FileNotFoundError):
                (self.path / row[key]).unlink()

    def remove_part(self, name: str) -> dict:
        """Remove a part (rows and files) in one transaction; returns its old row."""
        row = self.part(name)
        with self.transaction() as con:
            con.execute("DELETE FROM contacts WHERE part_id = ?", [row["part_id"]])
            con.execute("DELETE FROM parts WHERE part_id = ?", [row["part_id"]])
            self._refresh_views()
        self._remove_files(row)
        return row
