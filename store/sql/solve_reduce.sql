-- Pairwise reduction (arc consistency): a pivot labeling that has no partner in some other
-- part within the solution condition can be in no solution; drop it. sv_found holds the
-- (pivot labeling, part) pairs with a partner. Two passes, the same decisions as one: the
-- thinned labelings (sv_thin) of every other part at once first, which find a partner for
-- most labelings of similar parts at a fraction of the matches; then, part by part, all
-- labelings of part $pidx for the pivot labelings still without a partner there (run only
-- when there are any: store/search.py).
CREATE OR REPLACE TEMP TABLE sv_found AS
{semi_thin};
INSERT INTO sv_found
{semi_rest};
DELETE FROM sv_lab WHERE pidx = 0 AND lid NOT IN (SELECT pg FROM sv_found GROUP BY pg HAVING count(*) = $nother);
