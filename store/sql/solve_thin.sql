-- The thinned labelings: per part and home grid cell (the six gridded dimensions), the
-- $per_cell labelings of highest stored Q (ties: the smallest lid). An index that finds
-- some partners fast on similar parts (their labelings crowd into few cells), never a
-- decision: what the thinned labelings do not find, the search asks all labelings
-- (store/search.py: the thinned round decides no pivot grasp negatively; the reduction's and
-- forward checking's second passes). The table: sv_thin (T = REDUCE_PER_CELL, for the reduction and
-- forward checking) or sv_thin_r (a thinned round's T).
CREATE OR REPLACE TEMP TABLE {thin} AS
SELECT * FROM sv_lab
QUALIFY row_number() OVER (PARTITION BY pidx, hg1, hg2, hd, ht1, ht2, ht3 ORDER BY q DESC, lid) <= $per_cell
ORDER BY lid;
