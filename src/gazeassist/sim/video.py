"""The simulated world camera as a video, with an AprilTag grid on the table (validates scene/).

The tags are textures cut at run time from the official tag36h11 sheet
(``../shared/data/pupil/apriltags_tag36h11_0-23.png``, LGPL: read in place, never
copied into the project): each detected tag is warped into a canonical tile (the marker
as ``cv2.aruco.generateImageMarker`` draws it, with one module of white quiet zone) and
laid flat on the table as a textured MuJoCo plane. The layout the tiles were placed with
is written as ``tags.toml``; the scene's fixed objects (morsels, obstacle) as
``scene.toml``; the frames as ``world.mp4`` with ``world_timestamps.csv``; the true camera
pose per frame as ``camera_truth.csv`` and noise-free keypoints as ``keypoints_truth.csv``
(with the world's arm-occlusion visibility and a purely geometric one).

The arm is posed from the trial's robot log (joint angles interpolated to each frame),
the head from the world's sway (a pure function of the seed and time), so a saved trial
folder renders without re-running the trial. One GL context and one MuJoCo model serve
all frames.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import cv2
import mujoco
import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.io.canonical import read_keypoints, read_robot
from gazeassist.base.data_dir import shared_data_dir
from gazeassist.scene.detect import TagDetector
from gazeassist.scene.layout import TagLayout, write_scene_objects, write_tag_layout
from gazeassist.scene.project import RobotKeypoints
from gazeassist.sim.render import _distortion_maps, _gl_contexts
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import EatingWorld

#: Modules across a 36h11 tile: 8 (black border + 6x6 data) + one white module each side.
_TILE_MODULES = 10
_TILE_MODULE_PX = 32


def tag_sheet_path(path: str | Path | None = None) -> Path:
    """The official tag sheet: ``path`` or the shared data folder's ``pupil/apriltags_tag36h11_0-23.png``."""
    p = Path(path) if path is not None else shared_data_dir() / "pupil" / "apriltags_tag36h11_0-23.png"
    if not p.exists():
        raise GazeassistError("AprilTag sheet not found (pass --tag-sheet or set GAZEASSIST_DATA)", file=p)
    return p


def tag_tiles_from_sheet(path: str | Path | None = None) -> dict[int, np.ndarray]:
    """Canonical tiles ``{id: (320, 320) uint8}`` of every tag on the sheet.

    Each tile shows the marker as OpenCV generates it (corner 0 top-left) with one module
    of white around the black border, whatever the sheet's own orientation of the tag.
    """
    p = tag_sheet_path(path)
    img = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise GazeassistError("cannot read the tag sheet image", file=p)
    det = TagDetector("tag36h11", refine="none").detect(img)
    if len(det) == 0:
        raise GazeassistError("no tag36h11 tag found on the sheet", file=p)
    m = _TILE_MODULE_PX
    size = _TILE_MODULES * m
    dst = np.float32([[m, m], [size - m, m], [size - m, size - m], [m, size - m]])
    tiles = {}
    for tag_id, corners in zip(det.ids, det.corners_px):
        # The detector's corners are pixel centres of the border's outermost pixels; the
        # square's outer edge lies half a pixel further out.
        centre = corners.mean(axis=0)
        outer = centre + (corners - centre) * (1 + 1.0 / max(np.linalg.norm(corners[0] - corners[2]) / np.sqrt(2), 1.0))
        H = cv2.getPerspectiveTransform(np.float32(outer), dst)
        tiles[int(tag_id)] = cv2.warpPerspective(img, H, (size, size), flags=cv2.INTER_AREA, borderValue=255)
    return tiles


def default_tag_layout(world: EatingWorld, ids, *, edge_m: float = 0.05, spacing_m: float = 0.075, margin_px: float = 30.0) -> TagLayout:
    """Tags flat on the table around the plate, where the nominal world camera sees them.

    Grid spots ``spacing_m`` apart on the table top, keeping those whose tile lies inside
    the nominal image (``margin_px`` from the border), off the plate, the arm's base and the
    obstacle; the ones nearest the camera's look-at point win. Tag frames: x along base
    x, y along base y, z up (identity rotation).
    """
    sc = world.scenario
    head = world.head_camera
    R_nom = head.nominal_rotation.as_matrix()
    c_nom = head.position_m
    half_tile = edge_m * _TILE_MODULES / 8 / 2
    cx, cy = sc.table_center_xy_m
    tx, ty = sc.table_size_m[:2]
    xs = np.arange(cx - tx / 2 + half_tile, cx + tx / 2 - half_tile, spacing_m)
    ys = np.arange(cy - ty / 2 + half_tile, cy + ty / 2 - half_tile, spacing_m)
    plate = np.asarray(sc.plate_center_m, dtype=np.float64)[:2]
    plate_r = float(sc.plate_radius_m)
    cam = world.camera
    spots = []
    for x in xs:
        for y in ys:
            corners = np.array([[x + sx * half_tile, y + sy * half_tile, 0.0] for sx in (-1, 1) for sy in (-1, 1)])
            if np.hypot(x - plate[0], y - plate[1]) < plate_r + half_tile * 1.5:
                continue
            if np.hypot(x, y) < 0.12:  # the arm's base
                continue
            if sc.obstacle_center_m is not None:
                oc = np.asarray(sc.obstacle_center_m)
                osz = np.asarray(sc.obstacle_size_m)
                if abs(x - oc[0]) < osz[0] / 2 + half_tile and abs(y - oc[1]) < osz[1] / 2 + half_tile:
                    continue
            p_cam = (corners - c_nom) @ R_nom
            if np.any(p_cam[:, 2] <= 0.05):
                continue
            xy = cam.rays_to_pixels(p_cam, strict=True)
            if not np.all(np.isfinite(xy)):
                continue
            if np.any(xy < margin_px) or np.any(xy[:, 0] > cam.width - margin_px) or np.any(xy[:, 1] > cam.height - margin_px):
                continue
            spots.append((x, y))
    ids = list(ids)
    if not spots:
        raise GazeassistError("no place on the table where the world camera sees a tag")
    look = np.asarray(head.look_at_m)[:2]
    spots.sort(key=lambda s: np.hypot(s[0] - look[0], s[1] - look[1]))
    spots = spots[: len(ids)]
    return TagLayout(
        family="tag36h11", edge_m=float(edge_m), ids=np.array(ids[: len(spots)]),
        positions_m=np.array([[x, y, 0.0] for x, y in spots]), rotations_xyzw=np.tile([0.0, 0.0, 0.0, 1.0], (len(spots), 1)),
    )


#: Height of the tag planes above the table top, m (clear of depth-buffer fighting).
TAG_LIFT_M = 0.0005


def _tagged_mjcf(world: EatingWorld, layout: TagLayout, width: int, height: int) -> tuple[str, dict[str, bytes]]:
    """The world's MJCF with the tag planes and an offscreen buffer of the image size; PNG assets."""
    half_tile = layout.edge_m * _TILE_MODULES / 8 / 2
    assets, textures, geoms = {}, [], []
    for tag_id, p, q in zip(layout.ids, layout.positions_m, layout.rotations_xyzw):
        x, y, z, w = q
        textures.append(
            f'<texture name="tag{tag_id}" type="2d" file="tag{tag_id}.png"/>'
            f'<material name="tag{tag_id}" texture="tag{tag_id}" texrepeat="1 1" texuniform="false" specular="0" shininess="0" reflectance="0"/>'
        )
        pos = np.asarray(p) + [0.0, 0.0, TAG_LIFT_M]
        geoms.append(
            f'<geom name="tag{tag_id}" type="plane" size="{half_tile:.9g} {half_tile:.9g} 0.01" '
            f'pos="{pos[0]:.9g} {pos[1]:.9g} {pos[2]:.9g}" quat="{w:.12g} {x:.12g} {y:.12g} {z:.12g}" '
            f'material="tag{tag_id}" contype="0" conaffinity="0" group="0"/>'
        )
        assets[f"tag{tag_id}.png"] = b""  # filled by the caller
    xml = world.mjcf.replace(
        '<mujoco model="mico_eating">',
        f'<mujoco model="mico_eating"><visual><global offwidth="{width}" offheight="{height}"/>'
        '<quality shadowsize="0"/><headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0 0 0"/></visual>'
        f'<asset>{"".join(textures)}</asset>',
    ).replace("<worldbody>", "<worldbody>" + "".join(geoms), 1)
    return xml, assets


class WorldVideoRenderer:
    """Renders the world camera of an :class:`EatingWorld` with tags on the table.

    Parameters
    ----------
    world: the world (its arm configuration and morsels are read at each :meth:`render`).
    layout: where the tags lie (ids must be on the sheet).
    tiles: canonical tag tiles (:func:`tag_tiles_from_sheet`).
    """

    def __init__(self, world: EatingWorld, layout: TagLayout, tiles: dict[int, np.ndarray]) -> None:
        missing = [int(i) for i in layout.ids if int(i) not in tiles]
        if missing:
            raise GazeassistError(f"tags {missing} are not on the tag sheet")
        self.world = world
        self.layout = layout
        cam = world.camera
        self.width, self.height = cam.width, cam.height
        xml, assets = _tagged_mjcf(world, layout, cam.width, cam.height)
        for tag_id in layout.ids:
            # MuJoCo's PNG reader wants colour.
            ok, buf = cv2.imencode(".png", cv2.cvtColor(_orient(tiles[int(tag_id)]), cv2.COLOR_GRAY2BGR))
            assets[f"tag{tag_id}.png"] = buf.tobytes()
        self.model = mujoco.MjModel.from_xml_string(xml, assets)
        self.data = mujoco.MjData(self.model)
        self._cid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, "head")
        self.model.cam_fovy[self._cid] = np.rad2deg(2 * np.arctan(cam.height / 2 / cam.fy))
        self._ctx = None
        errors = []
        for ctx_cls in _gl_contexts():
            try:
                ctx = ctx_cls(cam.width, cam.height)
                ctx.make_current()
                self._con = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._con)
                self._ctx = ctx
                break
            except Exception as exc:  # noqa: BLE001 - try the next backend
                errors.append(f"{getattr(ctx_cls, '__module__', ctx_cls)}: {type(exc).__name__}: {exc}")
        if self._ctx is None:
            raise GazeassistError(
                "offscreen rendering is not available (" + ("; ".join(errors) or "no OpenGL backend") + "); "
                "install EGL (libegl1) or OSMesa (libosmesa6), or set MUJOCO_GL"
            )
        self._scene = mujoco.MjvScene(self.model, maxgeom=2000)
        self._view = mujoco.MjvCamera()
        self._view.type = mujoco.mjtCamera.mjCAMERA_FIXED.value
        self._view.fixedcamid = self._cid
        self._opt = mujoco.MjvOption()
        self._pert = mujoco.MjvPerturb()
        self._rect = mujoco.MjrRect(0, 0, cam.width, cam.height)
        self._rgb = np.zeros((cam.height, cam.width, 3), dtype=np.uint8)
        self._maps: tuple[np.ndarray, np.ndarray] | None = None

    def render(self, t_s: float) -> np.ndarray:
        """The distorted world-camera image at ``t_s`` for the world's current arm pose, RGB uint8."""
        w = self.world
        c, R = w.head_camera.pose_matrix(t_s)
        x, y, z, qw = Rotation.from_matrix(np.column_stack([R[:, 0], -R[:, 1], -R[:, 2]])).as_quat()
        self.model.cam_pos[self._cid] = c
        self.model.cam_quat[self._cid] = [qw, x, y, z]
        self.data.qpos[:] = w.data.qpos
        self.data.mocap_pos[:] = w.data.mocap_pos
        mujoco.mj_forward(self.model, self.data)
        self._ctx.make_current()
        mujoco.mjv_updateScene(self.model, self.data, self._opt, self._pert, self._view, mujoco.mjtCatBit.mjCAT_ALL.value, self._scene)
        mujoco.mjr_render(self._rect, self._scene, self._con)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._con)
        img = np.ascontiguousarray(self._rgb[::-1])
        if self._maps is None:
            # OpenGL puts the optical axis at the image centre in continuous coordinates
            # (W/2), i.e. between pixel centres (W/2 - 0.5 in OpenCV's pixel-centre
            # convention, which the camera model uses): sample the render half a pixel
            # lower. Without it the tracked rotation was 0.02-0.03 deg off.
            mx, my = _distortion_maps(w)
            self._maps = (mx - 0.5, my - 0.5)
        return cv2.remap(img, *self._maps, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)

    def close(self) -> None:
        if self._ctx is not None:
            try:
                self._con.free()
                self._ctx.free()
            except Exception:  # noqa: BLE001
                pass
            self._ctx = None

    def __enter__(self) -> "WorldVideoRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _orient(tile: np.ndarray) -> np.ndarray:
    """A canonical tile as MuJoCo's plane texture wants it.

    MuJoCo lays a plane's 2-D texture with the image's first row at the plane's +y edge and
    its first column at -x: the canonical tile as it is (checked by rendering: every other
    of the eight flips and turns decodes to nothing or to a wrong pose).
    """
    return tile


@dataclass
class RenderedVideo:
    """What :func:`render_trial_video` wrote."""

    folder: Path
    n_frames: int
    layout: TagLayout
    files: dict[str, Path]


def render_trial_video(
    trial_dir: str | Path,
    *,
    out: str | Path | None = None,
    tag_sheet: str | Path | None = None,
    fps: float | None = None,
    max_frames: int | None = None,
    edge_m: float = 0.05,
    on_frame: Callable[[int, int], None] | None = None,
) -> RenderedVideo:
    """Render a saved trial's world camera to ``world.mp4`` and write the files beside it.

    Parameters
    ----------
    trial_dir: a folder ``gazeassist simulate`` wrote (trial.json, robot.csv, keypoints.csv).
    out: folder for the outputs (default: ``trial_dir``).
    tag_sheet: the official tag sheet PNG (default: in the shared data folder).
    fps: frame rate (default: the trial's keypoint rate).
    max_frames: render at most this many frames (from the start).
    edge_m: tag edge (black square), m.
    on_frame: progress callback ``(done, total)``.
    """
    trial_dir = Path(trial_dir)
    out = Path(out) if out is not None else trial_dir
    out.mkdir(parents=True, exist_ok=True)
    info_path = trial_dir / "trial.json"
    if not info_path.exists():
        raise GazeassistError("not a trial folder (no trial.json)", file=info_path)
    info = json.loads(info_path.read_text())
    world = EatingWorld(load_scenario(info["scenario"]), seed=int(info["seed"]))
    for name, p in info.get("morsels_m", {}).items():
        goal_p = world.goal_pose(name)[0]
        if np.linalg.norm(goal_p - np.asarray(p)) > 1e-6:
            raise GazeassistError(f"the re-created world's {name} is not where the trial had it", file=info_path)
    robot = read_robot(trial_dir / "robot.csv")
    rk = RobotKeypoints(robot)
    rate = float(fps or info.get("rates_hz", {}).get("keypoints", 30.0))
    kp_path = trial_dir / "keypoints.csv"
    t0 = float(robot.timestamp_s[0])
    times = t0 + np.arange(int(np.floor((robot.timestamp_s[-1] - t0) * rate + 1e-9)) + 1) / rate
    if kp_path.exists() and fps is None:
        # the trial's own keypoint instants, where they exist, so tracked and simulated rows share times
        kp_t = np.unique(read_keypoints(kp_path).timestamp_s)
        j = np.clip(np.searchsorted(kp_t, times), 1, max(len(kp_t) - 1, 1))
        for cand in (j - 1, j):
            cand = np.clip(cand, 0, len(kp_t) - 1)
            near = np.abs(kp_t[cand] - times) < 0.25 / rate
            times[near] = kp_t[cand][near]
    if max_frames is not None:
        times = times[: int(max_frames)]
    tiles = tag_tiles_from_sheet(tag_sheet)
    layout = default_tag_layout(world, sorted(tiles), edge_m=edge_m)
    files = {
        "video": out / "world.mp4", "timestamps": out / "world_timestamps.csv", "layout": out / "tags.toml",
        "scene": out / "scene.toml", "camera_truth": out / "camera_truth.csv", "keypoints_truth": out / "keypoints_truth.csv",
    }
    write_tag_layout(layout, files["layout"])
    objects = {n: world.keypoints_world()[n] for n in world.morsel_names}
    if world.scenario.obstacle_center_m is not None:
        objects["obstacle"] = np.asarray(world.scenario.obstacle_center_m, dtype=np.float64)
    write_scene_objects(objects, files["scene"])
    # the head's nominal pose: the no-tracking baseline of the validation
    files["nominal_pose"] = out / "nominal_pose.json"
    files["nominal_pose"].write_text(json.dumps({
        "position_m": world.head_camera.position_m.tolist(),
        "rotation_xyzw": world.head_camera.nominal_rotation.as_quat().tolist(),
    }, indent=2))
    if out.resolve() != trial_dir.resolve():
        for name in ("camera.json", "robot.csv", "keypoints.csv", "trial.json"):
            if (trial_dir / name).exists():
                shutil.copyfile(trial_dir / name, out / name)
    cam = world.camera
    writer = cv2.VideoWriter(str(files["video"]), cv2.VideoWriter_fourcc(*"mp4v"), rate, (cam.width, cam.height))
    if not writer.isOpened():
        raise GazeassistError("OpenCV cannot write an mp4 video here (codec mp4v)", file=files["video"])
    truth_rows, kp_rows = [], []
    try:
        with WorldVideoRenderer(world, layout, tiles) as renderer:
            for k, t in enumerate(times):
                q = rk.q_at(float(t))
                world.set_q(q)
                img = renderer.render(float(t))
                writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                c, R = world.head_camera.pose_matrix(float(t))
                truth_rows.append([float(t), *c, *Rotation.from_matrix(R).as_quat()])
                names, xy, vis = world.keypoint_pixels(float(t))
                pts = world.keypoints_world()
                p_cam = (np.array([pts[n] for n in names]) - c) @ R
                geo = cam.rays_to_pixels(p_cam, strict=True)
                geo_vis = np.all(np.isfinite(geo), axis=1) & cam.in_image(np.nan_to_num(geo, nan=-1.0))
                for i, n in enumerate(names):
                    kp_rows.append([float(t), n, xy[i, 0], xy[i, 1], bool(vis[i]), bool(geo_vis[i])])
                if on_frame is not None:
                    on_frame(k + 1, len(times))
    finally:
        writer.release()
    pd.DataFrame({"timestamp_s": times}).to_csv(files["timestamps"], index=False)
    pd.DataFrame(truth_rows, columns=["timestamp_s", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"]).to_csv(files["camera_truth"], index=False)
    pd.DataFrame(kp_rows, columns=["timestamp_s", "name", "x_px", "y_px", "visible", "in_view"]).to_csv(files["keypoints_truth"], index=False)
    return RenderedVideo(out, len(times), layout, files)
