-- Forward checking: a state whose hull no labeling of some part still to be joined can
-- extend can complete no solution (every solution's hull contains the state's); drop it.
-- The inner queries: solve_join.sql over the states against the labelings of the $nrest
-- parts in $rest, projected to the distinct (sid, pidx) that fit. Two passes, the same
-- decisions as one: the thinned labelings (sv_thin) first, which on similar parts show most
-- states alive at a fraction of the matches, then all labelings for the states not yet shown
-- alive.
CREATE OR REPLACE TEMP TABLE sv_keep AS
SELECT sid FROM ({alive_thin}) a GROUP BY sid HAVING count(*) = $nrest;
INSERT INTO sv_keep
SELECT sid FROM ({alive_rest}) a GROUP BY sid HAVING count(*) = $nrest;
DELETE FROM sv_state s WHERE NOT EXISTS (SELECT 1 FROM sv_keep k WHERE k.sid = s.sid);
