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
