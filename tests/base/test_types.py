"""Typed containers and the error type."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base import Fixations, GazeassistError, GazeSamples, JoystickLog, KeypointTracks, RobotLog, SampleEvents


def test_gaze_samples_columns_lost_and_slice():
    g = GazeSamples([0, 1, 2, 3], [1.0, np.nan, 3, 4], [5.0, 6, np.nan, 8], [1, 0, 0, 1], {"eye": np.array(["0", "1", "01", "0"])})
    assert len(g) == 4 and g.timestamp_s.dtype == np.float64
    assert g.lost.tolist() == [False, True, True, False]
    np.testing.assert_array_equal(g.xy_px[0], [1.0, 5.0])
    s = g.slice(slice(1, 3))
    assert len(s) == 2 and s.extra["eye"].tolist() == ["1", "01"]
    m = g.slice(~g.lost)
    assert m.timestamp_s.tolist() == [0.0, 3.0]


@pytest.mark.parametrize(
    "build",
    [
        pytest.param(lambda: GazeSamples([0, 1], [1.0], [1.0, 2], [1, 1]), id="gaze-x"),
        pytest.param(lambda: GazeSamples([0, 1], [1.0, 2], [1.0, 2], [1, 1], {"e": [1]}), id="gaze-extra"),
        pytest.param(lambda: GazeSamples([[0, 1]], [1.0, 2], [1.0, 2], [1, 1]), id="gaze-2d"),
        pytest.param(lambda: Fixations([0.0], [1.0, 2.0], [0.0], [0.0]), id="fixations"),
        pytest.param(lambda: KeypointTracks([0.0, 1.0], ["a"], [0.0, 1.0], [0.0, 1.0]), id="keypoints"),
        pytest.param(lambda: SampleEvents([0.0, 1.0], ["fixation"]), id="events"),
        pytest.param(lambda: JoystickLog([0.0], [0.0], [0.0], [1.5]), id="joystick-mode"),
        pytest.param(lambda: RobotLog([0.0, 1.0], np.zeros((2, 5)), np.zeros((2, 3)), np.zeros((2, 4))), id="robot-q"),
    ],
)
def test_inconsistent_containers_are_rejected(build):
    with pytest.raises(ValueError):
        build()


def test_fixations_duration_and_empty():
    f = Fixations([0.0, 1.0], [0.5, 1.25], [1, 2], [3, 4])
    np.testing.assert_allclose(f.duration_s, [0.5, 0.25])
    assert len(Fixations.empty()) == 0


def test_keypoint_names_in_first_appearance_order_and_tracks_sorted():
    kp = KeypointTracks([0.2, 0.0, 0.1, 0.0], ["b", "a", "b", "b"], [1.0, 2, 3, 4], [5.0, 6, 7, 8])
    assert kp.names == ["b", "a"]
    t, xy = kp.track("b")
    assert t.tolist() == [0.0, 0.1, 0.2]
    assert xy[:, 0].tolist() == [4.0, 3.0, 1.0]
    t, xy = kp.track("zzz")
    assert t.shape == (0,) and xy.shape == (0, 2)


def test_joystick_and_robot_shapes():
    j = JoystickLog([0.0, 0.1], [0.5, -0.5], [0.0, 1.0], [0.0, 2.0])
    assert j.mode.dtype == np.int64 and j.mode.tolist() == [0, 2]
    r = RobotLog([0.0], np.arange(6.0), [1.0, 2, 3], [0, 0, 0, 1.0])
    assert r.q_rad.shape == (1, 6) and r.ee_pos_m.shape == (1, 3) and r.ee_quat_xyzw.shape == (1, 4)


def test_error_message_names_file_row_column():
    e = GazeassistError("bad value", file="g.csv", row=3, column="x_px")
    assert str(e) == "g.csv, row 3, column 'x_px': bad value"
    assert (e.file, e.row, e.column, e.reason) == ("g.csv", 3, "x_px", "bad value")
    assert str(GazeassistError("plain")) == "plain"
    assert str(GazeassistError("no row", file="f.json")) == "f.json: no row"
    assert isinstance(e, ValueError)


def test_sample_events_keep_a_numpy_string_array_and_convert_object_arrays_in_one_go():
    t = np.arange(6) / 120.0
    u = np.array(["fixation", "saccade", "noise", "fixation", "pso", "blink"])
    ev = SampleEvents(t, u)
    assert ev.event is u  # already what the container holds: no element-wise copy
    obj = u.astype(object)  # as pandas hands columns over
    ev = SampleEvents(t, obj)
    assert ev.event.dtype.kind == "U" and ev.event.tolist() == u.tolist()
    # Other inputs keep their old meaning: str() of each element.
    assert SampleEvents(t[:3], ["fixation", None, 1]).event.tolist() == ["fixation", "None", "1"]
    assert SampleEvents(t[:1], np.array([b"noise"])).event.tolist() == ["noise"]
    kp = KeypointTracks(t[:2], np.array(["cup", "fork"]), [0.0, 1.0], [0.0, 1.0])
    assert kp.name.dtype.kind == "U" and kp.names == ["cup", "fork"]
    with pytest.raises(ValueError, match="one-dimensional"):
        SampleEvents(t[:2], np.array([["a", "b"]]))


def test_robot_log_names_a_column_of_the_wrong_shape():
    with pytest.raises(ValueError, match=r"robot: column 'ee_pos_m' has shape \(2, 2\), expected \(2, 3\)"):
        RobotLog([0.0, 1.0], np.zeros((2, 6)), np.zeros((2, 2)), np.tile([0, 0, 0, 1.0], (2, 1)))
