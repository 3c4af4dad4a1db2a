"""The scene tracker on synthetic detections: keypoints are the projected FK/object points; batch = streaming."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.mico_kinematics import ROBOT_KEYPOINT_NAMES, robot_keypoints_fk
from gazeassist.base.types import RobotLog
from gazeassist.scene.detect import TagDetections
from gazeassist.scene.project import RobotKeypoints, project_points
from gazeassist.scene.tracker import POSE_COLUMNS, SceneTracker

from scene_testutil import CAMERA, corners_seen, table_layout, true_pose

Q0 = np.deg2rad([351.1, 230.0, 83.3, 230.5, 102.7, 290.6])


def _robot():
    t = np.arange(0, 3.0, 0.01)
    q = Q0 + np.outer(np.sin(t), np.deg2rad([10, 5, -5, 20, 10, 0]))
    pos = np.zeros((len(t), 3))
    quat = np.tile([0, 0, 0, 1.0], (len(t), 1))
    return RobotLog(t, q, pos, quat)


def _run(tracker, times, drop=()):
    lay = tracker.layout
    out = []
    for k, t in enumerate(times):
        c, R = true_pose(t)
        det = TagDetections.empty() if k in drop else corners_seen(lay, c, R)
        out.append(tracker.push(t, detections=det))
    return out


def test_keypoints_are_the_fk_points_seen_from_the_true_pose():
    lay = table_layout()
    objects = {"morsel_0": np.array([0.0, -0.45, 0.015]), "cup": np.array([0.15, -0.5, 0.05])}
    tracker = SceneTracker(lay, CAMERA, objects=objects, robot=_robot())
    assert tracker.names == [*ROBOT_KEYPOINT_NAMES, "morsel_0", "cup"]
    times = np.arange(0, 2.0, 1 / 30)
    res = _run(tracker, times)
    rk = RobotKeypoints(_robot())
    for r in res[::10]:
        c, R = true_pose(r.timestamp_s)
        pts = np.concatenate([robot_keypoints_fk(rk.q_at(r.timestamp_s)), np.array(list(objects.values()))])
        xy, vis = project_points(CAMERA, c, R, pts)
        np.testing.assert_array_equal(r.visible, vis)
        # exact corners: only the filter's lag separates the tracked pose from the truth
        np.testing.assert_allclose(r.xy_px[vis], xy[vis], atol=0.5)


def test_frames_without_tags_are_bridged_then_dropped():
    lay = table_layout()
    tracker = SceneTracker(lay, CAMERA, objects={"m": np.array([0.0, -0.45, 0.0])})
    times = np.arange(0, 4.0, 1 / 30)
    drop = set(range(30, 45)) | set(range(60, 96))  # 0.5 s (bridged) and 1.2 s (beyond the 1 s bridge: lost)
    res = _run(tracker, times, drop)
    assert all(res[k].pose.status == "predicted" and res[k].visible.all() for k in range(30, 45))
    assert res[88].pose.valid and not res[95].pose.valid and not res[95].visible.any()
    assert res[96].pose.status == "measured" and res[96].visible.all()


def test_track_equals_push_and_writes_visible_rows_only():
    lay = table_layout()
    times = np.arange(0, 1.0, 1 / 30)
    objects = {"near": np.array([0.0, -0.45, 0.0]), "behind_camera": np.array([0.2, -1.5, 0.45])}
    live = SceneTracker(lay, CAMERA, objects=objects)
    pushed = _run(live, times, drop={5, 6})

    class Det:  # the batch path with the same detections, through the detector slot
        def __init__(self):
            self.k = -1
            self.n_foreign = 0

        def detect(self, frame):
            return frame

    batch = SceneTracker(lay, CAMERA, objects=objects, detector=Det())
    frames = [(t, TagDetections.empty() if k in {5, 6} else corners_seen(lay, *true_pose(t))) for k, t in enumerate(times)]
    res = batch.track(frames)
    assert set(res.keypoints.name) == {"near"}  # behind the camera: no row
    near = np.array([r.xy_px[0] for r in pushed])
    t_kp, xy = res.keypoints.track("near")
    np.testing.assert_array_equal(t_kp, times)
    np.testing.assert_array_equal(xy, near)
    assert list(res.poses.columns) == POSE_COLUMNS and len(res.poses) == len(times)
    assert res.counts["frames_with_tags"] == len(times) - 2


def test_times_outside_the_robot_log_give_no_robot_keypoints():
    rk = RobotKeypoints(_robot())
    assert rk.points_at(-0.1) is None and rk.points_at(5.0) is None and rk.n_outside == 2
    np.testing.assert_allclose(rk.q_at(0.0), Q0)


def test_smoothed_track_keeps_rows_and_is_closer_through_gaps():
    """Frames with two tags or none (a blurred or occluded video): smoothing over the whole
    track bridges the gaps from both sides."""
    lay = table_layout()
    times = np.arange(0, 3.0, 1 / 30)
    rng = np.random.default_rng(4)
    frames = []
    for k, t in enumerate(times):
        ids = lay.ids[rng.choice(len(lay), 2, replace=False)]
        det = corners_seen(lay, *true_pose(t), ids=np.sort(ids))
        if k % 10 >= 6:  # 4 frames of every 10 without tags
            det = TagDetections.empty()
        else:
            det = TagDetections(det.ids, det.corners_px + rng.normal(0, 1.0, det.corners_px.shape))
        frames.append((t, det))

    class Det:
        n_foreign = 0

        def detect(self, frame):
            return frame

    objects = {"near": np.array([0.0, -0.45, 0.0])}
    res = {}
    for smooth in (False, True):
        tr = SceneTracker(lay, CAMERA, objects=objects, detector=Det())
        out = tr.track(frames, smooth=smooth)
        _, xy = out.keypoints.track("near")
        truth = np.array([project_points(CAMERA, *true_pose(t), objects["near"][None])[0][0] for t in times])
        res[smooth] = np.sqrt(np.mean(np.sum((xy - truth) ** 2, axis=1)))
        assert len(xy) == len(times)
    assert res[True] < res[False]


def test_frames_outside_the_robot_log_are_counted_once_each():
    lay = table_layout()

    class Det:
        n_foreign = 0

        def detect(self, frame):
            return frame

    times = np.arange(5.0, 6.0, 1 / 30)  # the robot log ends at 3 s
    frames = [(t, corners_seen(lay, *true_pose(t))) for t in times]
    for smooth in (False, True):
        res = SceneTracker(lay, CAMERA, robot=_robot(), detector=Det()).track(frames, smooth=smooth)
        assert res.counts["frames_outside_robot_log"] == len(times) and len(res.keypoints) == 0
