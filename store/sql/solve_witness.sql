-- Witnesses: the best solution found per taking-part pivot grasp (last step, $k = 1).
INSERT INTO sv_wit BY NAME SELECT pg, unnest(top, recursive := true) FROM sv_agg;
