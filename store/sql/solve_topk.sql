-- A bounded step: per pivot grasp, the $k best grown states (min_by on (-score, path)) (highest worst-part stored Q,
-- ties the smallest path), and how many there were (n > $k: the pivot was truncated).
CREATE OR REPLACE TEMP TABLE sv_agg AS
SELECT pg, count(*) AS n,
       min_by({'score': score, 'path': path,
               'lo_g1': lo_g1, 'hi_g1': hi_g1, 'lo_g2': lo_g2, 'hi_g2': hi_g2, 'lo_d': lo_d, 'hi_d': hi_d,
               'lo_p1': lo_p1, 'hi_p1': hi_p1, 'lo_p2': lo_p2, 'hi_p2': hi_p2, 'lo_p3': lo_p3, 'hi_p3': hi_p3,
               'a_t1': a_t1, 'b_t1': b_t1, 'a_t2': a_t2, 'b_t2': b_t2, 'a_t3': a_t3, 'b_t3': b_t3},
              {'s': -score, 't': path}, $k) AS top
FROM ({grown}) g
GROUP BY pg;
