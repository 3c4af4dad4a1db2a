"""AssistLoop's inputs and bookkeeping: keypoint observations, the tracker clock's offset and
its reset on a jump, the safety and bad-input counters, the obstacle state (the parts the
closed-loop tests in test_assist_loop.py do not reach; found by mutation testing)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gazeassist.base.camera import CameraModel
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.obstacles import BoxObstacle
from gazeassist.loop import AssistLoop, JoystickInput, KeypointObservation, LoopConfig, ObstacleConfig, RobotState, SafetyLimits
from gazeassist.loop.safety import SAFETY_REASONS

Q = np.array([0.0, 0.0, 0.0, 1.0])
NOACC = SafetyLimits.load(max_translation_m_s2=0.0, max_rotation_rad_s2=0.0)
CAM = CameraModel.pinhole(640, 480, 500.0)
NAMES = ["g0", "g1", "g2"]


def _goals(n=3):
    return GoalSet([Goal(f"g{i}", np.array([0.1 * i - 0.1, -0.45, 0.08]), np.array([1.0, 0.0, 0.0, 0.0]), keypoint=f"g{i}")
                    for i in range(n)])


def _robot(t, p=(0.0, -0.3, 0.25)):
    return RobotState(t, np.array(p, dtype=float), Q, Q)


def test_keypoint_observations_reach_the_store_one_or_many_and_bad_rows_are_counted():
    loop = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    loop.push_keypoints(KeypointObservation(0.5, ("g0", "g1"), np.array([100.0, 200.0]), np.array([50.0, 60.0])))
    loop.push_keypoints([KeypointObservation(0.6, ("g0",), np.array([101.0]), np.array([51.0])),
                         KeypointObservation(0.7, ("g0", "g2"), np.array([102.0, 300.0]), np.array([52.0, 70.0]))])
    seen = loop.gaze.keypoints.during(0.45, 0.75, 1.0)
    np.testing.assert_array_equal(seen["g0"], [[100.0, 50.0], [101.0, 51.0], [102.0, 52.0]])
    np.testing.assert_array_equal(seen["g1"], [[200.0, 60.0]])
    np.testing.assert_array_equal(seen["g2"], [[300.0, 70.0]])
    assert loop.safety_counters()["bad_keypoints"] == 0
    # frames older than the newest of their name, and a non-finite time, are rejected and counted
    loop.push_keypoints(KeypointObservation(0.2, ("g0", "g1"), np.array([1.0, 2.0]), np.array([1.0, 2.0])))
    loop.push_keypoint_rows(np.array([np.inf]), ["g2"], np.array([5.0]), np.array([5.0]))
    assert loop.safety_counters()["bad_keypoints"] == 3
    assert len(loop.gaze.keypoints.during(0.0, 0.75, 1.0)["g0"]) == 3
    # without gaze (and no gaze concern) there is no store: keypoints are ignored
    joy = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC))
    joy.push_keypoints(KeypointObservation(0.5, ("g0",), np.array([1.0]), np.array([1.0])))
    assert joy.gaze is None and joy.safety_counters()["bad_keypoints"] == 0


def test_safety_counters_are_the_envelopes_and_the_loops_bad_inputs():
    loop = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    loop.push_robot(RobotState(0.0, np.array([np.nan, 0.0, 0.0]), Q, Q))  # dropped
    loop.push_robot(_robot(0.0))
    loop.push_joystick(JoystickInput(0.0, np.array([np.nan, 0.0]), 0))  # a stick at rest, counted
    loop.push_gaze(np.array([0.1, 0.05]), np.array([300.0, 300.0]), np.array([200.0, 200.0]), np.ones(2))  # 0.05 late
    for k in range(40):
        loop.step(0.01 * k)
    c = loop.safety_counters()
    assert set(c) == {"steps", *SAFETY_REASONS, "bad_joystick", "bad_robot", "bad_gaze", "bad_keypoints",
                      "tracker_clock_resets"}
    assert c["steps"] == 40
    assert (c["bad_robot"], c["bad_joystick"], c["bad_gaze"], c["bad_keypoints"], c["tracker_clock_resets"]) == (1, 1, 1, 0, 0)
    assert c == {**loop.safety.counters.as_dict(), "bad_joystick": 1, "bad_robot": 1, "bad_gaze": 1, "bad_keypoints": 0,
                 "tracker_clock_resets": 0}
    assert c["deadman"] == 19  # the joystick's last input at 0 s: steps after its 0.2 s timeout


def _offset_loop(**kw):
    cfg = LoopConfig(tracker_clock="offset", detector="ivt", calibration_s=0.7, fits="thread",
                     labeler_params={"calibration_fixations": 7}, safety=NOACC, **kw)
    return AssistLoop(_goals(), CAM, NAMES, cfg)


def _gaze(loop, t, received_s):
    t = np.atleast_1d(np.asarray(t, dtype=float))
    loop.push_gaze(t, np.full(len(t), 320.0), np.full(len(t), 240.0), np.ones(len(t)), received_s=received_s)


def test_tracker_clock_offset_is_the_least_delayed_sample_and_resets_on_a_jump_back():
    loop = _offset_loop()
    try:
        assert math.isnan(loop.tracker_time(0.3))  # no gaze yet: the offset is unknown
        _gaze(loop, [100.0, 100.01], received_s=0.5)
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.01 - 0.5, abs=1e-12)
        _gaze(loop, [100.02], received_s=0.4)  # less delayed: the offset grows
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [100.03], received_s=0.9)  # more delayed: the offset stays
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [100.04], received_s=None)  # no receipt time: no offset update
        _gaze(loop, [100.05], received_s=math.nan)
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        _gaze(loop, [np.nan], received_s=0.0)  # no finite sample time: nothing to learn
        assert loop.tracker_time(1.0) == pytest.approx(1.0 + 100.02 - 0.4, abs=1e-12)
        assert loop.counters["tracker_clock_resets"] == 0
        # a step back of less than a second is a late sample (dropped), not a new clock
        old = loop.gaze
        _gaze(loop, [99.5], received_s=1.0)
        assert loop.gaze is old and loop.counters["tracker_clock_resets"] == 0 and loop.counters["bad_gaze"] == 2
        # strong gaze evidence in the fusion, then the tracker's clock restarts at 5 s
        loop._fused.push_gaze(100.0, np.array([0.98, 0.01, 0.01]))
        assert loop._fused.update(100.1, loop.prior)[0] > 0.9
        _gaze(loop, [5.0], received_s=1.0)
        assert loop.counters["tracker_clock_resets"] == 1
        assert loop.tracker_time(1.0) == pytest.approx(5.0, abs=1e-12)  # a new offset, not the old maximum
        new = loop.gaze
        assert new is not old and new.last_sample_t_s == 5.0
        # the new streams are built as the first ones: same detector, calibration, labeler, model, worker
        assert (new.detector_name, new.calibration_s) == ("ivt", 0.7)
        assert new.labeler._hmm.calibration_fixations == 7
        assert new.gaze_model is loop.gaze_model and new.executor is loop._executor is not None
        assert new.keypoint_names == NAMES
        np.testing.assert_allclose(loop._fused.update(5.1, loop.prior), loop.prior, atol=1e-12)
    finally:
        loop.close()
    # the shared clock ignores receipt times: the offset is 0 throughout
    shared = AssistLoop(_goals(), CAM, NAMES, LoopConfig(safety=NOACC))
    shared.push_gaze(np.array([100.0]), np.array([320.0]), np.array([240.0]), np.ones(1), received_s=0.5)
    shared.push_gaze(np.array([5.0]), np.array([320.0]), np.array([240.0]), np.ones(1), received_s=1.0)
    assert shared.tracker_time(1.0) == 1.0 and shared.counters["tracker_clock_resets"] == 0


def test_obstacle_state_is_the_last_steps_tool_distance_and_clearance():
    box = BoxObstacle("cup", np.array([0.1, -0.3, 0.1]), np.array([0.04, 0.06, 0.1]))
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="distance"), safety=NOACC)
    loop = AssistLoop(_goals(), None, (), cfg, obstacles=[box])
    assert loop.obstacle_state() == {"cup": {"clearance_m": math.inf, "tip_distance_m": math.inf}}  # no step yet
    loop.push_robot(_robot(0.0, (0.0, -0.31, 0.3)))
    loop.push_joystick(JoystickInput(0.0, np.zeros(2), 0))
    loop.step(0.0)
    # the tool at (0, -0.31, 0.3): outside the box by 0.08 in x, inside in y, 0.15 above its top
    d = math.hypot(0.1 - 0.02, 0.3 - 0.15)
    st = loop.obstacle_state()
    assert set(st) == {"cup"}
    assert st["cup"]["tip_distance_m"] == pytest.approx(d, abs=1e-12)
    assert st["cup"]["clearance_m"] == pytest.approx(d, abs=1e-12)  # no arm geometry: the tool point alone
    loop.push_robot(_robot(0.01, (0.1, -0.3, 0.25)))
    loop.step(0.01)
    assert loop.obstacle_state()["cup"]["tip_distance_m"] == pytest.approx(0.10, abs=1e-12)  # right above the top
    # concern "none": no obstacle term and no state, whatever the boxes
    none = AssistLoop(_goals(), None, (), LoopConfig(sources=("joystick",), belief="joystick", safety=NOACC), obstacles=[box])
    assert none.obstacle_state() == {}
