-- Forward checking: a state whose hull no labeling of some part still to be joined can
-- extend can complete no solution (every solution's hull contains the state's); drop it.
-- The inner queries (alive_thin, alive_rest): solve_join.sql over the states against labelings of the parts
-- in $rest ($nrest of them), projected to the distinct (sid, pidx) that fit. Two passes, the
-- same decisions as one: the thinned labelings (sv_thin) first, which on similar parts show
-- most states alive at a fraction of the matches; then, for the states not yet shown alive
-- (sv_unproven), all labelings of just the parts some of them still lack (sv_miss; both run
-- only when there are any: store/search.py).
CREATE OR REPLACE TEMP TABLE sv_fit AS
{alive_thin};
CREATE OR REPLACE TEMP TABLE sv_unproven AS
SELECT sid FROM sv_state WHERE sid NOT IN (SELECT sid FROM sv_fit GROUP BY sid HAVING count(*) = $nrest);
CREATE OR REPLACE TEMP TABLE sv_miss AS
SELECT DISTINCT r.pidx
FROM sv_unproven s, (SELECT unnest($rest::INTEGER[]) AS pidx) r
WHERE NOT EXISTS (SELECT 1 FROM sv_fit f WHERE f.sid = s.sid AND f.pidx = r.pidx);
INSERT INTO sv_fit
{alive_rest};
CREATE OR REPLACE TEMP TABLE sv_keep AS
SELECT sid FROM sv_fit GROUP BY sid HAVING count(DISTINCT pidx) = $nrest;
DELETE FROM sv_state s WHERE NOT EXISTS (SELECT 1 FROM sv_keep k WHERE k.sid = s.sid);
