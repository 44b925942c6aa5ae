-- A bounded step: per pivot grasp, the $k best grown states, as (sid, lid) (the state and
-- the labeling that extends it): highest worst-part stored Q least(score, q) first, ties the
-- smallest path (sid numbers a pivot grasp's states in path order, and the grown path is the
-- state's path plus lid, so (sid, lid) orders them as the paths do); and how many there were
-- (n > $k: the pivot was truncated). Scalar keys: min_by on the grown states' own lists and
-- hulls was 3x slower on similar parts.
CREATE OR REPLACE TEMP TABLE sv_agg AS
SELECT pg, count(*) AS n, min_by({'sid': sid, 'lid': lid}, {'s': -score, 'sid': sid, 'lid': lid}, $k) AS top
FROM ({grown}) g
GROUP BY pg;
-- The kept grown states themselves (hull, score and path: solve_grown.sql's projection). The
-- big table on the left: hash tables are built on the right side (store/search.py).
CREATE OR REPLACE TEMP TABLE sv_next AS
SELECT {grown_state}
FROM (SELECT s.pg, s.score, s.path, s.lo_g1, s.hi_g1, s.lo_g2, s.hi_g2, s.lo_d, s.hi_d,
             s.lo_p1, s.hi_p1, s.lo_p2, s.hi_p2, s.lo_p3, s.hi_p3, s.a_t1, s.b_t1, s.a_t2, s.b_t2, s.a_t3, s.b_t3,
             x.lid, x.q, x.g1, x.g2, x.d, x.p1, x.p2, x.p3, x.t1, x.t2, x.t3
      FROM (SELECT * FROM sv_lab WHERE pidx = $pidx) x
      JOIN (SELECT unnest(top, recursive := true) FROM sv_agg) a ON x.lid = a.lid
      JOIN sv_state s ON s.sid = a.sid) m;
