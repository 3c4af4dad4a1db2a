"""AssistLoop's beliefs equal the old study ``GoalBeliefTracker``'s on one saved simulated trial.

The old composition (``study/goal_beliefs.GoalBeliefTracker``) is gone; before it was
deleted, a teleoperation trial (seed 5) was saved with the old tracker's replayed beliefs
(``data/old_tracker_trial.npz``: gaze, keypoints, joystick and robot logs, beliefs and
fixation ends; goals and camera beside it). The loop must reproduce them from the same
inputs. Both rebuild the end-effector frame from the tool quaternion, but the old code
multiplied Rotations where the loop passes a quaternion (``RobotState``), so the joystick
twist differs by float rounding: tolerance 1e-12.
"""

from pathlib import Path

import numpy as np

DATA = Path(__file__).with_name("data")


def _inputs():
    from gazeassist.base.types import GazeSamples, JoystickLog, KeypointTracks, RobotLog
    from gazeassist.io.camera_files import load_camera
    from gazeassist.io.goals import read_goals

    d = np.load(DATA / "old_tracker_trial.npz")
    g, k, j, r = d["gaze"], d["kp"], d["joystick"], d["robot"]
    kn = [str(n) for n in d["kp_names"]]
    gaze = GazeSamples(g[:, 0], g[:, 1], g[:, 2], g[:, 3])
    kp = KeypointTracks(k[:, 0], np.array([kn[int(i)] for i in k[:, 1]], dtype=object), k[:, 2], k[:, 3])
    js = JoystickLog(j[:, 0], j[:, 1], j[:, 2], j[:, 3].astype(int), {"done": j[:, 4].astype(int)})
    rb = RobotLog(r[:, 0], np.zeros((len(r), 6)), r[:, 1:4], r[:, 4:8])
    return d, read_goals(DATA / "old_tracker_goals.json"), load_camera(DATA / "old_tracker_camera.json"), gaze, kp, js, rb


def test_loop_replay_equals_the_old_tracker():
    from gazeassist.intent.gaze_constant import ConstantGazeGoalModel
    from gazeassist.loop import LoopConfig
    from gazeassist.loop.replay import replay_beliefs

    old, goals, camera, gaze, kp, js, rb = _inputs()

    def replay(config):
        return replay_beliefs(goals, joystick=js, robot=rb, gaze=gaze, keypoints=kp, camera=camera,
                              keypoint_names=[str(n) for n in old["keypoint_names"]], config=config,
                              gaze_model=ConstantGazeGoalModel(alpha=3.0))

    # the old tracker's labeler had no per-keypoint biases and first fitted at 20 fixations
    # (labeling.hmm's KEYPOINT_BIAS_PSEUDO and CALIBRATION_FIXATIONS came later): so here
    old_labeler = {"keypoint_bias_pseudo": None, "calibration_fixations": 20}
    loop = replay(LoopConfig(labeler_params=old_labeler))
    np.testing.assert_array_equal(np.asarray(loop.log.times_s), old["times_s"])
    assert len(loop.log.fixations) == len(old["fix_end_s"]) > 3
    np.testing.assert_array_equal([f["end_s"] for f in loop.log.fixations], old["fix_end_s"])
    for name in ("joystick", "gaze", "fused"):
        np.testing.assert_allclose(np.asarray(loop.log.beliefs[name]), old["b_" + name], rtol=0, atol=1e-12)
    # the trial is informative: gaze moved the fused belief away from the joystick's
    assert np.max(np.abs(old["b_fused"] - old["b_joystick"])) > 0.05
    # with the biases (the default) the same fixations get labels a hair apart: beliefs within 1e-9
    biased = replay(LoopConfig(labeler_params={"calibration_fixations": 20}))
    for name in ("gaze", "fused"):
        np.testing.assert_allclose(np.asarray(biased.log.beliefs[name]), old["b_" + name], rtol=0, atol=1e-9)
