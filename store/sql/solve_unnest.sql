-- The states kept by solve_topk.sql, one row each, in a deterministic order.
CREATE OR REPLACE TEMP TABLE sv_state AS
SELECT * FROM (SELECT pg, unnest(top, recursive := true) FROM sv_agg)
ORDER BY pg, path;
