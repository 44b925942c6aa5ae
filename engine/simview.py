"""Pictures of a simulated grasp: MuJoCo's offscreen renderer where the machine has OpenGL, else
the exporter's software renderer (engine.render) with the simulated poses.

``offscreen`` renders the model's visual meshes (geom group 2: the exported finger, palm and part
meshes; the convex collision pieces, group 3, are hidden) at a given state with MuJoCo's own
OpenGL renderer on a headless context: the backend named by MUJOCO_GL (egl, osmesa), else EGL
then OSMesa. It returns None, with the reason, when no context can be made (no GPU, no EGL or
OSMesa library, PyOpenGL missing); ``posed_meshes`` then gives the meshes at the simulated
state for engine.render. The camera matches engine.render's (azimuth -55 deg, elevation 22 deg,
gripper frame, +z up). Pure computation (an OpenGL context is not a file).
"""
from __future__ import annotations

import importlib
import os

import numpy as np

from gripdesign.engine.simmodel import FINGER_RGB, PALM_RGB, PART_RGB, SimPart, SimScene

BACKENDS = ("egl", "osmesa")
OFF = ("disable", "disabled", "off", "false", "0")
# what a missing or broken OpenGL backend raises while its context is made (PyOpenGL raises
# AttributeError when its platform library is absent)
_GL_ERRORS = (ImportError, OSError, RuntimeError, AttributeError, ValueError)


def backends() -> tuple[str, ...]:
    """The OpenGL backends to try, in order: MUJOCO_GL's if set (none when it disables GL)."""
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen in OFF:
        return ()
    if chosen in BACKENDS:
        return (chosen,)
    return BACKENDS


def _context(width: int, height: int) -> tuple[object | None, str]:
    """(an OpenGL context made current, its backend) or (None, why none could be made)."""
    why = []
    for name in backends():
        try:
            ctx = importlib.import_module(f"mujoco.{name}").GLContext(width, height)
            ctx.make_current()
            return ctx, name
        except _GL_ERRORS as exc:
            why.append(f"{name}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}")
    return None, "; ".join(why) or "OpenGL disabled by MUJOCO_GL"


def _camera(mujoco, model, data):
    """A free camera on the scene's visual geoms, from azimuth -55, elevation 22 (engine.render)."""
    cam = mujoco.MjvCamera()
    vis = model.geom_group == 2
    centres = data.geom_xpos[vis]
    radius = model.geom_rbound[vis]
    lo, hi = (centres - radius[:, None]).min(axis=0), (centres + radius[:, None]).max(axis=0)
    cam.lookat[:] = 0.5 * (lo + hi)
    cam.distance = 0.8 * float(np.linalg.norm(hi - lo)) / 2 / np.tan(np.radians(model.vis.global_.fovy / 2))
    cam.azimuth, cam.elevation = -55.0 + 180.0, -22.0
    return cam


def offscreen(model, qpos: np.ndarray, size=(800, 600)) -> tuple[np.ndarray | None, str]:
    """(pixels (H,W,3) uint8 or None, the backend used or why none): the model at state qpos."""
    import mujoco

    width, height = size
    ctx, how = _context(width, height)
    if ctx is None:
        return None, how
    try:
        data = mujoco.MjData(model)
        data.qpos[:] = qpos
        mujoco.mj_forward(model, data)
        opt = mujoco.MjvOption()
        opt.geomgroup[:] = 0
        opt.geomgroup[2] = 1
        scene = mujoco.MjvScene(model, maxgeom=2000)
        mujoco.mjv_updateScene(model, data, opt, None, _camera(mujoco, model, data),
                               mujoco.mjtCatBit.mjCAT_ALL, scene)
        con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, con)
        rect = mujoco.MjrRect(0, 0, width, height)
        mujoco.mjr_render(rect, scene, con)
        rgb = np.zeros((height, width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, rect, con)
        con.free()
        return np.flipud(rgb).copy(), f"renderer: MuJoCo, {how}"
    finally:
        ctx.free()


def posed_meshes(scene: SimScene, part: SimPart, part_pose: np.ndarray, q_mm: np.ndarray) -> list:
    """[(vertices (nv,3) mm, faces, rgb 0..255)] of the fixed bodies, the fingers at travel q_mm
    (3,) and the part at part_pose (4,4, gripper mm), for engine.render."""
    rgb = lambda c: tuple(int(round(255 * x)) for x in c)  # noqa: E731
    out = [(np.asarray(v), np.asarray(f), rgb(PALM_RGB)) for v, f in scene.fixed_meshes]
    for k, finger in enumerate(scene.fingers):
        out.append((np.asarray(finger.vertices) + q_mm[k] * np.asarray(finger.axis), finger.faces, rgb(FINGER_RGB[k])))
    pose = np.asarray(part_pose, dtype=np.float64)
    out.append((np.asarray(part.vertices) @ pose[:3, :3].T + pose[:3, 3], part.faces, rgb(PART_RGB)))
    return out
