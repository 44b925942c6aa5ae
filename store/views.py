"""The public views fcgs and labelings: one SELECT over exactly the committed shard files.

The views name each committed shard by its absolute path (glob characters escaped, part_id a
literal: no hive partitioning, so no folder name above the project can inject a column). A
committed file that has gone missing or lost a column becomes a branch that raises a clear error
when read; with no parts a view is an empty typed select.
"""
from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from gripdesign.store import schema
from gripdesign.store.files import shard_problem
from gripdesign.store.statements import statement, union_all

VIEWS = (("fcgs", "fcgs_file", schema.FCGS_SCHEMA), ("labelings", "labels_file", schema.LABELS_SCHEMA))


_GLOB_CHARS = "*?["


def escape_glob(path: str) -> str:
    """A path DuckDB's read_parquet reads literally: each of * ? [ becomes a one-character class."""
    return "".join(f"[{c}]" if c in _GLOB_CHARS else c for c in path)


def sql_str(text: str) -> str:
    return "'" + text.replace("'", "''") + "'"


def view_body(root: Path, rows: list[dict], key: str, sch: pa.Schema) -> str:
    """The SELECT over exactly the committed files of ``rows`` (part_id, name, file columns...), paths under ``root``.

    A file that is missing or lacks the schema's columns becomes a branch that raises
    a clear error when read (reading other parts still works).
    """
    if not rows:
        return schema.empty_select(sch)
    cols = ", ".join(f"CAST({f.name} AS {schema.DUCK_TYPES[f.type]}) AS {f.name}" for f in sch)
    nulls = ", ".join(f"CAST(NULL AS {schema.DUCK_TYPES[f.type]}) AS {f.name}" for f in sch)
    branches = []
    for row in rows:
        pid, rel = int(row["part_id"]), row[key]
        path = root / rel
        bad = shard_problem(path, sch)
        if bad is None:
            branches.append(statement("view_shard", part_id=pid, columns=cols, path=sql_str(escape_glob(str(path)))))
        else:
            msg = f"part {row['name']!r}: {rel} {bad}; run `gripdesign check --repair`, then add the part again"
            branches.append(statement("view_broken_shard", part_id=pid, columns=nulls, message=sql_str(msg)))
    return union_all(branches)
