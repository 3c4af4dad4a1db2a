"""Per-fixation mean rays from recordings: which frames count, and bad keypoint rows."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base import CameraModel, DataWarning, GazeSamples, KeypointTracks
from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.labeling.fixation_rays import fixation_rays

CAM = CameraModel.pinhole(1280, 720, 900.0)


def _recording(x_a: np.ndarray):
    t = np.arange(0.0, 3.0, 0.01)
    gaze = GazeSamples(t, np.full(len(t), 600.0), np.full(len(t), 300.0), np.ones(len(t)))
    kt = np.arange(90) / 30.0
    kp = KeypointTracks(
        np.concatenate([kt, kt]),
        np.array(["a"] * 90 + ["b"] * 90),
        np.concatenate([x_a, np.full(90, 900.0)]),
        np.full(180, 300.0),
    )
    fix = Fixations(np.array([0.0, 1.0, 2.0]), np.array([0.5, 1.5, 2.5]), np.full(3, 600.0), np.full(3, 300.0))
    return fix, gaze, kp


def test_a_keypoint_row_without_position_hides_only_its_own_frame():
    # One NaN keypoint row (a tracker miss, or a pixel outside the distortion model) must
    # not poison the keypoint for the rest of the recording: it is counted, warned about,
    # and treated as "not visible in that frame".
    x_a = np.full(90, 600.0)
    x_a[5] = np.nan  # t = 0.167 s, inside the first fixation
    fix, gaze, kp = _recording(x_a)
    with pytest.warns(DataWarning, match="1 keypoint row"):
        rays = fixation_rays(fix, gaze, kp, CAM)
    assert rays.visible.all()
    expected = CAM.pixels_to_rays(np.array([[600.0, 300.0]]))[0]
    np.testing.assert_allclose(rays.keypoint_ray[:, 0], np.tile(expected, (3, 1)), atol=1e-12)


def test_nearest_frame_fallback_skips_frames_without_position():
    # A fixation shorter than a frame uses the nearest frame; a NaN frame is not a frame.
    x_a = np.full(90, 600.0)
    x_a[30] = np.nan  # t = 1.0 s
    _, gaze, kp = _recording(x_a)
    short = Fixations(np.array([0.995]), np.array([1.005]), np.array([600.0]), np.array([300.0]))
    with pytest.warns(DataWarning, match="1 keypoint row"):
        rays = fixation_rays(short, gaze, kp, CAM, frame_tolerance_s=0.05)
    assert rays.visible[0, 0]


def test_fixations_without_gaze_are_counted_by_cause():
    # one fixation after the gaze ends (outside its time range), two inside it over lost samples
    fix, gaze, kp = _recording(np.full(90, 600.0))
    x = gaze.x_px.copy()
    x[gaze.timestamp_s <= 0.5] = np.nan
    x[(gaze.timestamp_s >= 1.0) & (gaze.timestamp_s <= 1.5)] = np.nan
    lost = GazeSamples(gaze.timestamp_s, x, gaze.y_px, gaze.confidence)
    short = GazeSamples(lost.timestamp_s[:200], lost.x_px[:200], lost.y_px[:200], lost.confidence[:200])  # ends at 1.99 s
    with pytest.warns(DataWarning, match=r"3 of 3 fixations have no gaze samples \(1 lie outside the gaze time range, "
                                         r"2 contain no gaze sample with a position\)"):
        rays = fixation_rays(fix, short, kp, CAM)
    own = CAM.pixels_to_rays(np.array([[600.0, 300.0]]))[0]
    np.testing.assert_allclose(rays.gaze_ray, np.tile(own, (3, 1)), atol=1e-12)


def test_a_partial_sample_index_is_ignored():
    # start_index without end_index (or inconsistent indices): the times select the samples
    fix, gaze, kp = _recording(np.full(90, 600.0))
    want = fixation_rays(fix, gaze, kp, CAM).gaze_ray
    only_start = Fixations(fix.start_s, fix.end_s, fix.x_px, fix.y_px, {"start_index": np.array([0, 100, 200])})
    np.testing.assert_array_equal(fixation_rays(only_start, gaze, kp, CAM).gaze_ray, want)
    both = Fixations(fix.start_s, fix.end_s, fix.x_px, fix.y_px,
                     {"start_index": np.array([0, 100, 200]), "end_index": np.array([51, 151, 251])})
    np.testing.assert_allclose(fixation_rays(both, gaze, kp, CAM).gaze_ray, want, atol=1e-12)


def _moving_gaze_recording():
    """Gaze moving 100 px/s (so which samples a fixation takes changes its mean ray)."""
    fix, gaze, kp = _recording(np.full(90, 600.0))
    moving = GazeSamples(gaze.timestamp_s, 600.0 + 100.0 * gaze.timestamp_s, gaze.y_px, gaze.confidence)
    return fix, moving, kp


@pytest.mark.parametrize("start_index, end_index", [
    ([0, 100, 200], [51, 151, 251]),   # consistent: the shortcut is taken
    ([0, 90, 200], [51, 151, 251]),    # fixation 2 starts before its start_s: refused
    ([0, 100, 200], [51, 160, 251]),   # fixation 2 ends after its end_s: refused
])
def test_the_sample_index_is_used_only_when_both_ends_agree_with_the_times(start_index, end_index):
    fix, gaze, kp = _moving_gaze_recording()
    want = fixation_rays(fix, gaze, kp, CAM).gaze_ray
    indexed = Fixations(fix.start_s, fix.end_s, fix.x_px, fix.y_px,
                        {"start_index": np.array(start_index), "end_index": np.array(end_index)})
    np.testing.assert_allclose(fixation_rays(indexed, gaze, kp, CAM).gaze_ray, want, atol=1e-12)


def test_no_gaze_at_all_uses_each_fixations_own_position():
    fix, gaze, kp = _recording(np.full(90, 600.0))
    empty = GazeSamples(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0))
    with pytest.warns(DataWarning, match=r"3 of 3 fixations have no gaze samples \(3 lie outside the gaze time range\)"):
        rays = fixation_rays(fix, empty, kp, CAM)
    np.testing.assert_allclose(rays.gaze_ray, np.tile(CAM.pixels_to_rays(np.array([[600.0, 300.0]]))[0], (3, 1)), atol=1e-12)


@pytest.mark.parametrize("mid, want_frame", [(1.25, 1), (1.75, 2), (0.2, 0), (2.9, 3), (1.5, 1)])
def test_a_fixation_between_frames_takes_the_nearest_one(mid, want_frame):
    """Keypoint frames at 0, 1, 2, 3 s at x = 100, 200, 300, 400 px; a short fixation with no
    frame inside takes the nearest frame (the earlier one on a tie)."""
    t = np.arange(0.0, 3.0, 0.01)
    gaze = GazeSamples(t, np.full(len(t), 600.0), np.full(len(t), 300.0), np.ones(len(t)))
    kt = np.array([0.0, 1.0, 2.0, 3.0])
    kp = KeypointTracks(kt, np.array(["a"] * 4), np.array([100.0, 200.0, 300.0, 400.0]), np.full(4, 300.0))
    fix = Fixations(np.array([mid - 0.01]), np.array([mid + 0.01]), np.array([600.0]), np.array([300.0]))
    rays = fixation_rays(fix, gaze, kp, CAM, frame_tolerance_s=1.0)
    want = CAM.pixels_to_rays(np.array([[100.0 + 100.0 * want_frame, 300.0]]))[0]
    np.testing.assert_allclose(rays.keypoint_ray[0, 0], want, atol=1e-12)


def test_a_sample_index_read_as_floats_is_used_like_integers():
    """Index columns read from a table as floats (51.0) select the same samples."""
    fix, gaze, kp = _moving_gaze_recording()
    want = fixation_rays(fix, gaze, kp, CAM).gaze_ray
    as_float = Fixations(fix.start_s, fix.end_s, fix.x_px, fix.y_px,
                         {"start_index": np.array([0.0, 100.0, 200.0]), "end_index": np.array([51.0, 151.0, 251.0])})
    np.testing.assert_allclose(fixation_rays(as_float, gaze, kp, CAM).gaze_ray, want, atol=1e-12)


def test_two_keypoint_frames_give_their_interval_as_the_default_tolerance():
    t = np.arange(0.0, 3.0, 0.01)
    gaze = GazeSamples(t, np.full(len(t), 600.0), np.full(len(t), 300.0), np.ones(len(t)))
    kp = KeypointTracks(np.array([0.0, 2.0]), np.array(["a", "a"]), np.array([100.0, 300.0]), np.full(2, 300.0))
    fix = Fixations(np.array([0.5]), np.array([0.7]), np.array([600.0]), np.array([300.0]))  # mid 0.6 s, 0.6 s from frame 0
    rays = fixation_rays(fix, gaze, kp, CAM)
    np.testing.assert_allclose(rays.keypoint_ray[0, 0], CAM.pixels_to_rays(np.array([[100.0, 300.0]]))[0], atol=1e-12)


def test_repeated_keypoint_names_are_an_error():
    fix, gaze, kp = _recording(np.full(90, 600.0))
    with pytest.raises(GazeassistError, match=r"keypoint names repeat: \['a', 'b', 'a'\]$") as e:
        fixation_rays(fix, gaze, kp, CAM, keypoint_names=["a", "b", "a"])
    assert e.value.column == "name"
