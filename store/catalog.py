"""The project on disk: gripdesign.toml, the DuckDB catalog and the parquet shards.

Writes are atomic: shard and mesh files are written under temporary names,
flushed and renamed (then the folder is fsynced); the catalog rows and the views
that list the committed shard files change in one DuckDB transaction. A crash at
any point leaves the previous state visible (files of an unfinished write are
debris that ``check --repair`` removes). A project lock file serialises writers;
the catalog is opened read-write only for the transaction itself, so readers
wait at most for that moment.

The views name each committed shard by its absolute path (glob characters
escaped, part_id a literal: no hive partitioning, so no folder name above the
project can inject a column). Every connection this module opens shadows the
stored views with TEMP views over the files of the folder it opened, so a moved
or copied project reads its own shards; the stored views (for users' own DuckDB
sessions) are rewritten by every write and by ``check --repair``. A committed
file that has gone missing becomes a branch that raises a clear error when read.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import os
import re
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
VIEWS = (("fcgs", "fcgs_file", schema.FCGS_SCHEMA), ("labelings", "labels_file", schema.LABELS_SCHEMA))
FILE_KEYS = ("fcgs_file", "labels_file", "mesh_file")
_GLOB_CHARS = "*?["


def _lock_wait_s() -> float:
    """Seconds to wait for the project lock or the catalog (GRIPDESIGN_LOCK_WAIT, read at each call)."""
    try:
        return max(0.0, float(os.environ.get("GRIPDESIGN_LOCK_WAIT", LOCK_WAIT_S)))
    except ValueError:
        return LOCK_WAIT_S


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write data to path via a temporary name in the same folder, fsync, rename, fsync the folder.

    On an OSError the temporary file is removed and the error re-raised.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(path.parent)


def _fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def escape_glob(path: str) -> str:
    """A path DuckDB's read_parquet reads literally: each of * ? [ becomes a one-character class."""
    return "".join(f"[{c}]" if c in _GLOB_CHARS else c for c in path)


def _sql_str(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


# No dictionary encoding: the columns are floats and near-unique ids, where it only costs (measured on
# 2^18 sphere-like grasps: writes 2.9x faster and the shards 18 % smaller without it).
_PARQUET_OPTS = dict(compression="zstd", use_dictionary=False, write_statistics=True, store_schema=False)
_ROW_GROUP = 1 << 20


class Spool:
    """A shard written a chunk at a time under a temporary name in its final folder.

    Spool(root, folder, sch): the file root/folder/.tmp-<pid>-<token>.parquet (debris for
    ``check`` once this process is gone); write(table) appends its rows (row groups of at
    most 2^20 rows, fixed options and no timestamps, so the bytes depend on the rows and
    on how they were chunked only); close() flushes and fsyncs; discard() removes it.
    Project.stage_part renames a closed spool into place.
    """

    def __init__(self, root: Path, folder: str, sch: pa.Schema):
        (root / folder).mkdir(parents=True, exist_ok=True)
        self.path = root / folder / f".tmp-{os.getpid()}-{os.urandom(6).hex()}.parquet"
        self.rows = 0
        self._writer = pq.ParquetWriter(str(self.path), sch, **_PARQUET_OPTS)

    def write(self, table: pa.Table) -> None:
        self._writer.write_table(table, row_group_size=_ROW_GROUP)
        self.rows += table.num_rows

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
            with open(self.path, "rb+") as fh:
                os.fsync(fh.fileno())

    def discard(self) -> None:
        with contextlib.suppress(OSError, pa.ArrowException):
            self.close()
        with contextlib.suppress(OSError):
            self.path.unlink()


def spool_table(root: Path, folder: str, table: pa.Table) -> Spool:
    """A closed Spool holding table (written at once)."""
    sp = Spool(root, folder, table.schema)
    try:
        sp.write(table)
        sp.close()
    except BaseException:
        sp.discard()
        raise
    return sp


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
    """Exclusive writer lock on the project; calls message(text) once if it has to wait.

    Waits up to GRIPDESIGN_LOCK_WAIT seconds (default 600), then raises GripError
    "project busy". The lock is an flock on <project>/.gripdesign.lock: the kernel
    drops it when its holder dies, so a killed writer never leaves it held.
    """
    try:
        fh = open(path / LOCK_NAME, "a+")
    except OSError as exc:
        raise GripError(f"cannot open the project lock {LOCK_NAME} ({exc.strerror or exc})", path) from None
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if message is not None:
                message(f"waiting for another gripdesign process to finish writing {path} ...")
            deadline = time.monotonic() + _lock_wait_s()
            while True:
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        raise GripError("project busy: another gripdesign process holds the lock "
                                        f"(waited {_lock_wait_s():g} s; GRIPDESIGN_LOCK_WAIT sets the wait)",
                                        path) from None
                    time.sleep(0.1)
        yield
    finally:
        fcntl.flock(fh, fcntl.LOCK_UN)
        fh.close()


def _check_path(path: Path) -> Path:
    """Refuse a project folder DuckDB cannot open faithfully ('?' starts its URL options, '\\' becomes '/')."""
    bad = sorted({c for c in str(path) if c in "?\\"})
    if bad:
        raise GripError(f"the project path holds {' and '.join(repr(c) for c in bad)}, which DuckDB cannot open "
                        "faithfully; rename the folder", path)
    return path


def find_project(start: Path | None) -> Path:
    """The project folder: ``start`` itself, or the nearest ancestor of the cwd holding gripdesign.toml."""
    if start is not None:
        p = Path(start).expanduser().absolute()
        if not (p / TOML_NAME).is_file():
            raise GripError("not a gripdesign project (no gripdesign.toml); run `gripdesign init`", p)
        return _check_path(p)
    try:
        here = Path.cwd().absolute()
    except OSError:
        raise GripError("the working directory no longer exists; use -p DIR") from None
    for p in (here, *here.parents):
        if (p / TOML_NAME).is_file():
            return _check_path(p)
    raise GripError("not inside a gripdesign project (no gripdesign.toml here or above); use -p DIR or run "
                    "`gripdesign init`", here)


_DUCK_TYPES = {pa.int64(): "BIGINT", pa.int32(): "INTEGER", pa.int8(): "TINYINT", pa.float64(): "DOUBLE"}
_HELD_BY = re.compile(r"Conflicting lock is held in (.*?) \(PID (\d+)\)")


def _connect(db: Path, read_only: bool, message=None) -> duckdb.DuckDBPyConnection:
    """duckdb.connect, waiting (up to GRIPDESIGN_LOCK_WAIT s) while another process holds the file.

    DuckDB lets one process write or several read; a writer holds the file only for
    its transaction (see Project.commit_part), so waits are short. message(text) is
    called once when the wait passes a second.
    """
    start = time.monotonic()
    told = False
    while True:
        try:
            return duckdb.connect(str(db), read_only=read_only)
        except duckdb.IOException as exc:
            text = str(exc).splitlines()[0]
            if "lock" not in text.lower():
                raise GripError(f"cannot open catalog ({text})", db) from None
            held = _HELD_BY.search(text)
            who = f"PID {held.group(2)} ({Path(held.group(1)).name})" if held else "another process"
            waited = time.monotonic() - start
            if waited > _lock_wait_s():
                raise GripError(f"project busy: the catalog is held by {who} (waited {waited:.0f} s; "
                                "GRIPDESIGN_LOCK_WAIT sets the wait)", db) from None
            if message is not None and not told and waited > 1.0:
                message(f"waiting for {who} to release the catalog {db} ...")
                told = True
            time.sleep(0.05)
        except duckdb.Error as exc:
            raise GripError(f"cannot open catalog ({str(exc).splitlines()[0]})", db) from None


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
        path = _check_path(Path(path).expanduser().absolute())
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
            (path / LOCK_NAME).touch()  # the first writer then adds no file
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
        try:
            atomic_write_bytes(path / TOML_NAME, DEFAULT_TOML.encode())
        except OSError as exc:
            raise GripError(f"cannot write {TOML_NAME} ({exc.strerror or exc})", path) from None
        return project

    @classmethod
    def open(cls, path: Path | None = None, read_only: bool = False, message=None) -> "Project":
        """Open the project at ``path`` (or the one containing the cwd).

        Waits while another process holds the catalog (message(text) is told once).
        The connection's fcgs / labelings are TEMP views over this folder's committed files.
        """
        root = find_project(path)
        settings = load_settings(root)
        db = root / schema.DB_NAME
        if not db.is_file():
            raise GripError(f"project has no {schema.DB_NAME} catalog (damaged project?)", root)
        con = _connect(db, read_only, message)
        project = cls(root, settings, con, read_only=read_only)
        try:
            project._configure()
            have = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
            con.execute(f"SELECT {', '.join(schema.PART_NAMES)} FROM parts LIMIT 0")
        except duckdb.Error:
            have = None
        if have is None:
            con.close()
            raise GripError("catalog is not a gripdesign catalog", db)
        try:
            project._make_views(temp_only=True)
        except duckdb.Error:  # a shard DuckDB cannot bind: keep the stored views; `check` names the file
            pass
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

    def _view_body(self, rows: list[tuple], key: str, sch: pa.Schema) -> str:
        """SELECT over exactly the committed files of ``rows`` (part_id, name, file columns...).

        A file that is missing or lacks the schema's columns becomes a branch that raises
        a clear error when read (reading other parts still works).
        """
        if not rows:
            return schema.empty_select(sch)
        cols = ", ".join(f"CAST({f.name} AS {_DUCK_TYPES[f.type]}) AS {f.name}" for f in sch)
        nulls = ", ".join(f"CAST(NULL AS {_DUCK_TYPES[f.type]}) AS {f.name}" for f in sch)
        branches = []
        for row in rows:
            pid, rel = int(row["part_id"]), row[key]
            path = self.path / rel
            bad = _shard_problem(path, sch)
            if bad is None:
                branches.append(f"SELECT CAST({pid} AS BIGINT) AS part_id, {cols} "
                                f"FROM read_parquet({_sql_str(escape_glob(str(path)))})")
            else:
                msg = f"part {row['name']!r}: {rel} {bad}; run `gripdesign check --repair`, then add the part again"
                branches.append(f"SELECT CAST({pid} AS BIGINT) AS part_id, {nulls} FROM range(1) "
                                f"WHERE error({_sql_str(msg)}) IS NULL")
        return " UNION ALL ".join(branches)

    def snapshot_view(self, rows: list[dict], folder: Path) -> str:
        """SELECT over the labelings of ``rows`` (parts rows) as committed now, from hard links in ``folder``.

        ``folder`` lies inside the project (a solve's search folder). A link keeps a shard's
        bytes readable after a concurrent replace or remove-part deletes its name; where the
        file system has no hard links, the shard is copied. Missing or damaged shards become
        _view_body's error branches.
        """
        import shutil

        snap = []
        for row in rows:
            src = self.path / row["labels_file"]
            dst = folder / f"part_id={int(row['part_id'])}-{Path(row['labels_file']).name}"
            if src.is_file() and not dst.exists():
                try:
                    os.link(src, dst)
                except OSError:
                    shutil.copyfile(src, dst)
            snap.append(dict(row, labels_file=str(dst.relative_to(self.path))) if dst.exists() else row)
        return self._view_body(snap, "labels_file", schema.LABELS_SCHEMA)

    def _make_views(self, temp_only: bool = False) -> None:
        """(Re)create the fcgs / labelings views: TEMP ones always, the stored ones unless temp_only."""
        cur = self.con.execute("SELECT part_id, name, fcgs_file, labels_file FROM parts ORDER BY part_id")
        rows = [dict(zip(("part_id", "name", "fcgs_file", "labels_file"), r)) for r in cur.fetchall()]
        for view, key, sch in VIEWS:
            body = self._view_body(rows, key, sch)
            if not temp_only:
                self.con.execute(f"CREATE OR REPLACE VIEW {view} AS {body}")
            self.con.execute(f"CREATE OR REPLACE TEMP VIEW {view} AS {body}")

    def _refresh_views(self) -> None:
        """Rewrite the stored views (and this connection's TEMP ones); call inside the write transaction."""
        self._make_views(temp_only=self.read_only)

    def stale_views(self) -> list[str]:
        """Names of the stored views that do not list exactly this folder's committed files."""
        got = self.con.execute(
            "SELECT view_name, temporary, sql FROM duckdb_views() WHERE NOT internal AND schema_name = 'main' "
            "AND database_name IN ('temp', current_database())").fetchall()
        sql = {(name, bool(tmp)): text for name, tmp, text in got}
        out = []
        for view, _, _ in VIEWS:
            stored, want = sql.get((view, False)), sql.get((view, True))
            if stored is None or want is None or \
                    stored.replace("CREATE VIEW", "", 1) != want.replace("CREATE TEMP VIEW", "", 1):
                out.append(view)
        return out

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

    def file_problems(self, row: dict, checksums: bool = True) -> list[str]:
        """One line per committed file of the part that is missing (or, with checksums, altered)."""
        out = []
        for key in FILE_KEYS:
            path = self.path / row[key]
            if not path.is_file():
                out.append(f"part {row['name']!r}: missing {row[key]}")
            elif checksums and sha256_file(path) != row[key.replace("_file", "_sha256")]:
                out.append(f"part {row['name']!r}: {row[key]} does not match its checksum")
        return out

    def mesh(self, part_id: int):
        """The part's stored (repaired) mesh as a PartMesh (vertices mm, part frame)."""
        from gripdesign.engine.mesh import OPEN_NOTE, PartMesh

        row = self.part_by_id(part_id)
        try:
            v, f, com, rho, volume = read_mesh_bytes((self.path / row["mesh_file"]).read_bytes())
        except (OSError, ValueError, IndexError) as exc:
            raise GripError(f"part {row['name']!r}: cannot read {row['mesh_file']} ({type(exc).__name__}); run "
                            "`gripdesign check --repair`, then add the part again", self.path) from None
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
        """The generation the next write takes: above every stored one, whatever meta says."""
        meta = int(self.con.execute("SELECT value FROM meta WHERE key = 'next_generation'").fetchone()[0])
        top = self.con.execute("SELECT max(generation) FROM parts").fetchone()[0]
        return max(meta, 1 if top is None else int(top) + 1)

    def stage_part(self, fcgs, labels, mesh: bytes, replace_id: int | None, hook=None) -> dict:
        """Put a part's files in place under a fresh generation without touching the catalog.

        fcgs, labels: closed Spools (or arrow tables, spooled here) in schema.FCGS_SCHEMA /
        LABELS_SCHEMA; each is renamed to its final name (atomic, then the folder fsynced).
        The caller holds project_lock (the generation and part id stay free until it commits).
        Returns the file and checksum columns plus part_id and generation. An OSError removes
        what was written and raises GripError; hook(phase) ("shards" after each file) may pause.
        """
        gen = self.next_generation()
        pid = replace_id if replace_id is not None else self._new_part_id()
        files = {
            "fcgs_file": f"{schema.FCGS_DIR}/part_id={pid}/g{gen}.parquet",
            "labels_file": f"{schema.LABELS_DIR}/part_id={pid}/g{gen}.parquet",
            "mesh_file": f"{schema.MESH_DIR}/part_id={pid}/g{gen}.npy",
        }
        written: list[Path] = []
        sums = {}
        try:
            for key, src in (("fcgs_file", fcgs), ("labels_file", labels), ("mesh_file", mesh)):
                target = self.path / files[key]
                if not target.parent.is_dir():
                    target.parent.mkdir(parents=True)
                    written.append(target.parent)
                if isinstance(src, bytes):
                    atomic_write_bytes(target, src)
                else:
                    sp = src if isinstance(src, Spool) else spool_table(self.path, str(target.parent.relative_to(
                        self.path)), src)
                    os.replace(sp.path, target)
                    _fsync_dir(target.parent)
                written.append(target)
                sums[key.replace("_file", "_sha256")] = sha256_file(target)
                if hook:
                    hook("shards")
        except OSError as exc:
            _remove_paths(written)
            raise GripError(f"cannot write {files[key]} ({exc.strerror or exc})", self.path) from None
        return dict(part_id=pid, generation=gen, **files, **sums)

    def commit_staged(self, row: dict, contacts: dict, staged: dict, hook=None) -> dict:
        """Catalogue staged files (stage_part) in one transaction, replacing the row of the same part_id.

        hook("commit") runs just before COMMIT, hook("cleanup") just after it. The replaced part's
        files are removed after the commit (a crash before that leaves them as debris). Returns the
        stored row. A catalog error removes the staged files and raises GripError.
        """
        row = dict(row, **staged)
        pid = staged["part_id"]
        old = self.con.execute("SELECT part_id FROM parts WHERE part_id = ?", [pid]).fetchone()
        old = self.part_by_id(pid) if old is not None else None
        try:
            with self.transaction() as con:
                self._upgrade(con)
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
                con.execute("UPDATE meta SET value = ? WHERE key = 'next_generation'", [str(staged["generation"] + 1)])
                self._refresh_views()
                if hook:
                    hook("commit")
        except duckdb.Error as exc:
            _remove_paths([self.path / staged[k] for k in FILE_KEYS])
            raise GripError(f"cannot write the catalog ({str(exc).splitlines()[0]})", self.path) from None
        if hook:
            hook("cleanup")  # committed, not yet checkpointed; the replaced files are still there
        if old is not None:
            self._remove_files(old)
        return row

    def commit_part(self, row: dict, contacts: dict, fcgs: pa.Table, labels: pa.Table, mesh: bytes,
                    replace_id: int | None, hook=None) -> dict:
        """Write a part's files atomically and catalogue it in one transaction.

        row: the parts row without file columns; contacts: {column: array}; fcgs, labels:
        arrow tables in schema.FCGS_SCHEMA / LABELS_SCHEMA; mesh: mesh_bytes(...). Returns the row.
        hook(phase) is a test-only pause point: "shards" after each file, "commit" just before COMMIT.
        (add_part stages the files before it opens the catalog for writing: stage_part + commit_staged.)
        """
        staged = self.stage_part(fcgs, labels, mesh, replace_id, hook)
        return self.commit_staged(row, contacts, staged, hook)

    @staticmethod
    def _upgrade(con) -> None:
        """Bring a catalog of an older schema_version to this one, inside the caller's transaction."""
        have = int(con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()[0])
        if have < 2:  # version 2: n_fc NULL when not counted
            con.execute("ALTER TABLE parts ALTER COLUMN n_fc DROP NOT NULL")
        if have < schema.SCHEMA_VERSION:
            con.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", [str(schema.SCHEMA_VERSION)])

    def _new_part_id(self) -> int:
        got = self.con.execute("SELECT max(part_id) FROM parts").fetchone()[0]
        return 1 if got is None else int(got) + 1

    def _remove_files(self, row: dict) -> None:
        """Remove a part's files (those still there) and its partition folders once empty."""
        for key in FILE_KEYS:
            path = self.path / row[key]
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
            with contextlib.suppress(OSError):
                path.parent.rmdir()  # only when empty

    def remove_part(self, name: str) -> dict:
        """Remove a part (rows and files) in one transaction; returns its old row."""
        row = self.part(name)
        with self.transaction() as con:
            con.execute("DELETE FROM contacts WHERE part_id = ?", [row["part_id"]])
            con.execute("DELETE FROM parts WHERE part_id = ?", [row["part_id"]])
            self._refresh_views()
        self._remove_files(row)
        return row


def _shard_problem(path: Path, sch: pa.Schema) -> str | None:
    """None when path is a parquet file holding sch's columns with their types, else what is wrong."""
    if not path.is_file():
        return "is missing"
    try:
        got = pq.read_schema(path)
    except (OSError, pa.ArrowException) as exc:
        return f"is unreadable ({type(exc).__name__})"
    for f in sch:
        i = got.get_field_index(f.name)
        if i < 0 or got.field(i).type != f.type:
            return f"lacks column {f.name} {f.type}"
    return None


def _remove_paths(paths: list[Path]) -> None:
    """Best-effort removal of files (and then folders) written by an unfinished write."""
    for p in sorted(paths, key=lambda q: q.is_dir()):
        with contextlib.suppress(OSError):
            p.rmdir() if p.is_dir() else p.unlink()
