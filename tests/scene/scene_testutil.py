"""Synthetic tag scenes for the scene tests: a layout on a table and exact corner pixels."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.scene.detect import TagDetections
from gazeassist.scene.layout import TagLayout
from gazeassist.sim.scene_camera import look_at_rotation

CAMERA = CameraModel(
    width=1280, height=720, K=np.array([[830.0, 0, 640], [0, 830.0, 360], [0, 0, 1]]), dist=np.array([-0.12, 0.03, 0, 0, 0]), model="radial"
)
EYE_M = np.array([0.2, -1.0, 0.45])
LOOK_AT_M = np.array([-0.05, -0.35, 0.17])


def table_layout(n_x: int = 4, n_y: int = 3, edge_m: float = 0.05) -> TagLayout:
    xs = np.linspace(-0.25, 0.2, n_x)
    ys = np.linspace(-0.6, -0.3, n_y)
    pos = np.array([[x, y, 0.0] for y in ys for x in xs])
    yaw = np.linspace(0, 90, len(pos))  # varied in-plane turns: the corner order must not matter
    return TagLayout("tag36h11", edge_m, np.arange(len(pos)) + 2, pos, Rotation.from_euler("z", yaw[:, None], degrees=True).as_quat())


def true_pose(t_s: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(camera centre, camera->base matrix) of a slowly moving head."""
    c = EYE_M + np.array([0.02 * np.sin(t_s), 0.01 * t_s, -0.01 * np.cos(0.5 * t_s)])
    R = Rotation.from_rotvec([0.02 * np.sin(0.7 * t_s), 0.03 * t_s, 0.0]) * look_at_rotation(EYE_M, LOOK_AT_M)
    return c, R.as_matrix()


def corners_seen(layout: TagLayout, c: np.ndarray, R: np.ndarray, camera: CameraModel = CAMERA, ids=None) -> TagDetections:
    ids = layout.ids if ids is None else np.asarray(ids)
    pts = layout.corners_m(ids).reshape(-1, 3)
    px = camera.rays_to_pixels((pts - c) @ R)
    return TagDetections(np.asarray(ids), px.reshape(-1, 4, 2))
