-- The distinct (pivot labeling lid AS pg, part pidx) such that the pivot labeling has a partner in
-- that part: solve_join.sql for one-point hulls (lo = hi = the labeling's own values), with
-- narrower rows. Same cells, same residual expressions with lo = hi = v, so the same decisions.
-- Placeholders (store/search.py): probe (the pivot labelings asked), build (the labelings
-- searched for partners: sv_thin of every other part, or sv_lab of part $pidx).
WITH c AS (
    SELECT lid AS pg, g1 AS v1, g2 AS v2, d AS vd, p1 AS w1, p2 AS w2, p3 AS w3, t1 AS a1, t2 AS a2, t3 AS a3,
           floor((g1 - $tg) / $wg - $dl)::BIGINT AS l1, floor((g1 + $tg) / $wg + $dl)::BIGINT AS u1,
           floor((g2 - $tg) / $wg - $dl)::BIGINT AS l2, floor((g2 + $tg) / $wg + $dl)::BIGINT AS u2,
           floor((ln(d) - $lnr) / $wd - $dl)::BIGINT AS l3, floor((ln(d) + $lnr) / $wd + $dl)::BIGINT AS u3,
           sv_tfirst(t1, t1, $tt, $pi, $wt, $nt, $dl) AS l4, sv_tlast(t1, t1, $tt, $pi, $tp, $wt, $nt, $dl) AS u4,
           sv_tfirst(t2, t2, $tt, $pi, $wt, $nt, $dl) AS l5, sv_tlast(t2, t2, $tt, $pi, $tp, $wt, $nt, $dl) AS u5,
           sv_tfirst(t3, t3, $tt, $pi, $wt, $nt, $dl) AS l6, sv_tlast(t3, t3, $tt, $pi, $tp, $wt, $nt, $dl) AS u6
    FROM {probe}
), n AS (
    SELECT *, u1 - l1 + 1 AS n1, u2 - l2 + 1 AS n2, u3 - l3 + 1 AS n3, u4 - l4 + 1 AS n4, u5 - l5 + 1 AS n5,
           u6 - l6 + 1 AS n6
    FROM c
), e AS (
    SELECT pg, v1, v2, vd, w1, w2, w3, a1, a2, a3, l1, l2, l3, l4, l5, l6, n1, n2, n3, n4, n5, n6,
           unnest(range(n1 * n2 * n3 * n4 * n5 * n6)) AS i
    FROM n
), probe AS (
    SELECT pg, v1, v2, vd, w1, w2, w3, a1, a2, a3,
           l1 + i % n1 AS k1, l2 + (i // n1) % n2 AS k2, l3 + (i // (n1 * n2)) % n3 AS k3,
           sv_tkey(l4 + (i // (n1 * n2 * n3)) % n4, $nt) AS k4,
           sv_tkey(l5 + (i // (n1 * n2 * n3 * n4)) % n5, $nt) AS k5,
           sv_tkey(l6 + (i // (n1 * n2 * n3 * n4 * n5)) % n6, $nt) AS k6
    FROM e
)
SELECT DISTINCT pg, pidx
FROM (SELECT s.pg, s.v1, s.v2, s.vd, s.w1, s.w2, s.w3, s.a1, s.a2, s.a3,
             x.pidx, x.g1, x.g2, x.d, x.p1, x.p2, x.p3, x.t1, x.t2, x.t3
      FROM probe s JOIN (SELECT * FROM {build}) x
        ON x.hg1 = s.k1 AND x.hg2 = s.k2 AND x.hd = s.k3 AND x.ht1 = s.k4 AND x.ht2 = s.k5 AND x.ht3 = s.k6
      OFFSET 0) m
WHERE g1 - v1 <= $tg AND v1 - g1 <= $tg
  AND g2 - v2 <= $tg AND v2 - g2 <= $tg
  AND d <= vd * $rd AND vd <= d * $rd
  AND p1 - w1 <= $tf AND w1 - p1 <= $tf
  AND p2 - w2 <= $tf AND w2 - p2 <= $tf
  AND p3 - w3 <= $tf AND w3 - p3 <= $tf
  AND least(sv_wrap(t1 - a1, $tp), sv_wrap(a1 - t1, $tp)) <= $tt
  AND least(sv_wrap(t2 - a2, $tp), sv_wrap(a2 - t2, $tp)) <= $tt
  AND least(sv_wrap(t3 - a3, $tp), sv_wrap(a3 - t3, $tp)) <= $tt
