"""Scene: world-camera video + tag layout -> camera pose -> keypoints of known objects.

- :mod:`~gazeassist.scene.layout`: tag layout and scene object files (TOML).
- :mod:`~gazeassist.scene.detect`: AprilTag detection (``cv2.aruco``).
- :mod:`~gazeassist.scene.pose`: one PnP over every visible corner (RANSAC, refined), with covariance.
- :mod:`~gazeassist.scene.kalman`: constant-velocity pose filter on the rotation manifold.
- :mod:`~gazeassist.scene.project`: fixed objects and robot FK keypoints into the image.
- :mod:`~gazeassist.scene.tracker`: all of it per frame (streaming) and over a video (batch).
"""

from gazeassist.scene.detect import TagDetections, TagDetector
from gazeassist.scene.kalman import FilteredPose, PoseKalmanFilter
from gazeassist.scene.layout import (
    TagLayout,
    read_scene_objects,
    read_tag_layout,
    tag_corners_local,
    write_scene_objects,
    write_tag_layout,
)
from gazeassist.scene.pose import CameraPoseEstimate, estimate_camera_pose
from gazeassist.scene.project import RobotKeypoints, project_points
from gazeassist.scene.tracker import POSE_COLUMNS, FrameResult, SceneTracker, TrackResult

__all__ = [
    "POSE_COLUMNS", "CameraPoseEstimate", "FilteredPose", "FrameResult", "PoseKalmanFilter", "RobotKeypoints",
    "SceneTracker", "TagDetections", "TagDetector", "TagLayout", "TrackResult", "estimate_camera_pose",
    "project_points", "read_scene_objects", "read_tag_layout", "tag_corners_local", "write_scene_objects",
    "write_tag_layout",
]
