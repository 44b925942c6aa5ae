-- The designs of the last solve and their simulations (store/designs.py): written by solve
-- and simulate, read by designs, export and the FreeCAD plugin. {table}, {columns}: from the
-- column tuples of store/designs.py.

-- name: insert_rows
-- Every row of {source} (an arrow table registered for this statement) into {table}: {columns}.
INSERT INTO {table} ({columns}) SELECT {columns} FROM {source}

-- name: create_table
CREATE TABLE IF NOT EXISTS {table} ({columns})

-- name: add_column
-- A column a project solved by an older gripdesign lacks.
ALTER TABLE {table} ADD COLUMN IF NOT EXISTS {column} {type}

-- name: main_tables
SELECT table_name FROM duckdb_tables() WHERE schema_name = 'main'

-- name: last_solve_id
SELECT max(solve_id) FROM solves

-- name: clear_table
DELETE FROM {table}

-- name: delete_simulation
-- The rows of {table} of one (design_id, template) simulated.
DELETE FROM {table} WHERE design_id = ? AND template = ?

-- name: select_simulations
SELECT * FROM simulations ORDER BY design_id, created_at, template, part_id

-- name: select_solves
SELECT * FROM solves

-- name: select_design
SELECT * FROM designs WHERE design_id = ?

-- name: count_designs
SELECT count(*) FROM designs

-- name: select_design_parts
SELECT * FROM design_parts WHERE design_id = ? ORDER BY part_id

-- name: select_designs
SELECT * FROM designs ORDER BY design_id

-- name: select_all_design_parts
SELECT * FROM design_parts ORDER BY design_id, part_id

-- name: select_design_buildable
SELECT * FROM design_buildable ORDER BY design_id, template_rank

-- name: best_buildable
SELECT min(design_id) FROM design_buildable WHERE passed
