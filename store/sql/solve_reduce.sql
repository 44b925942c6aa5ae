-- Pairwise reduction (arc consistency): a labeling of part $src that has no partner in
-- part $pidx within the solution condition can be in no solution; drop it.
CREATE OR REPLACE TEMP TABLE sv_keep AS
{semi};
DELETE FROM sv_lab WHERE pidx = $src AND lid NOT IN (SELECT pg FROM sv_keep);
