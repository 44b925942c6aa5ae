-- The parts and their contacts: what add-part, remove-part and the readers of a stored
-- part run (store/catalog.py). {columns}: a select list from store/schema.py.

-- name: select_parts
SELECT {columns} FROM parts ORDER BY part_id

-- name: select_part_by_name
SELECT {columns} FROM parts WHERE name = ?

-- name: select_part_by_id
SELECT {columns} FROM parts WHERE part_id = ?

-- name: part_exists
SELECT part_id FROM parts WHERE part_id = ?

-- name: max_part_id
SELECT max(part_id) FROM parts

-- name: next_generation
SELECT value FROM meta WHERE key = 'next_generation'

-- name: max_generation
SELECT max(generation) FROM parts

-- name: set_next_generation
UPDATE meta SET value = ? WHERE key = 'next_generation'

-- name: select_contacts
SELECT {columns} FROM contacts WHERE part_id = ? ORDER BY contact_id

-- name: select_fcgs
-- A part's FCGS rows (canonical labeling), in grasp order.
SELECT * FROM fcgs WHERE part_id = $pid ORDER BY grasp_id

-- name: insert_contacts
-- A part's contacts from the registered arrow table {source}.
INSERT INTO contacts SELECT {columns} FROM {source}

-- name: delete_part_contacts
DELETE FROM contacts WHERE part_id = ?

-- name: delete_part
DELETE FROM parts WHERE part_id = ?
