-- The views fcgs and labelings over exactly the committed shard files (store/views.py,
-- store/catalog.py). A view cannot hold parameters: its paths, part ids and messages are
-- literals in slots. The text of these is what the catalog stores, so it stays as it is.

-- name: view_files
SELECT part_id, name, fcgs_file, labels_file FROM parts ORDER BY part_id

-- name: create_view
CREATE OR REPLACE VIEW {view} AS {body}

-- name: create_temp_view
CREATE OR REPLACE TEMP VIEW {view} AS {body}

-- name: view_shard
-- One committed shard: {path} a quoted literal (glob characters escaped), {columns} its casts.
SELECT CAST({part_id} AS BIGINT) AS part_id, {columns} FROM read_parquet({path})

-- name: view_broken_shard
-- A committed shard that is missing or damaged: reading it raises {message}.
SELECT CAST({part_id} AS BIGINT) AS part_id, {columns} FROM range(1) WHERE error({message}) IS NULL

-- name: view_empty
-- A view with no parts: typed columns, no rows.
SELECT {columns} WHERE false
