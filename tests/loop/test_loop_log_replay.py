"""The loop's log tables, the replay's control steps and log-free replay, and the gaze
pipeline's input guards (parts the closed-loop tests reach only indirectly; mutation round 2)."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.types import GazeSamples, JoystickLog, KeypointTracks, RobotLog
from gazeassist.loop.gaze_pipeline import KeypointStore, make_executor
from gazeassist.loop.log import LoopLog
from gazeassist.loop.replay import control_steps, replay_beliefs

CAM = CameraModel.pinhole(640, 480, 500.0)


def test_labeled_fixations_table_by_hand():
    log = LoopLog(["g0", "g1"])
    log.fixations = [
        {"start_s": 0.1, "end_s": 0.4, "x_px": 10.0, "y_px": 20.0, "label": "a", "p": {"a": 0.9, "b": 0.1}},
        {"start_s": 0.5, "end_s": 0.6, "x_px": 30.0, "y_px": 40.0, "label": "none", "p": {"a": 0.2}},
    ]
    f = log.labeled_fixations(["a", "b"])
    np.testing.assert_array_equal(f.start_s, [0.1, 0.5])
    np.testing.assert_array_equal(f.end_s, [0.4, 0.6])
    np.testing.assert_array_equal(f.x_px, [10.0, 30.0])
    np.testing.assert_array_equal(f.y_px, [20.0, 40.0])
    assert f.extra["label"].tolist() == ["a", "none"]
    np.testing.assert_array_equal(f.extra["p_a"], [0.9, 0.2])
    np.testing.assert_array_equal(f.extra["p_b"], [0.1, 0.0])  # a keypoint the labeler did not report: 0
    np.testing.assert_allclose(f.extra["duration_s"], [0.3, 0.1], atol=1e-15)
    empty = LoopLog(["g0"]).labeled_fixations(["a"])
    assert len(empty) == 0 and len(empty.extra["duration_s"]) == 0 and len(empty.extra["p_a"]) == 0


def _logs(n, done=None, dt_robot=0.0):
    t = np.arange(n) * 0.01
    extra = {} if done is None else {"done": np.asarray(done)}
    js = JoystickLog(t, np.zeros(n), np.zeros(n), np.zeros(n, dtype=int), extra)
    rb = RobotLog(t + dt_robot, np.zeros((n, 6)), np.tile([0.0, -0.3, 0.25], (n, 1)), np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))
    return js, rb


def test_control_steps_leave_out_the_final_row_and_the_rows_after_done():
    assert control_steps(*_logs(0)).tolist() == []
    assert control_steps(*_logs(1)).tolist() == [0]  # a one-row log: that row
    assert control_steps(*_logs(2)).tolist() == [0]
    assert control_steps(*_logs(5)).tolist() == [0, 1, 2, 3]
    assert control_steps(*_logs(6, done=[0, 0, 0, 1, 1, 1])).tolist() == [0, 1, 2]
    # clocks a little apart (float32 logs, < 1 µs) are the same steps; 10 µs apart are not
    assert control_steps(*_logs(5, dt_robot=5e-7)).tolist() == [0, 1, 2, 3]
    with pytest.raises(GazeassistError, match="not on the same control steps") as e:
        control_steps(*_logs(5, dt_robot=1e-5))
    assert e.value.column == "timestamp_s"


def _goals():
    return GoalSet([Goal(f"g{i}", np.array([0.1 * i - 0.1, -0.45, 0.08]), np.array([1.0, 0.0, 0.0, 0.0]), keypoint=f"g{i}")
                    for i in range(3)])


def test_a_gaze_only_replay_without_logs_steps_at_the_given_times_with_a_resting_robot():
    from gazeassist.loop import LoopConfig

    t = np.arange(0.0, 1.0, 1 / 120)
    gaze = GazeSamples(t, np.full(len(t), 320.0), np.full(len(t), 240.0), np.ones(len(t)))
    kt = np.arange(0.0, 1.0, 1 / 30)
    kp = KeypointTracks(np.repeat(kt, 3), np.tile(["g0", "g1", "g2"], len(kt)), np.tile([300.0, 320.0, 340.0], len(kt)),
                        np.full(3 * len(kt), 240.0))
    cfg = LoopConfig(sources=("gaze",), belief="gaze")
    times = np.arange(0.0, 0.5, 0.01)
    loop = replay_beliefs(_goals(), joystick=None, robot=None, gaze=gaze, keypoints=kp, camera=CAM, config=cfg,
                          times_s=times, keep_outputs=True)
    assert len(loop.outputs) == len(times) and loop.log.times_s == times.tolist()
    assert loop.safety_counters()["bad_robot"] == 0  # the resting robot state is a valid one
    assert not any("robot_stale" in o.safety.reasons for o in loop.outputs)
    with pytest.raises(GazeassistError, match="give the control-step times"):
        replay_beliefs(_goals(), joystick=None, robot=None, gaze=gaze, keypoints=kp, camera=CAM, config=cfg)


def test_absurd_pixels_become_lost_samples_on_both_axes():
    from gazeassist.loop.gaze_pipeline import GazePipeline
    from gazeassist.loop.assist_loop import default_gaze_model

    pipe = GazePipeline(_goals(), CAM, ["g0", "g1", "g2"], default_gaze_model())
    pipe.add_gaze(np.array([0.0, 0.01, 0.02]), np.array([100.0, 1e8, 100.0]), np.array([100.0, 100.0, -1e9]), np.ones(3))
    x, y = pipe._g_x[-1], pipe._g_y[-1]  # what the detector will be fed
    assert np.isnan(x[1]) and np.isnan(y[1]) and np.isnan(x[2]) and np.isnan(y[2])
    assert x[0] == 100.0 and y[0] == 100.0 and pipe.n_rejected_samples == 0


def test_keypoint_pixels_of_a_billion_are_rejected():
    store = KeypointStore(["a"])
    store.add([0.0, 0.1, 0.2], ["a", "a", "a"], [1e9, 5.0, -1e9], [1.0, 1e9, 1.0])
    assert store.n_rejected == 3  # |x| or |y| of 1e9 is not a pixel
    assert store.during(0.0, 0.3, 1.0) == {}


def test_unknown_fits_are_named():
    with pytest.raises(GazeassistError, match="fits must be one of") as e:
        make_executor("magic")
    assert e.value.column == "fits"
    assert make_executor("inline") is None


def test_belief_frame_by_hand():
    log = LoopLog(["g0", "g1"])
    log.times_s = [0.0, 0.01]
    log.beliefs["fused"] = [np.array([0.5, 0.5]), np.array([0.7, 0.3])]
    f = log.frame("fused")
    assert list(f.columns) == ["timestamp_s", "p_g0", "p_g1"]
    np.testing.assert_array_equal(f.to_numpy(), [[0.0, 0.5, 0.5], [0.01, 0.7, 0.3]])


def test_replay_checks_name_their_column_and_pass_the_obstacles_on():
    from gazeassist.base.obstacles import BoxObstacle
    from gazeassist.loop import LoopConfig, ObstacleConfig

    with pytest.raises(GazeassistError, match="the joystick belief needs the joystick and robot logs") as e:
        replay_beliefs(_goals(), joystick=None, robot=None, config=LoopConfig(sources=("joystick",), belief="joystick"))
    assert e.value.column == "joystick"
    with pytest.raises(GazeassistError, match="the gaze belief needs") as e:
        replay_beliefs(_goals(), joystick=None, robot=None, config=LoopConfig(sources=("gaze",), belief="gaze"))
    assert e.value.column == "gaze"
    js, rb = _logs(5)
    box = BoxObstacle("cup", np.array([0.0, -0.3, 0.2]), np.array([0.04, 0.04, 0.04]))
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="distance"))
    loop = replay_beliefs(_goals(), joystick=js, robot=rb, config=cfg, obstacles=[box], keep_outputs=True)
    assert loop.obstacles == [box]
    # the tool at (0, -0.3, 0.25): 0.03 m above the box, concern 1 - 0.03 / 0.15
    assert [o.concern for o in loop.outputs] == [{"cup": pytest.approx(0.8, abs=1e-12)}] * 4


def test_robot_state_keeps_the_joint_angles():
    from gazeassist.loop.replay import robot_state

    q = np.arange(6, dtype=float)
    s = robot_state(1.5, [0.0, -0.3, 0.25], [0.0, 0.0, 0.0, 1.0], q)
    assert s.t_s == 1.5 and s.q_rad is q
    np.testing.assert_array_equal(s.position_m, [0.0, -0.3, 0.25])
    assert robot_state(0.0, [0, 0, 0], [0, 0, 0, 1]).q_rad is None


def test_a_joystick_replay_with_a_gaze_concern_and_no_gaze_log_has_no_concern():
    from gazeassist.base.obstacles import BoxObstacle
    from gazeassist.loop import LoopConfig, ObstacleConfig

    js, rb = _logs(5)
    box = BoxObstacle("cup", np.array([0.0, -0.3, 0.2]), np.array([0.04, 0.04, 0.04]))
    cfg = LoopConfig(sources=("joystick",), belief="joystick", obstacle=ObstacleConfig(concern="gaze"))
    loop = replay_beliefs(_goals(), joystick=js, robot=rb, camera=CAM, keypoint_names=["g0", "g1", "g2", "cup"], config=cfg,
                          obstacles=[box], keep_outputs=True)
    assert loop.gaze is not None and loop.gaze.last_sample_t_s is None  # no gaze was pushed
    assert [o.concern for o in loop.outputs] == [{"cup": 0.0}] * 4  # no fixations: no concern
