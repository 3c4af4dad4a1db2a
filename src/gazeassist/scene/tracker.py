"""The scene tracker: frames -> tags -> camera pose -> filtered pose -> keypoints.

One :class:`SceneTracker` serves both uses: :meth:`SceneTracker.push` takes one frame
(live or from a video) and :meth:`SceneTracker.track` runs the same ``push`` over a
sequence, collecting the canonical keypoints (one row per visible object per frame) and a
per-frame pose table.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterable

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.base.types import KeypointTracks, RobotLog
from gazeassist.scene.detect import TagDetections, TagDetector
from gazeassist.scene.kalman import FilteredPose, PoseKalmanFilter
from gazeassist.scene.layout import TagLayout
from gazeassist.scene.pose import CameraPoseEstimate, estimate_camera_pose
from gazeassist.scene.project import RobotKeypoints, project_points


@dataclass(frozen=True)
class FrameResult:
    """What the tracker made of one frame.

    Attributes
    ----------
    timestamp_s: frame time, s.
    detections: tags found.
    estimate: the frame's own PnP pose.
    pose: the filtered pose (valid or not).
    names: keypoint names; xy_px (n, 2); visible (n,) bool (all False without a valid pose).
    """

    timestamp_s: float
    detections: TagDetections
    estimate: CameraPoseEstimate
    pose: FilteredPose
    names: list[str]
    xy_px: np.ndarray
    visible: np.ndarray


@dataclass
class TrackResult:
    """A whole sequence: the canonical keypoints, a pose table and counts."""

    keypoints: KeypointTracks
    poses: pd.DataFrame
    counts: dict


class SceneTracker:
    """Camera pose and keypoints from world-camera frames.

    Parameters
    ----------
    layout: the tags and their poses.
    camera: the frames' intrinsics.
    objects: fixed objects ``{name: position_m (3,)}``, base frame.
    robot: robot log; the Mico's joints, hand and fork tip become keypoints.
    detector: default: a :class:`TagDetector` for the layout's family and ids.
    kalman: default: :class:`PoseKalmanFilter` with its defaults.
    ransac_px, max_rms_px: passed to :func:`estimate_camera_pose`.
    """

    def __init__(
        self,
        layout: TagLayout,
        camera: CameraModel,
        *,
        objects: dict[str, np.ndarray] | None = None,
        robot: RobotLog | None = None,
        detector: TagDetector | None = None,
        kalman: PoseKalmanFilter | None = None,
        ransac_px: float = 3.0,
        max_rms_px: float = 4.0,
    ) -> None:
        self.layout = layout
        self.camera = camera
        self.objects = {k: np.asarray(v, dtype=np.float64) for k, v in (objects or {}).items()}
        self.robot = None if robot is None else RobotKeypoints(robot)
        self.detector = detector or TagDetector(layout.family, ids=layout.ids)
        self.kalman = kalman or PoseKalmanFilter()
        self.ransac_px = float(ransac_px)
        self.max_rms_px = float(max_rms_px)
        self._obj_names = list(self.objects)
        self._obj_pts = np.array([self.objects[n] for n in self._obj_names]).reshape(-1, 3)
        rob = list(self.robot.names) if self.robot is not None else []
        self.names = rob + self._obj_names
        self.n_robot_missing = 0

    def reset(self) -> None:
        """Forget the pose track (a new recording)."""
        self.kalman.reset()

    def estimate(self, t_s: float, detections: TagDetections) -> CameraPoseEstimate:
        """The frame's PnP pose, with the filter's prediction as the prior for one-tag frames."""
        return estimate_camera_pose(
            detections, self.layout, self.camera, prior_rotation=self.kalman.predicted_rotation(t_s),
            ransac_px=self.ransac_px, max_rms_px=self.max_rms_px,
        )

    def keypoints_for(self, t_s: float, pose: FilteredPose, *, count: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(xy_px (n, 2), visible (n,)) of :attr:`names` for a pose at ``t_s``; ``count``: count frames outside the robot log."""
        pts = []
        if self.robot is not None:
            rp = self.robot.points_at(t_s)
            if rp is None:
                self.n_robot_missing += int(count)
                rp = np.full((len(self.robot.names), 3), np.nan)
            pts.append(rp)
        pts.append(self._obj_pts)
        P = np.concatenate(pts) if pts else np.zeros((0, 3))
        if not pose.valid or len(P) == 0:
            return np.full((len(P), 2), np.nan), np.zeros(len(P), dtype=bool)
        R = Rotation.from_quat(pose.rotation_xyzw).as_matrix()
        return project_points(self.camera, pose.position_m, R, P)

    def _with_pose(self, r: FrameResult, pose: FilteredPose) -> FrameResult:
        xy, vis = self.keypoints_for(r.timestamp_s, pose, count=False)
        return FrameResult(r.timestamp_s, r.detections, r.estimate, pose, r.names, xy, vis)

    def push(self, t_s: float, frame: np.ndarray | None = None, *, detections: TagDetections | None = None) -> FrameResult:
        """One frame (an image, or its detections already made)."""
        det = detections if detections is not None else self.detector.detect(frame)
        est = self.estimate(t_s, det)
        pose = self.kalman.step(t_s, est)
        xy, vis = self.keypoints_for(t_s, pose)
        return FrameResult(float(t_s), det, est, pose, self.names, xy, vis)

    def track(
        self, frames: Iterable[tuple[float, np.ndarray]], *, on_frame: Callable[[FrameResult], None] | None = None, smooth: bool = False
    ) -> TrackResult:
        """:meth:`push` over ``(timestamp_s, frame)`` pairs from a fresh track.

        ``smooth``: afterwards replace each frame's filtered pose by the Rauch-Tung-Striebel
        smoothed one (past and future frames; offline only) and project again.
        """
        self.reset()
        results = []
        for t, img in frames:
            r = self.push(t, img)
            if on_frame is not None:
                on_frame(r)
            results.append(r)
        if smooth:
            smoothed = self.kalman.smooth()
            results = [self._with_pose(r, p) for r, p in zip(results, smoothed)]
        kp = {"timestamp_s": [], "name": [], "x_px": [], "y_px": []}
        rows = []
        for r in results:
            for i in np.flatnonzero(r.visible):
                kp["timestamp_s"].append(r.timestamp_s)
                kp["name"].append(r.names[i])
                kp["x_px"].append(float(r.xy_px[i, 0]))
                kp["y_px"].append(float(r.xy_px[i, 1]))
            rows.append(pose_row(r))
        poses = pd.DataFrame(rows, columns=POSE_COLUMNS)
        counts = {
            "frames": len(poses),
            "frames_with_tags": int((poses["n_tags"] > 0).sum()) if len(poses) else 0,
            "frames_with_pnp_pose": int(poses["pnp_ok"].sum()) if len(poses) else 0,
            "frames_with_valid_pose": int(poses["valid"].sum()) if len(poses) else 0,
            "measurements_rejected": self.kalman.n_rejected,
            "filter_restarts": self.kalman.n_restarts,
            "foreign_tag_decodes": self.detector.n_foreign,
            "frames_outside_robot_log": self.n_robot_missing,
        }
        keypoints = KeypointTracks(
            timestamp_s=np.asarray(kp["timestamp_s"], dtype=np.float64), name=np.asarray(kp["name"], dtype=object),
            x_px=np.asarray(kp["x_px"], dtype=np.float64), y_px=np.asarray(kp["y_px"], dtype=np.float64),
        )
        return TrackResult(keypoints, poses, counts)


#: Columns of the pose table (``--poses-out``).
POSE_COLUMNS = [
    "timestamp_s", "valid", "status", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw",
    "std_position_m", "std_rotation_deg", "age_s",
    "n_tags", "n_inliers", "rms_px", "ambiguity", "pnp_ok",
    "pnp_x_m", "pnp_y_m", "pnp_z_m", "pnp_qx", "pnp_qy", "pnp_qz", "pnp_qw",
]


def pose_row(r: FrameResult) -> list:
    """One row of the pose table for a frame."""
    p, e = r.pose, r.estimate
    return [
        r.timestamp_s, p.valid, p.status, *p.position_m, *p.rotation_xyzw,
        p.position_std_m if p.valid else np.nan, p.rotation_std_deg if p.valid else np.nan, p.age_s,
        e.n_tags, e.n_inliers, e.rms_px, e.ambiguity, e.ok, *e.position_m, *e.rotation_xyzw,
    ]
