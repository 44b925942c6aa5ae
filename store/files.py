"""The project's files: atomic writes, checksums, the parquet spool of a part's shards, mesh bytes.

Every file is written under a temporary name, flushed, renamed and its folder fsynced, so a crash
leaves either the old file or the new one (docs/reliability.md). ``shard_problem`` says what is
wrong with a committed shard; ``remove_paths`` clears what an unfinished write left.
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import os
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

FILE_KEYS = ("fcgs_file", "labels_file", "mesh_file")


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
    fsync_dir(path.parent)


def fsync_dir(folder: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


# No dictionary encoding: the columns are floats and near-unique ids, where it only costs (docs/benchmarks.md).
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


def shard_problem(path: Path, sch: pa.Schema) -> str | None:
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


def remove_paths(paths: list[Path]) -> None:
    """Best-effort removal of files (and then folders) written by an unfinished write."""
    for p in sorted(paths, key=lambda q: q.is_dir()):
        with contextlib.suppress(OSError):
            p.rmdir() if p.is_dir() else p.unlink()
