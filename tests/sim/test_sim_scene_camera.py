"""The head camera's head turns: a pure function of time, fast path == vectorised, VOR in the image."""

import warnings

import numpy as np

from gazeassist.base import CameraModel, GazeSamples
from gazeassist.events import detect_fixations
from gazeassist.events.head import HEAD_COLUMNS
from gazeassist.sim.scene_camera import HeadCamera

CAM = CameraModel.pinhole(1280, 720, 900.0)
EYE = np.array([0.0, -0.5, 1.2])
PLATE = np.array([0.0, 0.0, 0.75])


def _head(**kw):
    return HeadCamera(CAM, EYE, PLATE, sway_m=0.0, sway_deg=0.2, seed=4, **kw)


def test_no_turns_by_default_and_turns_change_only_orientation():
    t = np.arange(0, 60, 1 / 120)
    plain, turning = _head(), _head(turn_rate_hz=0.2)
    assert not plain.turning(t).any()
    assert turning.turning(t).mean() > 0.05
    c0, r0 = plain.poses(t)
    c1, r1 = turning.poses(t)
    np.testing.assert_allclose(c0, c1)
    still = ~turning.turning(t) & (np.abs(t % 30.0) > 0.01)
    assert (r0[~still].inv() * r1[~still]).magnitude().max() > np.deg2rad(10)


def test_pose_is_a_pure_function_of_time_and_fast_path_equals_vectorised():
    a, b = _head(turn_rate_hz=0.3), _head(turn_rate_hz=0.3)
    ts = np.array([47.3, 3.1, 12.25, 31.0, 3.1])
    _, R = a.poses(ts)
    for k, t in enumerate(ts):
        c, Rm = b.pose_matrix(t)
        np.testing.assert_allclose(Rm, R[k].as_matrix(), atol=1e-12)
    np.testing.assert_allclose(a.orientation_xyzw(ts)[:, :], R.as_quat(), atol=1e-12)


def test_a_world_point_held_during_turns_is_vor_and_compensation_makes_it_fixation():
    head = _head(turn_rate_hz=0.25)
    t = np.arange(0, 60, 1 / 120)
    centre, R = head.poses(t)
    target = PLATE + np.array([0.05, 0.0, 0.0])
    cam = R.inv().apply(target - centre)  # the eyes hold one world point
    px = CAM.rays_to_pixels(cam)
    ok = CAM.in_image(px)
    px[~ok] = np.nan
    q = head.orientation_xyzw(t)
    extra = {c: q[:, j] for j, c in enumerate(HEAD_COLUMNS)}
    gaze = GazeSamples(t, px[:, 0], px[:, 1], np.where(ok, 1.0, 0.0), extra)
    turning = head.turning(t) & ok
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = np.asarray(detect_fixations(GazeSamples(t, px[:, 0], px[:, 1], gaze.confidence), CAM, method="ivt", main_sequence=False).events.event)
        comp = np.asarray(detect_fixations(gaze, CAM, method="ivt", main_sequence=False).events.event)
        rule = np.asarray(detect_fixations(GazeSamples(t, px[:, 0], px[:, 1], gaze.confidence), CAM, method="ivt").events.event)
    assert (plain[turning] == "saccade").mean() > 0.3  # head turns look like saccades in the image
    assert np.isin(comp[turning], ["fixation"]).mean() > 0.9
    assert np.isin(rule[turning], ["fixation", "pursuit"]).mean() > 0.9
