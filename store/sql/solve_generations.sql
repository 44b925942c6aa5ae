-- The generation of each solved part: a solve refuses to store designs of parts that
-- changed while it ran.
SELECT part_id, generation FROM parts WHERE list_contains($part_ids::BIGINT[], part_id) ORDER BY part_id;
