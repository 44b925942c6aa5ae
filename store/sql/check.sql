-- What `gripdesign check` compares (store/catalog.py): stored against temporary views, row
-- counts, orphan rows.

-- name: stored_views
-- The SQL of this connection's stored and TEMP views.
SELECT view_name, temporary, sql FROM duckdb_views() WHERE NOT internal AND schema_name = 'main' AND database_name IN ('temp', current_database())

-- name: count_part_rows
-- The rows of view or table {relation} of one part.
SELECT count(*) FROM {relation} WHERE part_id = ?

-- name: orphan_contact_parts
SELECT DISTINCT part_id FROM contacts WHERE part_id NOT IN (SELECT part_id FROM parts) ORDER BY part_id
