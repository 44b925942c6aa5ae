-- Initial search states: one per labeling of the pivot grasps still undecided
-- (table sv_todo(pg)); a state's hull is the single point; sid numbers the states in (pg, path)
-- order (solve_topk.sql relies on it).
CREATE OR REPLACE TEMP TABLE sv_state AS
SELECT row_number() OVER (ORDER BY x.grasp_id, x.lid) AS sid, x.grasp_id AS pg, x.q AS score, [x.lid] AS path,
       x.g1 AS lo_g1, x.g1 AS hi_g1, x.g2 AS lo_g2, x.g2 AS hi_g2, x.d AS lo_d, x.d AS hi_d,
       x.p1 AS lo_p1, x.p1 AS hi_p1, x.p2 AS lo_p2, x.p2 AS hi_p2, x.p3 AS lo_p3, x.p3 AS hi_p3,
       x.t1 AS a_t1, x.t1 AS b_t1, x.t2 AS a_t2, x.t2 AS b_t2, x.t3 AS a_t3, x.t3 AS b_t3
FROM sv_lab x SEMI JOIN sv_todo t ON x.grasp_id = t.pg
WHERE x.pidx = 0
ORDER BY pg, path;
