-- Witnesses: the best solution found per taking-part pivot grasp (last step, $k = 1).
INSERT INTO sv_wit BY NAME SELECT * FROM sv_next;
DROP TABLE sv_next;
