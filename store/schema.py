"""Every column name and table definition of the project store (docs/design.md §9, "The store").

Nothing outside store/ spells a column name. The catalog is DuckDB
(gripdesign.duckdb); FCGS and labelings live in hive-partitioned parquet shards
(fcgs/part_id=<id>/g<generation>.parquet, labels/part_id=<id>/...); each view reads
exactly the committed files, with part_id as a literal (store/catalog.py).
"""
from __future__ import annotations

import pyarrow as pa

from gripdesign.engine.features import FEATURE_NAMES
from gripdesign.store.statements import statement

DB_NAME = "gripdesign.duckdb"
FCGS_DIR = "fcgs"
LABELS_DIR = "labels"
MESH_DIR = "meshes"
SCHEMA_VERSION = 3  # 2: parts.n_fc may be NULL; 3: parts.torque_scale, best_c1..3 (older catalogs are
# read with those columns' defaults and upgraded on their next write)

KEY_NAMES = tuple(f"k_{f}" for f in FEATURE_NAMES)
LENGTH_NAMES = ("len12", "len23", "len31")

PART_COLUMNS = (
    ("part_id", "BIGINT PRIMARY KEY"),
    ("name", "VARCHAR NOT NULL UNIQUE"),
    ("source", "VARCHAR NOT NULL"),
    ("sha256", "VARCHAR NOT NULL"),
    ("shaping", "VARCHAR NOT NULL"),
    ("n_faces", "BIGINT NOT NULL"),
    ("n_contacts", "BIGINT NOT NULL"),
    ("n_triplets", "BIGINT NOT NULL"),
    ("n_fc", "BIGINT"),  # NULL: not counted (add-part --count-fc counts it)
    ("n_grasps", "BIGINT NOT NULL"),
    ("n_labelings", "BIGINT NOT NULL"),
    ("best_q", "DOUBLE"),
    ("com_x", "DOUBLE NOT NULL"),
    ("com_y", "DOUBLE NOT NULL"),
    ("com_z", "DOUBLE NOT NULL"),
    ("rho", "DOUBLE NOT NULL"),
    ("volume", "DOUBLE NOT NULL"),
    ("q_part", "DOUBLE NOT NULL"),
    ("mass", "DOUBLE"),
    ("accel", "DOUBLE"),
    ("units", "VARCHAR NOT NULL"),
    ("seconds", "DOUBLE NOT NULL"),
    ("generation", "BIGINT NOT NULL"),
    ("fcgs_file", "VARCHAR NOT NULL"),
    ("labels_file", "VARCHAR NOT NULL"),
    ("mesh_file", "VARCHAR NOT NULL"),
    ("fcgs_sha256", "VARCHAR NOT NULL"),
    ("labels_sha256", "VARCHAR NOT NULL"),
    ("mesh_sha256", "VARCHAR NOT NULL"),
    ("repairs", "VARCHAR NOT NULL"),
    ("added_at", "VARCHAR NOT NULL"),
    ("torque_scale", "VARCHAR NOT NULL"),  # engine.scales label: 'rho', 'paper' or '<L> mm'
    ("best_c1", "INTEGER"),  # the contacts (ids, ascending) of a triplet reaching best_q; NULL: none in FC
    ("best_c2", "INTEGER"),
    ("best_c3", "INTEGER"),
)
PART_NAMES = tuple(c for c, _ in PART_COLUMNS)
# columns added after version 2, with the value an older catalog's rows read as (SQL literals)
PART_ADDED = {"torque_scale": "'rho'", "best_c1": "NULL", "best_c2": "NULL", "best_c3": "NULL"}


def part_select(have: set[str]) -> str:
    """The SELECT list of every parts column for a catalog holding columns ``have``: a column added
    after version 2 that is missing reads as its PART_ADDED value (an older catalog, read-only)."""
    types = dict(PART_COLUMNS)
    return ", ".join(c if c in have or c not in PART_ADDED else
                     f"CAST({PART_ADDED[c]} AS {types[c].split()[0]}) AS {c}" for c in PART_NAMES)


def part_upgrades(have: set[str]) -> list[tuple[str, str, str]]:
    """(column, type, default) of the PART_ADDED columns a catalog lacks (statement add_part_column
    adds each; their old rows get the default)."""
    types = dict(PART_COLUMNS)
    return [(c, types[c].split()[0], PART_ADDED[c]) for c in PART_ADDED if c not in have]

CONTACT_COLUMNS = (
    ("part_id", "BIGINT NOT NULL"), ("contact_id", "INTEGER NOT NULL"),
    ("x", "DOUBLE NOT NULL"), ("y", "DOUBLE NOT NULL"), ("z", "DOUBLE NOT NULL"),
    ("nx", "DOUBLE NOT NULL"), ("ny", "DOUBLE NOT NULL"), ("nz", "DOUBLE NOT NULL"),
    ("tx", "DOUBLE NOT NULL"), ("ty", "DOUBLE NOT NULL"), ("tz", "DOUBLE NOT NULL"),
    ("face_id", "BIGINT NOT NULL"),
)
CONTACT_NAMES = tuple(c for c, _ in CONTACT_COLUMNS)

# parquet shard schemas (part_id comes from the hive partition folder)
FCGS_SCHEMA = pa.schema(
    [("grasp_id", pa.int64()), ("c1", pa.int32()), ("c2", pa.int32()), ("c3", pa.int32()),
     ("quality", pa.float64())]
    + [(f, pa.float64()) for f in FEATURE_NAMES]
    + [(k, pa.int32()) for k in KEY_NAMES]
)
LABELS_SCHEMA = pa.schema(
    [("grasp_id", pa.int64()), ("perm", pa.int8()), ("c1", pa.int32()), ("c2", pa.int32()),
     ("c3", pa.int32()), ("quality", pa.float64())]
    + [(f, pa.float64()) for f in FEATURE_NAMES]
    + [(n, pa.float64()) for n in LENGTH_NAMES]
    + [(k, pa.int32()) for k in KEY_NAMES]
)

DUCK_TYPES = {pa.int64(): "BIGINT", pa.int32(): "INTEGER", pa.int8(): "TINYINT", pa.float64(): "DOUBLE"}


def ddl() -> list[str]:
    """The statements creating the catalog tables (idempotent; store/sql/catalog.sql)."""
    parts = ", ".join(f"{c} {t}" for c, t in PART_COLUMNS)
    contacts = ", ".join(f"{c} {t}" for c, t in CONTACT_COLUMNS)
    return [statement("create_meta"), statement("create_parts", columns=parts),
            statement("create_contacts", columns=contacts), statement("create_grid")]


def empty_select(schema: pa.Schema) -> str:
    """A typed SELECT with no rows: what the views read when a project has no parts."""
    cols = ["CAST(NULL AS BIGINT) AS part_id"]
    cols += [f"CAST(NULL AS {DUCK_TYPES[f.type]}) AS {f.name}" for f in schema]
    return statement("view_empty", columns=", ".join(cols))
