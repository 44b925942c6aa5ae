"""Gripper pose relative to a design's contact triangle, and the jaw-to-contact assignment.

A design gives, for each of its m parts, three verified fingertip points and
their outward unit normals in the part's own frame (finger k takes contact k,
docs/internals.md "DesignRecord"). This module places every part in one
gripper frame (docs/design.md §1, "Units and frames": origin at the mounting face
centre, +z from the gripper toward the part) so that

1. the m contact triangles coincide as well as rigid motions allow
   (generalised Procrustes: each part is moved by the least-squares rigid fit
   of its triangle onto the mean triangle; Kabsch, "A solution for the best
   rotation to relate two sets of vectors", Acta Cryst. A32, 1976);
2. each finger's closing direction d_k (a unit vector normal to the gripper
   axis) lies as deep as possible inside contact k's friction cone on every
   part: with u_Pk = -n_Pk the inward normal and alpha = atan(mu) the cone's
   half-angle, the pose maximises the worst margin
   ``min_P,k  alpha - angle(d_k, u_Pk)`` (docs/design.md §8, "The gripper model").

For a centric gripper the three closing directions are the jaws' radial
directions, 120 deg apart, so the unknowns are the gripper axis (2 DOF), its
spin about the axis (1 DOF) and which jaw takes which contact (6
permutations). For a palm with free directions each finger's direction is
chosen on its own in the plane normal to the axis (each finger has its own
slide), and the axis passes through the centroid of the mean fingertip
triangle. The search is a deterministic grid followed by a Nelder-Mead polish
of the best seeds (for free directions over the axis alone, each finger's
azimuth being exact for each axis: the maximum of a lower envelope of
sinusoids; the grid, its objectives and the polish are engine.axisgrid). ``grasp_candidates`` lists, besides that optimum, the other
grid axes that keep every direction inside its cone, so that the exporter can
pick the approach direction where the open fingers clear every part.

``seat_parts`` then closes the fingers onto each part: one common jaw travel per
part for a centric gripper, one stroke per finger and part for independent
fingers (the stroke takes up the normal gap between the parts' contacts).

Arrays are float64, mm and rad. "triangle frame": the common frame of the
aligned triangles (mean triangle centroid at the origin, its plane normal +z,
its first edge along +x).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from gripdesign.engine.axisgrid import axis_basis, axis_vectors, free_grid, free_side_grid, solve_side
from gripdesign.engine.vectors import cross

TILT_COST = 0.1  # rad of closing margin a candidate axis gives up per rad of tilt (candidate ranking)


@dataclass(frozen=True)
class GripperPose:
    """Where the gripper holds every part of a design.

    transforms: (m,4,4) part frame mm -> gripper frame mm (column vectors, row-major).
    points, normals: (m,3,3) contact k of part P in the gripper frame (mm; outward unit).
    nominal, nominal_normals: (3,3) the fingertips: mean posed contact per finger and the
        unit mean outward normal (gripper frame).
    directions: (3,3) unit closing direction of finger k (gripper frame, z = 0).
    jaw_of_finger: (3,) i8 the jaw (0..2, counter-clockwise from the template's phase)
        that carries finger k; for free directions finger k is "jaw" k.
    angles: (m,3) rad, angle between d_k and part P's inward normal at contact k.
    alpha: atan(mu), rad. margin: alpha - angles.max(), rad (> 0: inside every cone).
    fit_rms: (m,) mm, rms distance of part P's posed contacts to the nominal fingertips.
    side: +1 or -1, the side of the mean triangle the gripper approaches from.
    tilt, azimuth: rad, the gripper axis' tilt from side * (the mean triangle's normal)
        and its azimuth in the triangle frame.
    """

    transforms: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    nominal: np.ndarray
    nominal_normals: np.ndarray
    directions: np.ndarray
    jaw_of_finger: np.ndarray
    angles: np.ndarray
    alpha: float
    margin: float
    fit_rms: np.ndarray
    side: int
    tilt: float = 0.0
    azimuth: float = 0.0


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Proper rigid (R (3,3), t (3,)) minimising sum |R src_i + t - dst_i|^2 (Kabsch 1976).

    src, dst: (n,3) corresponding points, n >= 3.
    """
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    h = (src - cs).T @ (dst - cd)
    u, _, vt = np.linalg.svd(h)
    sign = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    rot = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    return rot, cd - rot @ cs


def triangle_frame(points: np.ndarray) -> np.ndarray:
    """Triangle (3,3) re-expressed in its own frame: centroid 0, p1->p2 along +x, normal +z."""
    c = points.mean(axis=0)
    x = points[1] - points[0]
    x = x / np.linalg.norm(x)
    z = cross(points[1] - points[0], points[2] - points[0])
    z = z / np.linalg.norm(z)
    frame = np.stack([x, cross(z, x), z])
    return (points - c) @ frame.T


def align_triangles(points: np.ndarray, iterations: int = 50) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Generalised Procrustes alignment of m triangles (Gower 1975).

    points: (m,3,3) contacts per part, part frames, mm. Returns (rot (m,3,3), trans (m,3),
    mean (3,3)): rot[P] @ p + trans[P] maps part P's frame to the triangle frame, and
    mean is the mean aligned triangle (its own triangle frame).
    """
    ref = triangle_frame(points[0])
    for _ in range(iterations):
        fits = [kabsch(p, ref) for p in points]
        aligned = np.stack([p @ r.T + t for p, (r, t) in zip(points, fits)])
        new = triangle_frame(aligned.mean(axis=0))
        done = np.abs(new - ref).max() < 1e-12
        ref = new
        if done:
            break
    fits = [kabsch(p, ref) for p in points]
    return np.stack([r for r, _ in fits]), np.stack([t for _, t in fits]), ref


def _rotation(side: int, x: np.ndarray, free: bool) -> np.ndarray:
    """Rotation (3,3) triangle frame -> gripper frame: rows are the gripper x, y, z axes.

    The gripper x axis is the spin x[2] from axis_basis' a (centric); spin 0 for free."""
    axis = axis_vectors(side, np.array([x[0]]), np.array([x[1]]))
    a, b = axis_basis(axis)
    spin = 0.0 if free else x[2]
    g1 = np.cos(spin) * a[0] + np.sin(spin) * b[0]
    return np.stack([g1, cross(axis[0], g1), axis[0]])


def _depth(side_axis: np.ndarray, aligned_pts: np.ndarray, aligned_verts: list) -> float:
    """How far (mm) the parts reach from their contacts toward the gripper along the axis."""
    return max(float((p @ side_axis).mean() - (v @ side_axis).min()) for p, v in zip(aligned_pts, aligned_verts))


def _centre(points: np.ndarray, azimuths: np.ndarray) -> np.ndarray:
    """In-plane gripper axis position (2,) minimising the fingertips' tangential offsets
    from their jaws' radial lines: least squares of (q_k - c) . t_k = 0, t_k = (-sin, cos)."""
    t = np.stack([-np.sin(azimuths), np.cos(azimuths)], axis=1)
    rhs = np.einsum("kc,kc->k", points[:, :2], t)
    return np.linalg.lstsq(t, rhs, rcond=None)[0]


def _prepare(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray]):
    """Procrustes-aligned (rot, trans, triangle-frame points, inward normals, vertices)."""
    rot, trans, _ = align_triangles(points)
    tri_pts = np.einsum("pij,pkj->pki", rot, points) + trans[:, None, :]
    inward = -np.einsum("pij,pkj->pki", rot, normals)
    tri_verts = [v @ r.T + t for v, r, t in zip(vertices, rot, trans)]
    return rot, trans, tri_pts, inward, tri_verts


def grasp_pose(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
               jaw_phase: float, free_directions: bool, min_part_z: float, min_contact_z: float) -> GripperPose:
    """The gripper pose and jaw assignment for one design (module docstring).

    points, normals: (m,3,3) per part the fingertip contacts and outward unit normals, part
    frames (mm). vertices: m arrays (nv,3) of each part's mesh vertices, part frame (mm).
    mu: friction coefficient; jaw_phase: azimuth rad of jaw 0's opening direction from the
    gripper +x; free_directions: each finger's direction chosen on its own (palm).
    min_part_z, min_contact_z: lowest gripper-frame z (mm) any part vertex / contact may take.
    Side: both approach sides are solved; the one where the parts reach less toward the
    gripper wins unless its margin is poorer than min(best margin, alpha/4).
    """
    return grasp_candidates(points, normals, vertices, mu, jaw_phase, free_directions, min_part_z,
                            min_contact_z, grid=False)[0]


def grasp_candidates(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
                     jaw_phase: float, free_directions: bool, min_part_z: float, min_contact_z: float,
                     grid: bool = True) -> list[GripperPose]:
    """Candidate gripper poses for one design (arguments as grasp_pose), best first:
    ``pose_search(...).poses(min_part_z, min_contact_z)``."""
    search = pose_search(points, normals, vertices, mu, jaw_phase, free_directions, grid=grid)
    return search.poses(min_part_z, min_contact_z)


@dataclass(frozen=True)
class PoseSearch:
    """The part of a design's pose search that no template size changes (pose_search).

    rot, trans: (m,3,3), (m,3) each part frame -> the triangle frame; normals: (m,3,3) the
    outward normals, part frames; tri_pts: (m,3,3) the aligned contacts; tri_verts: the
    aligned mesh vertices; rows: ((side, x, perm, margin rad), ...) the candidates, best
    first (x as _objective's, perm the jaw permutation or None for free directions).
    """

    rot: np.ndarray
    trans: np.ndarray
    normals: np.ndarray
    tri_pts: np.ndarray
    tri_verts: list
    alpha: float
    phase: float
    free: bool
    rows: tuple

    @property
    def best_margin(self) -> float:
        """rad: the largest closing margin of any candidate (< 0: no pose closes in every cone)."""
        return max(r[3] for r in self.rows)

    def poses(self, min_part_z: float, min_contact_z: float, limit: int | None = None) -> list[GripperPose]:
        """The candidate GripperPoses (at most limit), placed so that no part vertex lies below
        min_part_z and no contact below min_contact_z (gripper frame, mm)."""
        return [self.pose(i, min_part_z, min_contact_z) for i in range(len(self.rows[:limit]))]

    def pose(self, i: int, min_part_z: float, min_contact_z: float) -> GripperPose:
        """The i-th candidate of poses(...) alone (a caller that stops at the first pose that
        passes assembles no other)."""
        side, x, perm, _ = self.rows[i]
        return _assemble(side, x, perm, self.rot, self.trans, self.normals, self.tri_pts, self.tri_verts, self.alpha,
                         self.phase, self.free, min_part_z, min_contact_z)


def pose_search(points: np.ndarray, normals: np.ndarray, vertices: list[np.ndarray], mu: float,
                jaw_phase: float, free_directions: bool, grid: bool = True) -> PoseSearch:
    """The candidate poses of one design (arguments as grasp_pose), best first.

    Without grid (and always for 120-deg jaws): the polished optimum of each approach side,
    the one grasp_pose picks first. With grid and free directions: those two and every
    axis of the search grid whose closing directions fit inside every friction cone (each
    finger's direction polished for that axis), ranked by margin - TILT_COST * tilt (a
    designer takes an axis near the contact triangle's normal, giving shorter, simpler
    fingers, unless tilting buys real margin); ties keep the order above. The exporter
    tries them in turn until the finger checks pass (the approach direction is where the
    open fingers clear every part). Margins are computed in the triangle frame (angles are
    rotation invariant), so only the poses tried are ever assembled.
    """
    alpha = math.atan(mu)
    rot, trans, tri_pts, inward, tri_verts = _prepare(points, normals, vertices)
    sols = {}
    grids = {side: free_side_grid(side, inward) for side in (1, -1)} if free_directions else {}
    for side in (1, -1):
        f, x, perm = solve_side(side, inward, jaw_phase, free_directions, grid=grids.get(side))
        axis = axis_vectors(side, np.array([x[0]]), np.array([x[1]]))[0]
        sols[side] = (alpha - f, _depth(axis, tri_pts, tri_verts), x, perm)
    best_margin = max(s[0] for s in sols.values())
    good = [s for s in (1, -1) if sols[s][0] >= min(best_margin, alpha / 4.0) - 1e-12]
    first = min(good, key=lambda s: (sols[s][1], -sols[s][0]))
    rows = [(s, sols[s][2], sols[s][3], sols[s][0]) for s in (first, -first)]
    if grid and free_directions:
        rows += free_grid(inward, alpha, grids)
        rows = _rank(rows)
    return PoseSearch(rot=rot, trans=trans, normals=normals, tri_pts=tri_pts, tri_verts=tri_verts, alpha=alpha,
                      phase=jaw_phase, free=free_directions, rows=tuple(rows))


def _rank(rows: list) -> list:
    """The candidate rows [(side, x, perm, margin rad)] by descending margin - TILT_COST * tilt
    (x[0]), rounded to 1e-9 (numpy's rounding), ties in the given order (a stable sort)."""
    margin = np.array([r[3] for r in rows], dtype=np.float64)
    tilt = np.array([r[1][0] for r in rows], dtype=np.float64)
    order = np.argsort(-np.round(margin - TILT_COST * tilt, 9), kind="stable")
    return [rows[i] for i in order.tolist()]


def _assemble(side, x, perm, rot, trans, normals, tri_pts, tri_verts, alpha, phase, free, min_part_z, min_contact_z):
    """Build the GripperPose for the chosen side and parameters (see pose_search).

    Centric: the gripper axis passes where the jaws' radial lines best meet the fingertips
    (_centre). Free directions (a palm, each finger on its own slide): the axis passes
    through the centroid of the mean fingertip triangle (the fingers' closing lines need
    not meet)."""
    rg = _rotation(side, x, free)
    g_pts = tri_pts @ rg.T
    if free:
        axis = rg[2]
        a, b = axis_basis(axis[None, :])
        close = np.cos(x[2:5])[:, None] * a + np.sin(x[2:5])[:, None] * b  # triangle frame
        close_g = close @ rg.T
        opening = np.arctan2(-close_g[:, 1], -close_g[:, 0])
        jaws = np.arange(3, dtype=np.int64)
    else:
        jaws = np.asarray(perm, dtype=np.int64)
        opening = phase + 2.0 * np.pi * jaws / 3.0
    directions = -np.stack([np.cos(opening), np.sin(opening), np.zeros(3)], axis=1)
    centre = g_pts.mean(axis=(0, 1))[:2] if free else _centre(g_pts.mean(axis=0), opening)
    min_vz = min(float((v @ rg[2]).min()) for v in tri_verts)
    dz = max(min_part_z - min_vz, min_contact_z - float(g_pts[..., 2].min()))
    shift = np.array([-centre[0], -centre[1], dz])
    m = rot.shape[0]
    transforms = np.tile(np.eye(4), (m, 1, 1))
    transforms[:, :3, :3] = np.einsum("ij,pjk->pik", rg, rot)
    transforms[:, :3, 3] = trans @ rg.T + shift
    points = g_pts + shift
    outward = np.einsum("pij,pkj->pki", transforms[:, :3, :3], normals)
    inward = -outward
    angles = np.arccos(np.clip(np.einsum("pkc,kc->pk", inward, directions), -1.0, 1.0))
    nominal = points.mean(axis=0)
    mean_n = outward.mean(axis=0)
    return GripperPose(
        transforms=transforms, points=points, normals=outward, nominal=nominal,
        nominal_normals=mean_n / np.linalg.norm(mean_n, axis=1, keepdims=True),
        directions=directions, jaw_of_finger=jaws, angles=angles, alpha=alpha,
        margin=float(alpha - angles.max()),
        fit_rms=np.sqrt(((points - nominal) ** 2).sum(axis=2).mean(axis=1)), side=int(side),
        tilt=float(x[0]), azimuth=float(x[1]),
    )


def seat_parts(pose: GripperPose, centres: np.ndarray, normals: np.ndarray,
               synchronized: bool) -> tuple[GripperPose, np.ndarray, np.ndarray]:
    """Close the fingers onto every part: each part's closed pose and each finger's stroke.

    centres, normals: (3,3) nominal pad front-face centres c_k and the outward normals m_k
    they face (gripper frame, mm); d_k = pose.directions[k] the closing directions, r_k =
    -d_k. Part P's contact k sits o_Pk = (p_Pk - c_k) . m_k beyond pad k's face plane.

    Centric gripper (synchronized: one travel delta_P for all jaws): shifting the part by s
    in the gripper's xy plane and closing every jaw by delta along d_k gives
    o + s . m_k + delta (r_k . m_k); the 3x3 system o' = 0 is solved exactly (least squares
    if singular) and every finger's stroke is delta_P.

    Independent fingers (a palm, each finger on its own slide): the part stays where the
    pose put it and finger k closes by s_Pk along d_k until its pad's face plane reaches the
    contact: (p_Pk - c_k - s_Pk d_k) . m_k = 0, s_Pk = o_Pk / (d_k . m_k). The nominal pads
    are then moved to the least-closed part (c_k + min_P s_Pk d_k) so every stroke is >= 0.

    Returns (the pose with shifted transforms/points, strokes (m,3) mm past the nominal pad
    along d_k, the nominal pad centres (3,3)).
    """
    openings = -pose.directions
    offsets = np.einsum("pkc,kc->pk", pose.points - centres[None], normals)
    if not synchronized:
        dm = np.einsum("kc,kc->k", pose.directions, normals)
        strokes = offsets / dm[None, :]
        low = strokes.min(axis=0)
        return pose, strokes - low[None, :], centres + low[:, None] * pose.directions
    a = np.column_stack([normals[:, 0], normals[:, 1], np.einsum("kc,kc->k", openings, normals)])
    sol = np.stack([np.linalg.lstsq(a, -o, rcond=1e-9)[0] for o in offsets])
    shift = np.zeros((sol.shape[0], 3))
    shift[:, :2] = sol[:, :2]
    transforms = pose.transforms.copy()
    transforms[:, :3, 3] += shift
    points = pose.points + shift[:, None, :]
    strokes = np.repeat(sol[:, 2:3], 3, axis=1)
    return dataclasses.replace(pose, transforms=transforms, points=points), strokes, centres.copy()
