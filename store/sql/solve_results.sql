-- The witnesses with every part's chosen labeling, one row per (pivot grasp, part),
-- step = the part's place in the search order (0 = the pivot).
SELECT w.pg, w.score, w.step, x.part_id, x.grasp_id, x.perm, x.c1, x.c2, x.c3, x.q,
       x.g1, x.g2, x.d, x.p1, x.p2, x.p3, x.t1, x.t2, x.t3,
       w.lo_g1, w.hi_g1, w.lo_g2, w.hi_g2, w.lo_d, w.hi_d, w.lo_p1, w.hi_p1, w.lo_p2, w.hi_p2,
       w.lo_p3, w.hi_p3, w.a_t1, w.b_t1, w.a_t2, w.b_t2, w.a_t3, w.b_t3
FROM (SELECT *, unnest(path) AS lid, generate_subscripts(path, 1) - 1 AS step FROM sv_wit) w
JOIN sv_lab x ON x.lid = w.lid
ORDER BY w.pg, w.step;
