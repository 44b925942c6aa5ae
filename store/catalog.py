"""The project on disk: gripdesign.toml, the DuckDB catalog and the parquet shards.

Writes are atomic: shard and mesh files are written under temporary names,
flushed and renamed (then the folder is fsynced); the catalog rows and the views
that list the committed shard files change in one DuckDB transaction. A crash at
any point leaves the previous state visible (files of an unfinished write are
debris that ``check --repair`` removes). A project lock file serialises writers;
the catalog is opened read-write only for the transaction itself, so readers
wait at most for that moment.

The views (store/views.py) list the committed shard files. Every connection this module opens shadows the
stored views with TEMP views over the files of the folder it opened, so a moved
or copied project reads its own shards; the stored views (for users' own DuckDB
sessions) are rewritten by every write and by ``check --repair``. A committed
file that has gone missing becomes a branch that raises a clear error when read.
"""
from __future__ import annotations

import contextlib
import os
from pathlib import Path

import duckdb
import numpy as np
import pyarrow as pa

from gripdesign.engine.errors import GripError
from gripdesign.engine.scales import parse_scale
from gripdesign.engine.grid import cell_widths
from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.store import schema
from gripdesign.store.files import (FILE_KEYS, Spool, atomic_write_bytes, fsync_dir, read_mesh_bytes,
                                    remove_paths, sha256_file, spool_table)
from gripdesign.store.locks import LOCK_NAME, connect, duckdb_threads
from gripdesign.store.settings import DEFAULT_TOML, TOML_NAME, Settings, load_settings, parse_settings
from gripdesign.store.statements import relation, run_statement, transaction
from gripdesign.store.views import VIEWS, view_body

_NEW_CONTACTS = "_new_contacts"  # the arrow table of a part's contacts, registered while they are inserted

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


class Project:
    """An open project: settings plus a DuckDB connection to the catalog."""

    def __init__(self, path: Path, settings: Settings, con: duckdb.DuckDBPyConnection, read_only: bool):
        self.path = path
        self.settings = settings
        self.con = con
        self.read_only = read_only
        self._select = ", ".join(schema.PART_NAMES)  # the parts columns as this catalog reads them (open())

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
            run_statement(con, "init_meta", [str(schema.SCHEMA_VERSION)])
            project._write_grid()
            project.refresh_views()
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
        con = connect(db, read_only, message)
        project = cls(root, settings, con, read_only=read_only)
        try:
            project._configure()
            have = run_statement(con, "schema_version").fetchone()
            project._select = schema.part_select(_part_columns(con))
            run_statement(con, "probe_parts", columns=project._select)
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
        run_statement(self.con, "set_threads", [duckdb_threads()])
        run_statement(self.con, "keep_insertion_order")

    def close(self) -> None:
        with contextlib.suppress(duckdb.Error):
            self.con.close()

    def __enter__(self) -> "Project":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def transaction(self):
        """One DuckDB transaction: commit on success, roll back on any exception (yields the connection)."""
        return transaction(self.con)

    # -- views and grid ------------------------------------------------------------
    def _write_grid(self) -> None:
        widths, counts = cell_widths(self.settings.tolerances)
        run_statement(self.con, "clear_grid")
        for name, w, c in zip(FEATURE_NAMES, widths, counts):
            run_statement(self.con, "insert_grid", [name, float(w), int(c)])

    def view_body(self, rows: list[dict], key: str, sch: pa.Schema) -> str:
        """views.view_body over this project's folder."""
        return view_body(self.path, rows, key, sch)

    def snapshot_view(self, rows: list[dict], folder: Path) -> str:
        """The SELECT over the labelings of ``rows`` (parts rows) as committed now, from hard links in ``folder``.

        ``folder`` lies inside the project (a solve's search folder). A link keeps a shard's
        bytes readable after a concurrent replace or remove-part deletes its name; where the
        file system has no hard links, the shard is copied. Missing or damaged shards become
        view_body's error branches.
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
        return self.view_body(snap, "labels_file", schema.LABELS_SCHEMA)

    def _make_views(self, temp_only: bool = False) -> None:
        """(Re)create the fcgs / labelings views: TEMP ones always, the stored ones unless temp_only."""
        cur = run_statement(self.con, "view_files")
        rows = [dict(zip(("part_id", "name", "fcgs_file", "labels_file"), r)) for r in cur.fetchall()]
        for view, key, sch in VIEWS:
            body = view_body(self.path, rows, key, sch)
            if not temp_only:
                run_statement(self.con, "create_view", view=view, body=body)
            run_statement(self.con, "create_temp_view", view=view, body=body)

    def refresh_views(self) -> None:
        """Rewrite the stored views (and this connection's TEMP ones); call inside the write transaction."""
        self._make_views(temp_only=self.read_only)

    def stale_views(self) -> list[str]:
        """Names of the stored views that do not list exactly this folder's committed files."""
        got = run_statement(self.con, "stored_views").fetchall()
        sql = {(name, bool(tmp)): text for name, tmp, text in got}
        out = []
        for view, _, _ in VIEWS:
            stored, want = sql.get((view, False)), sql.get((view, True))
            if stored is None or want is None or _view_query(stored) != _view_query(want):
                out.append(view)
        return out

    # -- reading -------------------------------------------------------------------
    def parts(self) -> list[dict]:
        """All part rows as dicts, ordered by part_id."""
        cur = run_statement(self.con, "select_parts", columns=self._select)
        return [dict(zip(schema.PART_NAMES, row)) for row in cur.fetchall()]

    def part(self, name: str) -> dict:
        cur = run_statement(self.con, "select_part_by_name", [name], columns=self._select)
        row = next(iter(cur.fetchall()), None)  # fetchall: no unfinished result left on the connection
        if row is None:
            known = ", ".join(p["name"] for p in self.parts()) or "none"
            raise GripError(f"no part named {name!r} (parts: {known})", self.path)
        return dict(zip(schema.PART_NAMES, row))

    def part_by_id(self, part_id: int) -> dict:
        cur = run_statement(self.con, "select_part_by_id", [part_id], columns=self._select)
        row = next(iter(cur.fetchall()), None)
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
                        watertight=OPEN_NOTE not in repairs, n_bodies=1, torque_scale=parse_scale(row["torque_scale"]))

    def contacts(self, part_id: int):
        """The part's stored contacts as engine Contacts (rows ordered by contact_id)."""
        from gripdesign.engine.contacts import Contacts

        arr = run_statement(self.con, "select_contacts", [part_id],
                            columns=", ".join(schema.CONTACT_NAMES[2:])).fetchnumpy()
        pts = np.stack([arr["x"], arr["y"], arr["z"]], axis=1)
        nrm = np.stack([arr["nx"], arr["ny"], arr["nz"]], axis=1)
        tan = np.stack([arr["tx"], arr["ty"], arr["tz"]], axis=1)
        return Contacts(points=pts, normals=nrm, tangents=tan, face_ids=np.asarray(arr["face_id"], dtype=np.int64))

    def fcgs_table(self, part_id: int) -> pa.Table:
        """The part's FCGS rows (canonical labeling) as an arrow table, ordered by grasp_id."""
        return relation(self.con, "select_fcgs", {"pid": int(part_id)}).to_arrow_table()

    # -- writing -------------------------------------------------------------------
    def next_generation(self) -> int:
        """The generation the next write takes: above every stored one, whatever meta says."""
        meta = int(run_statement(self.con, "next_generation").fetchone()[0])
        top = run_statement(self.con, "max_generation").fetchone()[0]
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
                    fsync_dir(target.parent)
                written.append(target)
                sums[key.replace("_file", "_sha256")] = sha256_file(target)
                if hook:
                    hook("shards")
        except OSError as exc:
            remove_paths(written)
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
        old = run_statement(self.con, "part_exists", [pid]).fetchone()
        old = self.part_by_id(pid) if old is not None else None
        try:
            with self.transaction() as con:
                self._upgrade(con)
                if old is not None:
                    _delete_part_rows(con, pid)
                run_statement(con, "insert_row", [row[c] for c in schema.PART_NAMES], table="parts",
                              columns=", ".join(schema.PART_NAMES), marks=", ".join("?" for _ in schema.PART_NAMES))
                ctab = pa.table({"part_id": np.full(len(contacts["x"]), pid, dtype=np.int64), **contacts})
                con.register(_NEW_CONTACTS, ctab)
                run_statement(con, "insert_contacts", columns=", ".join(schema.CONTACT_NAMES), source=_NEW_CONTACTS)
                con.unregister(_NEW_CONTACTS)
                run_statement(con, "set_next_generation", [str(staged["generation"] + 1)])
                self.refresh_views()
                if hook:
                    hook("commit")
        except duckdb.Error as exc:
            remove_paths([self.path / staged[k] for k in FILE_KEYS])
            raise GripError(f"cannot write the catalog ({str(exc).splitlines()[0]})", self.path) from None
        if hook:
            hook("cleanup")  # committed, not yet checkpointed; the replaced files are still there
        if old is not None:
            self._remove_files(old)
        return row

    def _upgrade(self, con) -> None:
        """Bring a catalog of an older schema_version to this one, inside the caller's transaction."""
        have = int(run_statement(con, "schema_version").fetchone()[0])
        if have < 2:  # version 2: n_fc NULL when not counted
            run_statement(con, "upgrade_n_fc")
        if have < 3:  # version 3: torque_scale, best_c1..3
            for column, sql_type, default in schema.part_upgrades(_part_columns(con)):
                run_statement(con, "add_part_column", column=column, type=sql_type, default=default)
            self._select = ", ".join(schema.PART_NAMES)
        if have < schema.SCHEMA_VERSION:
            run_statement(con, "set_schema_version", [str(schema.SCHEMA_VERSION)])

    def _new_part_id(self) -> int:
        got = run_statement(self.con, "max_part_id").fetchone()[0]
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
        self.drop_part_rows([int(row["part_id"])])
        self._remove_files(row)
        return row

    def drop_part_rows(self, part_ids: list[int]) -> None:
        """Delete the parts and contacts rows of ``part_ids`` and rewrite the views, in one transaction."""
        with self.transaction() as con:
            for pid in part_ids:
                _delete_part_rows(con, pid)
            self.refresh_views()

    # -- consistency (check) ---------------------------------------------------------
    def row_counts(self, part_id: int) -> dict:
        """{"fcgs", "labelings", "contacts"}: the rows each holds for ``part_id``."""
        return {v: run_statement(self.con, "count_part_rows", [part_id], relation=v).fetchone()[0]
                for v in (*(v for v, _, _ in VIEWS), "contacts")}

    def orphan_contact_parts(self) -> list[int]:
        """part_ids that have contacts but no parts row, ascending."""
        got = run_statement(self.con, "orphan_contact_parts").fetchall()
        return [int(r[0]) for r in got]


def _part_columns(con) -> set[str]:
    """The column names of the catalog's parts table."""
    return {r[0] for r in run_statement(con, "part_columns").fetchall()}


def _delete_part_rows(con, part_id: int) -> None:
    """Delete a part's contacts and parts rows (inside the caller's transaction)."""
    run_statement(con, "delete_part_contacts", [part_id])
    run_statement(con, "delete_part", [part_id])


def _view_query(sql: str) -> str:
    """The query of a view's stored SQL (``CREATE [TEMP] VIEW name AS <query>``): what a stored
    and a TEMP view of the same name must share."""
    return sql.partition(" AS ")[2]
