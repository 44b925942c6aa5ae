-- Bookkeeping of the search rounds: pivot grasps truncated in this round, and the
-- witnesses found so far (same columns as a state).
CREATE OR REPLACE TEMP TABLE sv_trunc (pg BIGINT);
CREATE TEMP TABLE IF NOT EXISTS sv_wit (
    pg BIGINT, score DOUBLE, path BIGINT[],
    lo_g1 DOUBLE, hi_g1 DOUBLE, lo_g2 DOUBLE, hi_g2 DOUBLE, lo_d DOUBLE, hi_d DOUBLE,
    lo_p1 DOUBLE, hi_p1 DOUBLE, lo_p2 DOUBLE, hi_p2 DOUBLE, lo_p3 DOUBLE, hi_p3 DOUBLE,
    a_t1 DOUBLE, b_t1 DOUBLE, a_t2 DOUBLE, b_t2 DOUBLE, a_t3 DOUBLE, b_t3 DOUBLE);
