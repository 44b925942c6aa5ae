-- The search's labelings: the rows of view `labelings` of the solved parts that are
-- admissible under this solve's eps_d (docs/design.md §6 "Admissible labelings"; perm 0, the
-- canonical labeling, always is), theta moved into (-pi, pi], and the home grid cell of
-- the six gridded dimensions (gamma1, gamma2, ln d, theta1..3; cell = 4 eps), recomputed
-- here from the features with this solve's tolerances (the formula of engine/grid.py; the
-- stored k_ columns follow the tolerances each part was added with, which may differ).
-- pidx = position of the part in $part_ids (the pivot first). lid: a stable row id.
CREATE OR REPLACE TEMP TABLE sv_lab AS
WITH o AS (
    SELECT unnest($part_ids::BIGINT[]) AS part_id, generate_subscripts($part_ids::BIGINT[], 1) - 1 AS pidx
), l AS (
    SELECT o.pidx::INTEGER AS pidx, l.part_id::BIGINT AS part_id, l.grasp_id::BIGINT AS grasp_id,
           l.perm::INTEGER AS perm, l.c1::INTEGER AS c1, l.c2::INTEGER AS c2, l.c3::INTEGER AS c3,
           l.quality::DOUBLE AS q,
           l.gamma1::DOUBLE AS g1, l.gamma2::DOUBLE AS g2, l.d::DOUBLE AS d,
           l.phi1::DOUBLE AS p1, l.phi2::DOUBLE AS p2, l.phi3::DOUBLE AS p3,
           CASE WHEN l.theta1 <= -$pi THEN l.theta1 + $tp ELSE l.theta1 END::DOUBLE AS t1,
           CASE WHEN l.theta2 <= -$pi THEN l.theta2 + $tp ELSE l.theta2 END::DOUBLE AS t2,
           CASE WHEN l.theta3 <= -$pi THEN l.theta3 + $tp ELSE l.theta3 END::DOUBLE AS t3
    FROM labelings l JOIN o ON l.part_id = o.part_id
    WHERE l.perm = 0 OR (l.len12 * (1 + $eps_d) >= l.len23 AND l.len23 * (1 + $eps_d) >= l.len31)
)
SELECT (row_number() OVER (ORDER BY pidx, grasp_id, perm) - 1)::BIGINT AS lid,
       pidx, part_id, grasp_id, perm, c1, c2, c3, q, g1, g2, d, p1, p2, p3, t1, t2, t3,
       floor(g1 / $wg)::BIGINT AS hg1,
       floor(g2 / $wg)::BIGINT AS hg2,
       floor(ln(d) / $wd)::BIGINT AS hd,
       sv_tcell(t1, $pi, $wt, $nt) AS ht1,
       sv_tcell(t2, $pi, $wt, $nt) AS ht2,
       sv_tcell(t3, $pi, $wt, $nt) AS ht3
FROM l
ORDER BY lid;
