-- Macros of the common-design search (store/solve.py). Every expression here is
-- the SQL twin of gripdesign.engine.match.hull_add / wrap, operation for operation.
-- tp = 2 pi; a theta hull is an arc from a to b (counter-clockwise), length wrap(b - a);
-- sv_arc_a / sv_arc_b: its ends once grown by x the shorter way round.
CREATE OR REPLACE TEMP MACRO sv_wrap(v, tp) AS CASE WHEN v < 0 THEN v + tp ELSE v END;
CREATE OR REPLACE TEMP MACRO sv_arc_a(a, b, x, tp) AS
    CASE WHEN sv_wrap(x - a, tp) <= sv_wrap(b - a, tp) OR sv_wrap(x - a, tp) <= sv_wrap(b - x, tp) THEN a ELSE x END;
CREATE OR REPLACE TEMP MACRO sv_arc_b(a, b, x, tp) AS
    CASE WHEN sv_wrap(x - a, tp) <= sv_wrap(b - a, tp) THEN b
         WHEN sv_wrap(x - a, tp) <= sv_wrap(b - x, tp) THEN x ELSE b END;
-- home cell of a circular value (nt cells of width wt over (-pi, pi]); one cell when nt < 3
CREATE OR REPLACE TEMP MACRO sv_tcell(t, pi, wt, nt) AS
    CASE WHEN nt >= 3 THEN ((floor((t + pi) / wt)::BIGINT % nt) + nt) % nt ELSE 0 END;
-- circular cells meeting the arc from b - two to a + two (length 2 two - wrap(b - a)),
-- as an unwrapped first and last cell (reduce each with sv_tkey), widened by dl cells so
-- rounding never drops one; the single cell 0 when theta is not gridded (nt < 3)
CREATE OR REPLACE TEMP MACRO sv_tfirst(a, b, two, pi, wt, nt, dl) AS
    CASE WHEN nt >= 3 THEN floor((b - two + pi) / wt - dl)::BIGINT ELSE 0 END;
CREATE OR REPLACE TEMP MACRO sv_tlast(a, b, two, pi, tp, wt, nt, dl) AS
    CASE WHEN nt >= 3 THEN floor((b - two + pi) / wt + (2 * two - sv_wrap(b - a, tp)) / wt + dl)::BIGINT ELSE 0 END;
CREATE OR REPLACE TEMP MACRO sv_tkey(c, nt) AS CASE WHEN nt >= 3 THEN ((c % nt) + nt) % nt ELSE 0 END;
