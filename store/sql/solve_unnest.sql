-- The states kept by solve_topk.sql become the states, numbered (sid) in (pg, path) order.
CREATE OR REPLACE TEMP TABLE sv_state AS
SELECT row_number() OVER (ORDER BY pg, path) AS sid, * FROM sv_next
ORDER BY pg, path;
DROP TABLE sv_next;
