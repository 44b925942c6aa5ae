-- One step of the search: every state of the states table (a hull per dimension) joined to the
-- labelings of part $pidx whose point keeps the hull a solution box (docs/design.md §7 "Solution":
-- max - min <= 2 eps; max <= min (1 + eps_d)^2 for d; shortest arc <= 2 eps_theta).
-- Hash equi-join on the six grid cells: a state emits every cell its hull may still
-- reach (at most 2 per dimension, cell = 4 eps), a labeling sits in its home cell, so
-- each (state, labeling) pair meets at most once; the residual filter then decides
-- exactly, with the expressions of gripdesign.engine.match.hull_add.
-- Placeholders filled by store/search.py: states (table), select (projection of m), source (the
-- labelings table joined: sv_lab, or sv_thin in the thinned round), lab (which of its rows:
-- `pidx = $pidx`, or the remaining parts for solve_alive.sql), pair (the join's two sides in build
-- order, right = hash table: `probe s JOIN (labelings) x`, or the other way round for a
-- handful of states).
WITH c0 AS (
    -- first cell and cell count per gridded dimension of the values the hull may still take
    SELECT s.*,
           floor((s.hi_g1 - $tg) / $wg - $dl)::BIGINT AS l1, floor((s.lo_g1 + $tg) / $wg + $dl)::BIGINT AS u1,
           floor((s.hi_g2 - $tg) / $wg - $dl)::BIGINT AS l2, floor((s.lo_g2 + $tg) / $wg + $dl)::BIGINT AS u2,
           floor((ln(s.hi_d) - $lnr) / $wd - $dl)::BIGINT AS l3, floor((ln(s.lo_d) + $lnr) / $wd + $dl)::BIGINT AS u3,
           sv_tfirst(s.a_t1, s.b_t1, $tt, $pi, $wt, $nt, $dl) AS l4,
           sv_tlast(s.a_t1, s.b_t1, $tt, $pi, $tp, $wt, $nt, $dl) AS u4,
           sv_tfirst(s.a_t2, s.b_t2, $tt, $pi, $wt, $nt, $dl) AS l5,
           sv_tlast(s.a_t2, s.b_t2, $tt, $pi, $tp, $wt, $nt, $dl) AS u5,
           sv_tfirst(s.a_t3, s.b_t3, $tt, $pi, $wt, $nt, $dl) AS l6,
           sv_tlast(s.a_t3, s.b_t3, $tt, $pi, $tp, $wt, $nt, $dl) AS u6
    FROM {states} s
), c AS (
    SELECT *, u1 - l1 + 1 AS n1, u2 - l2 + 1 AS n2, u3 - l3 + 1 AS n3, u4 - l4 + 1 AS n4, u5 - l5 + 1 AS n5,
           u6 - l6 + 1 AS n6
    FROM c0
), e AS (
    -- one row per cell combination: combination i, digits in the mixed radix (n1, ..., n6)
    SELECT *, unnest(range(n1 * n2 * n3 * n4 * n5 * n6)) AS i FROM c
), probe AS (
    SELECT *, l1 + i % n1 AS k1, l2 + (i // n1) % n2 AS k2, l3 + (i // (n1 * n2)) % n3 AS k3,
           sv_tkey(l4 + (i // (n1 * n2 * n3)) % n4, $nt) AS k4,
           sv_tkey(l5 + (i // (n1 * n2 * n3 * n4)) % n5, $nt) AS k5,
           sv_tkey(l6 + (i // (n1 * n2 * n3 * n4 * n5)) % n6, $nt) AS k6
    FROM e
)
SELECT {select}
FROM (SELECT s.sid, s.pg, s.score, s.path, s.lo_g1, s.hi_g1, s.lo_g2, s.hi_g2, s.lo_d, s.hi_d,
             s.lo_p1, s.hi_p1, s.lo_p2, s.hi_p2, s.lo_p3, s.hi_p3, s.a_t1, s.b_t1, s.a_t2, s.b_t2, s.a_t3, s.b_t3,
             x.pidx, x.lid, x.q, x.g1, x.g2, x.d, x.p1, x.p2, x.p3, x.t1, x.t2, x.t3
      FROM {pair}
        ON x.hg1 = s.k1 AND x.hg2 = s.k2 AND x.hd = s.k3 AND x.ht1 = s.k4 AND x.ht2 = s.k5 AND x.ht3 = s.k6
      OFFSET 0) m
-- the residual filter, after the join (cheap and selective tests first); OFFSET 0 keeps
-- the optimizer from moving it into the hash join, where it evaluates three times slower.
-- gamma, phi: max - min <= 2 eps is x - lo <= 2 eps and hi - x <= 2 eps for a valid hull;
-- d: max <= min (1 + eps_d)^2 likewise is x <= lo r and hi <= x r (bit-identical decisions);
-- theta: the arc grown the shorter way round, least(wrap(x - a), wrap(b - x)), unless x is
-- inside the arc, when that is <= the arc's own length <= 2 eps (engine.match.hull_add)
WHERE g1 - lo_g1 <= $tg AND hi_g1 - g1 <= $tg
  AND g2 - lo_g2 <= $tg AND hi_g2 - g2 <= $tg
  AND d <= lo_d * $rd AND hi_d <= d * $rd
  AND p1 - lo_p1 <= $tf AND hi_p1 - p1 <= $tf
  AND p2 - lo_p2 <= $tf AND hi_p2 - p2 <= $tf
  AND p3 - lo_p3 <= $tf AND hi_p3 - p3 <= $tf
  AND least(sv_wrap(t1 - a_t1, $tp), sv_wrap(b_t1 - t1, $tp)) <= $tt
  AND least(sv_wrap(t2 - a_t2, $tp), sv_wrap(b_t2 - t2, $tp)) <= $tt
  AND least(sv_wrap(t3 - a_t3, $tp), sv_wrap(b_t3 - t3, $tp)) <= $tt
