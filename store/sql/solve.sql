-- The solve's reads (store/search.py, store/rules.py), on the search connection: an
-- in-memory DuckDB whose TEMP view labelings is the solve's snapshot (create_temp_view).

-- name: solve_labels
-- One solved part's labelings for the search: the rows of view `labelings` of part $part_id
-- that are admissible under this solve's eps_d (docs/design.md §6 "Admissible labelings"; perm 0,
-- the canonical labeling, always is), theta moved into (-pi, pi] (the feature range of
-- engine.match.normalize_theta), in a stable order (grasp_id, perm). The search indexes the
-- features itself (engine/probe.py).
SELECT grasp_id::BIGINT AS grasp_id, perm::TINYINT AS perm, c1::INTEGER AS c1, c2::INTEGER AS c2,
       c3::INTEGER AS c3, quality::DOUBLE AS q,
       gamma1::DOUBLE AS g1, gamma2::DOUBLE AS g2, d::DOUBLE AS d,
       phi1::DOUBLE AS p1, phi2::DOUBLE AS p2, phi3::DOUBLE AS p3,
       CASE WHEN theta1 <= -$pi THEN theta1 + 2 * $pi ELSE theta1 END::DOUBLE AS t1,
       CASE WHEN theta2 <= -$pi THEN theta2 + 2 * $pi ELSE theta2 END::DOUBLE AS t2,
       CASE WHEN theta3 <= -$pi THEN theta3 + 2 * $pi ELSE theta3 END::DOUBLE AS t3
FROM labelings
WHERE part_id = $part_id AND (perm = 0 OR (len12 * (1 + $eps_d) >= len23 AND len23 * (1 + $eps_d) >= len31))
ORDER BY grasp_id, perm;

-- name: solve_best
-- A part's best stored grasps (canonical labeling), for designs of a single part.
SELECT grasp_id, perm, c1, c2, c3, quality, gamma1, gamma2, d, phi1, phi2, phi3, theta1, theta2, theta3
FROM labelings
WHERE part_id = $part_id AND perm = 0
ORDER BY quality DESC, grasp_id
LIMIT $n;

-- name: solve_generations
-- The generation of each solved part (on the catalog): a solve refuses to store designs of
-- parts that changed while it ran.
SELECT part_id, generation FROM parts WHERE list_contains($part_ids::BIGINT[], part_id) ORDER BY part_id;

-- name: search_rule_view
-- The labelings of {view} that some allowed template can build: {rule} is the predicate
-- store/rules.py builds from the templates' constants on the stored feature columns.
SELECT * FROM ({view}) AS lab WHERE {rule}
