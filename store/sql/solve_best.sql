-- A part's best stored grasps (canonical labeling), for designs of a single part.
SELECT grasp_id, perm, c1, c2, c3, quality, gamma1, gamma2, d, phi1, phi2, phi3, theta1, theta2, theta3
FROM labelings
WHERE part_id = $part_id AND perm = 0
ORDER BY quality DESC, grasp_id
LIMIT $n;
