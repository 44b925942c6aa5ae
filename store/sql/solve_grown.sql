-- projection of solve_join.sql for a JOIN: the grown state
pg, least(score, q) AS score, list_append(path, lid) AS path,
least(lo_g1, g1) AS lo_g1, greatest(hi_g1, g1) AS hi_g1,
least(lo_g2, g2) AS lo_g2, greatest(hi_g2, g2) AS hi_g2,
least(lo_d, d) AS lo_d, greatest(hi_d, d) AS hi_d,
least(lo_p1, p1) AS lo_p1, greatest(hi_p1, p1) AS hi_p1,
least(lo_p2, p2) AS lo_p2, greatest(hi_p2, p2) AS hi_p2,
least(lo_p3, p3) AS lo_p3, greatest(hi_p3, p3) AS hi_p3,
sv_arc_a(a_t1, b_t1, t1, $tp) AS a_t1, sv_arc_b(a_t1, b_t1, t1, $tp) AS b_t1,
sv_arc_a(a_t2, b_t2, t2, $tp) AS a_t2, sv_arc_b(a_t2, b_t2, t2, $tp) AS b_t2,
sv_arc_a(a_t3, b_t3, t3, $tp) AS a_t3, sv_arc_b(a_t3, b_t3, t3, $tp) AS b_t3
