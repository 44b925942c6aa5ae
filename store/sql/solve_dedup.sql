-- An exhaustive step: every grown state, states of one pivot grasp with the same hull
-- merged (same future), keeping the best path (highest worst-part Q, then smallest path).
CREATE OR REPLACE TEMP TABLE sv_state AS
SELECT pg, b.score AS score, b.path AS path,
       lo_g1, hi_g1, lo_g2, hi_g2, lo_d, hi_d, lo_p1, hi_p1, lo_p2, hi_p2, lo_p3, hi_p3,
       a_t1, b_t1, a_t2, b_t2, a_t3, b_t3
FROM (SELECT pg, lo_g1, hi_g1, lo_g2, hi_g2, lo_d, hi_d, lo_p1, hi_p1, lo_p2, hi_p2, lo_p3, hi_p3,
             a_t1, b_t1, a_t2, b_t2, a_t3, b_t3,
             min_by({'score': score, 'path': path}, {'s': -score, 't': path}) AS b
      FROM ({grown}) g
      GROUP BY ALL)
ORDER BY pg, path;
