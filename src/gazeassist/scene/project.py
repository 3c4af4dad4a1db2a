"""Known 3-D points into the world camera: fixed objects and the robot's joints through FK.

Visibility here is geometric: a point is visible when it is in front of the camera and
lands inside the image (rays beyond the lens model's fold are refused, see
:meth:`CameraModel.rays_to_pixels` ``strict``). Occlusion by the arm or other objects is
not modelled (a tracker has no surface model); the canonical keypoints file then has a row
for every geometrically visible point.
"""

from __future__ import annotations

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.mico_kinematics import ROBOT_KEYPOINT_NAMES, robot_keypoints_fk
from gazeassist.base.types import RobotLog


def project_points(camera: CameraModel, position_m: np.ndarray, R_cam_to_base: np.ndarray, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (n, 2) and visibility (n,) of base-frame points seen from a camera pose.

    Parameters
    ----------
    camera: intrinsics (with distortion).
    position_m: (3,) camera centre, base frame, m.
    R_cam_to_base: (3, 3) camera->base rotation.
    points_m: (n, 3) points, base frame, m.
    """
    p_cam = (np.atleast_2d(np.asarray(points_m, dtype=np.float64)) - position_m) @ np.asarray(R_cam_to_base)
    xy = camera.rays_to_pixels(p_cam, strict=True)
    visible = np.all(np.isfinite(xy), axis=1) & camera.in_image(np.nan_to_num(xy, nan=-1.0))
    return xy, visible


class RobotKeypoints:
    """The robot's keypoints over time from a robot log and the Mico forward kinematics.

    Joint angles are interpolated linearly in time (on unwrapped angles) between log rows;
    times outside the log give NaN (no keypoints), counted in :attr:`n_outside`.
    """

    names = ROBOT_KEYPOINT_NAMES

    def __init__(self, robot: RobotLog) -> None:
        if len(robot) == 0:
            raise GazeassistError("the robot log has no rows")
        self._t = np.asarray(robot.timestamp_s, dtype=np.float64)
        self._q = np.unwrap(np.asarray(robot.q_rad, dtype=np.float64), axis=0)
        self.n_outside = 0

    def q_at(self, t_s: float) -> np.ndarray | None:
        """(6,) joint angles at ``t_s`` (rad), or None outside the log."""
        t = self._t
        if t_s < t[0] or t_s > t[-1]:
            self.n_outside += 1
            return None
        j = int(np.searchsorted(t, t_s, side="right"))
        if j >= len(t):
            return self._q[-1].copy()
        i = j - 1
        dt = t[j] - t[i]
        a = 0.0 if dt <= 0 else (t_s - t[i]) / dt
        return (1 - a) * self._q[i] + a * self._q[j]

    def points_at(self, t_s: float) -> np.ndarray | None:
        """(8, 3) keypoints (base frame, m) in :attr:`names` order at ``t_s``, or None outside the log."""
        q = self.q_at(t_s)
        return None if q is None else robot_keypoints_fk(q)
