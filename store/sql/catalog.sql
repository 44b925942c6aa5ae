-- The catalog itself: connection settings, transactions, the tables' DDL, the schema
-- version and its migrations, the grid (store/catalog.py, store/schema.py). Column lists
-- come from store/schema.py ({columns}).

-- name: set_threads
-- The DuckDB threads of a catalog connection (store.locks.duckdb_threads).
SET threads = ?

-- name: keep_insertion_order
SET preserve_insertion_order = true

-- name: begin
BEGIN TRANSACTION

-- name: commit
COMMIT

-- name: rollback
ROLLBACK

-- name: create_meta
CREATE TABLE IF NOT EXISTS meta (key VARCHAR PRIMARY KEY, value VARCHAR NOT NULL)

-- name: create_parts
CREATE TABLE IF NOT EXISTS parts ({columns})

-- name: create_contacts
CREATE TABLE IF NOT EXISTS contacts ({columns}, PRIMARY KEY (part_id, contact_id))

-- name: create_grid
CREATE TABLE IF NOT EXISTS grid (dim VARCHAR PRIMARY KEY, width DOUBLE NOT NULL, ncells BIGINT NOT NULL)

-- name: init_meta
-- A new catalog's meta rows: its schema version ($1) and the first generation.
INSERT INTO meta VALUES ('schema_version', ?), ('next_generation', '1')

-- name: schema_version
SELECT value FROM meta WHERE key = 'schema_version'

-- name: set_schema_version
UPDATE meta SET value = ? WHERE key = 'schema_version'

-- name: part_columns
-- The column names of the catalog's parts table (an older catalog lacks some).
SELECT column_name FROM duckdb_columns() WHERE table_name = 'parts' AND schema_name = 'main' AND database_name = current_database()

-- name: probe_parts
-- Fails when the parts table cannot be read with this select list (not a gripdesign catalog).
SELECT {columns} FROM parts LIMIT 0

-- name: upgrade_n_fc
-- Schema version 2: n_fc is NULL when add-part did not count force closure.
ALTER TABLE parts ALTER COLUMN n_fc DROP NOT NULL

-- name: add_part_column
-- Schema version 3: a parts column an older catalog lacks; its old rows read {default}.
ALTER TABLE parts ADD COLUMN {column} {type} DEFAULT {default}

-- name: clear_grid
DELETE FROM grid

-- name: insert_grid
-- One grid dimension: its name, cell width and cell count (engine.grid.cell_widths).
INSERT INTO grid VALUES (?, ?, ?)

-- name: insert_row
-- One row of {table}: {columns} (names) and {marks} (one ? each).
INSERT INTO {table} ({columns}) VALUES ({marks})
