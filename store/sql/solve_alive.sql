-- Forward checking: a state whose hull no labeling of some part still to be joined can
-- extend can complete no solution (every solution's hull contains the state's); drop it.
-- The inner query: solve_join.sql over sv_state against the labelings of the $nrest parts in $rest,
-- projected to the distinct (pg, path, pidx) that fit. A state's path is unique to it.
CREATE OR REPLACE TEMP TABLE sv_keep AS
SELECT pg, path FROM ({alive}) a GROUP BY pg, path HAVING count(*) = $nrest;
DELETE FROM sv_state s WHERE NOT EXISTS (SELECT 1 FROM sv_keep k WHERE k.pg = s.pg AND k.path = s.path);
