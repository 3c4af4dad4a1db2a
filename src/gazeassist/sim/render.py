"""Pictures of the simulated world: the user's world-camera view (with its lens distortion) and a top view.

For reports and for checking by eye that keypoints land on what they name. MuJoCo renders
a pinhole image; :func:`render_head_view` then warps it through the world camera's
distortion (the same :class:`~gazeassist.base.camera.CameraModel` the keypoints are
projected with), so drawn keypoints and rendered geometry agree pixel for pixel.

Offscreen rendering needs an OpenGL backend: ``MUJOCO_GL`` when set, otherwise EGL, then
OSMesa, then GLFW, so a headless machine with Mesa renders without any setting. When no backend works,
:class:`GazeassistError` says so instead of a stack of GL errors.
"""

from __future__ import annotations

import cv2
import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.sim.world import EatingWorld

_DISTORT_MAPS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _model_for(world: EatingWorld, width: int, height: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
    # The offscreen framebuffer must be at least the image size.
    xml = world.mjcf.replace(
        '<mujoco model="mico_eating">',
        f'<mujoco model="mico_eating"><visual><global offwidth="{width}" offheight="{height}"/></visual>',
    )
    model = mujoco.MjModel.from_xml_string(xml)
    return model, mujoco.MjData(model)


def _gl_contexts():
    """GL context classes to try, in order.

    ``MUJOCO_GL`` when set; otherwise EGL, OSMesa, then MuJoCo's default (GLFW, which
    needs a display). Headless backends go first because a failed GLFW attempt leaves
    MuJoCo's GL loader unusable for the others in the same process.
    """
    import os

    out = []
    configured = os.environ.get("MUJOCO_GL", "").strip().lower()
    names = [configured] if configured else ["egl", "osmesa", "glfw"]
    for name in names:
        try:
            out.append(__import__(f"mujoco.{name}", fromlist=["GLContext"]).GLContext)
        except Exception:  # noqa: BLE001 - any failure just means "not this backend"
            pass
    return out


def _render(model: mujoco.MjModel, data: mujoco.MjData, camera: mujoco.MjvCamera, width: int, height: int) -> np.ndarray:
    """One RGB frame (height, width, 3) from ``camera``."""
    errors = []
    for ctx_cls in _gl_contexts():
        ctx = None
        try:
            ctx = ctx_cls(width, height)
            ctx.make_current()
            con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
            try:
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, con)
                scene = mujoco.MjvScene(model, maxgeom=2000)
                mujoco.mjv_updateScene(
                    model, data, mujoco.MjvOption(), mujoco.MjvPerturb(), camera, mujoco.mjtCatBit.mjCAT_ALL.value, scene
                )
                rect = mujoco.MjrRect(0, 0, width, height)
                mujoco.mjr_render(rect, scene, con)
                rgb = np.zeros((height, width, 3), dtype=np.uint8)
                mujoco.mjr_readPixels(rgb, None, rect, con)
            finally:
                con.free()
            return np.ascontiguousarray(rgb[::-1])  # OpenGL rows run bottom-up
        except Exception as exc:  # noqa: BLE001 - try the next backend
            errors.append(f"{getattr(ctx_cls, '__module__', ctx_cls)}: {type(exc).__name__}: {exc}")
        finally:
            if ctx is not None:
                try:
                    ctx.free()
                except Exception:  # noqa: BLE001
                    pass
    raise GazeassistError(
        "offscreen rendering is not available (" + ("; ".join(errors) or "no OpenGL backend") + "); "
        "install EGL or OSMesa, or set MUJOCO_GL"
    )


def _sync(world: EatingWorld, model: mujoco.MjModel, data: mujoco.MjData) -> None:
    data.qpos[:] = world.data.qpos
    data.mocap_pos[:] = world.data.mocap_pos
    mujoco.mj_forward(model, data)


def _distortion_maps(world: EatingWorld) -> tuple[np.ndarray, np.ndarray]:
    """For every pixel of the distorted image, where to sample the pinhole render."""
    cam = world.camera
    key = id(cam)
    if key not in _DISTORT_MAPS:
        u, v = np.meshgrid(np.arange(cam.width, dtype=np.float64), np.arange(cam.height, dtype=np.float64))
        rays = cam.pixels_to_rays(np.column_stack([u.ravel(), v.ravel()]))
        x = cam.fx * rays[:, 0] / rays[:, 2] + cam.K[0, 2]
        y = cam.fy * rays[:, 1] / rays[:, 2] + cam.K[1, 2]
        _DISTORT_MAPS.clear()
        _DISTORT_MAPS[key] = (x.reshape(u.shape).astype(np.float32), y.reshape(u.shape).astype(np.float32))
    return _DISTORT_MAPS[key]


def render_head_view(world: EatingWorld, t_s: float | None = None, *, keypoints: bool = True) -> np.ndarray:
    """The world camera's image at ``t_s`` (default: now), RGB uint8 (height, width, 3).

    The camera follows the head sway; lens distortion is applied. With ``keypoints``,
    visible keypoints are drawn as green circles and hidden ones as red, with their names.
    """
    t = world.time_s if t_s is None else float(t_s)
    cam = world.camera
    model, data = _model_for(world, cam.width, cam.height)
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "head")
    c, R = world.head_camera.pose_matrix(t)
    # MuJoCo's camera frame: x right, y up, looking along -z.
    x, y, z, w = Rotation.from_matrix(np.column_stack([R[:, 0], -R[:, 1], -R[:, 2]])).as_quat()
    model.cam_pos[cid] = c
    model.cam_quat[cid] = [w, x, y, z]
    # The pinhole render must have the camera's focal length: MuJoCo takes fovy.
    model.cam_fovy[cid] = np.rad2deg(2 * np.arctan(cam.height / 2 / cam.fy))
    _sync(world, model, data)
    view = mujoco.MjvCamera()
    view.type = mujoco.mjtCamera.mjCAMERA_FIXED.value
    view.fixedcamid = cid
    img = _render(model, data, view, cam.width, cam.height)
    mx, my = _distortion_maps(world)
    img = cv2.remap(img, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
    if keypoints:
        for name, (xy, visible) in world.keypoints_image(t).items():
            if not np.all(np.isfinite(xy)):
                continue
            p = (int(round(xy[0])), int(round(xy[1])))
            colour = (0, 220, 0) if visible else (230, 40, 40)
            cv2.circle(img, p, 7, colour, 2, lineType=cv2.LINE_AA)
            cv2.putText(img, name, (p[0] + 9, p[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 120), 1, cv2.LINE_AA)
    return img


def render_top_view(world: EatingWorld, *, width: int = 640, height: int = 640, span_m: float = 1.2) -> np.ndarray:
    """Orthographic-looking top view (a narrow camera far above the table), RGB uint8."""
    model, data = _model_for(world, width, height)
    _sync(world, model, data)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE.value
    cam.lookat[:] = [world.scenario.table_center_xy_m[0], world.scenario.table_center_xy_m[1], 0.0]
    cam.elevation = -90.0
    cam.azimuth = 90.0
    cam.distance = span_m / 2 / np.tan(np.deg2rad(model.vis.global_.fovy) / 2)
    return _render(model, data, cam, width, height)
