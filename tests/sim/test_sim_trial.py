"""A simulated trial end to end: outcome, rates, determinism, canonical files read back."""

import json

import numpy as np
import pytest

from gazeassist.io import load_camera, read_gaze, read_joystick, read_keypoints, read_robot, read_table
from gazeassist.sim.eyetracker import TrackerParams
from gazeassist.sim.trial import TRIAL_FILES, TeleopPolicy, TrialConfig, load_trial, run_trial
from gazeassist.sim.user import UserParams


@pytest.fixture(scope="module")
def trial():
    return run_trial(TrialConfig(seed=3, trial_id="t3"))


def test_trial_reaches_the_goal_and_logs_at_the_right_rates(trial):
    info = trial.info
    assert info["success"] and not info["gave_up"]
    assert info["done_pos_error_m"] <= 0.01 and info["done_ang_error_rad"] <= np.pi / 48
    assert 3.0 < info["completion_time_s"] < info["user"]["patience_s"]
    assert info["n_mode_switches"] >= 2  # the fork-down goal needs translation and rotation
    assert 0 in set(trial.joystick.mode) and set(trial.joystick.mode) & {1, 2}
    dur = info["duration_s"]
    assert len(trial.gaze) == pytest.approx(dur * 120, abs=3)
    assert np.allclose(np.diff(trial.gaze.timestamp_s), 1 / 120)
    assert len(trial.joystick) == pytest.approx(dur * 100, abs=3)
    assert len(trial.robot) == len(trial.joystick)
    frames = np.unique(trial.keypoints.timestamp_s)
    assert len(frames) == pytest.approx(dur * 30, abs=2)
    # the mode switches the user counted are the mode changes in the log
    assert np.count_nonzero(np.diff(trial.joystick.mode)) == info["n_mode_switches"]
    # the robot log follows the fork tip to the goal
    goal = np.array(info["morsels_m"][info["final_goal"]])
    i_done = np.searchsorted(trial.robot.timestamp_s, info["completion_time_s"])
    assert np.linalg.norm(trial.robot.ee_pos_m[i_done] - goal) < 0.012


def test_ground_truth_lines_up_with_gaze(trial):
    gt = trial.ground_truth
    assert len(gt) == len(trial.gaze)
    np.testing.assert_array_equal(gt["timestamp_s"].to_numpy(), trial.gaze.timestamp_s)
    assert set(gt["event"]) <= {"fixation", "pursuit", "saccade", "blink"}
    assert {"fixation", "saccade"} <= set(gt["event"])
    lost = trial.gaze.lost
    assert lost.sum() == trial.info["n_gaze_lost"]
    assert (gt["event"].to_numpy()[lost] == "blink").mean() > 0.5  # most losses are blinks
    # measured gaze sits within a few degrees (offset + noise) of the true pixel
    ok = ~lost & (gt["low_confidence"].to_numpy() == 0)
    d = np.hypot(trial.gaze.x_px[ok] - gt["true_x_px"].to_numpy()[ok], trial.gaze.y_px[ok] - gt["true_y_px"].to_numpy()[ok])
    assert np.median(d) < 6.0 * 830 * np.pi / 180  # < 6 deg at fx = 830 px
    # fixation ids point into the truth table
    ft = trial.fixations_truth
    ids = gt["fixation_id"].to_numpy()
    assert ids.max() < len(ft) and set(ft["target"]) >= {"fork_tip", trial.info["goal"]}


def test_same_seed_same_trial(trial):
    again = run_trial(TrialConfig(seed=3, trial_id="t3"))
    np.testing.assert_array_equal(again.gaze.x_px, trial.gaze.x_px)
    np.testing.assert_array_equal(again.robot.q_rad, trial.robot.q_rad)
    np.testing.assert_array_equal(again.keypoints.x_px, trial.keypoints.x_px)
    assert again.info == trial.info
    other = run_trial(TrialConfig(seed=4, user=UserParams(patience_s=3.0)))
    assert other.info["gave_up"] and not other.info["success"]


def test_canonical_files_read_back_with_the_io_readers(trial, tmp_path):
    folder = trial.save(tmp_path / "trial")
    for name in TRIAL_FILES.values():
        assert (folder / name).exists(), name
    with pytest.warns(Warning):  # blinks and dropouts are lost samples: counted, kept
        gaze = read_gaze(folder / "gaze.csv")
    np.testing.assert_allclose(gaze.x_px, trial.gaze.x_px, equal_nan=True)
    kp = read_keypoints(folder / "keypoints.csv")
    assert len(kp) == len(trial.keypoints) and set(kp.names) == set(trial.keypoints.names)
    js = read_joystick(folder / "joystick.csv")
    np.testing.assert_array_equal(js.mode, trial.joystick.mode)
    rb = read_robot(folder / "robot.csv")
    np.testing.assert_allclose(rb.ee_pos_m, trial.robot.ee_pos_m)
    cam = load_camera(folder / "camera.json")
    np.testing.assert_allclose(cam.K, trial.camera.K)
    gt = read_table(folder / "ground_truth.csv", ("timestamp_s", "target", "event"))
    assert list(gt["event"]) == list(trial.ground_truth["event"])
    info = json.loads((folder / "trial.json").read_text())
    assert info["seed"] == 3 and info["goal"] == trial.info["goal"] and info["success"] is True
    back = load_trial(folder)
    assert back.info == info and len(back.gaze) == len(trial.gaze)


def test_policy_plugs_in_and_sees_the_streams():
    class Halved(TeleopPolicy):
        name = "halved"

        def __init__(self):
            self.seen_gaze = 0

        def twist(self, user_input, state, world, streams):
            self.seen_gaze = len(streams.gaze_t)
            return 0.5 * super().twist(user_input, state, world, streams)

    pol = Halved()
    r = run_trial(TrialConfig(seed=3, user=UserParams(patience_s=6.0)), policy=pol)
    assert r.info["policy"] == "halved"
    assert pol.seen_gaze > 0
    perfect = TrackerParams(noise_deg=0.0, offset_deg=0.0, shift_px=0.0, eye_offset_m=(0.0, 0.0, 0.0),
                            drift_deg_per_min=0.0, blink_rate_hz=0.0,
                            lowconf_rate_hz=0.0, dropout_prob=0.0)
    r2 = run_trial(TrialConfig(seed=3, tracker=perfect, user=UserParams(patience_s=4.0)))
    np.testing.assert_allclose(r2.gaze.x_px, r2.ground_truth["true_x_px"], atol=1e-6)


def test_logged_tool_orientation_matches_the_world(trial):
    """The log's batched kinematic quaternions agree with the MuJoCo world's tool frame."""
    from scipy.spatial.transform import Rotation

    from gazeassist.sim.scenario import load_scenario
    from gazeassist.sim.world import EatingWorld

    world = EatingWorld(load_scenario("default"), seed=3)
    for i in (0, len(trial.robot) // 2, len(trial.robot) - 1):
        world.set_q(trial.robot.q_rad[i])
        pos, rot = world.tool_pose()
        np.testing.assert_allclose(pos, trial.robot.ee_pos_m[i], atol=1e-9)
        diff = (Rotation.from_quat(trial.robot.ee_quat_xyzw[i]).inv() * rot).magnitude()
        assert diff < 1e-6


def test_goals_json_is_written_and_read_back(trial, tmp_path):
    from gazeassist.base.errors import DataWarning, GazeassistError

    assert trial.goals is not None and trial.goals.names == ["morsel_0", "morsel_1", "morsel_2"]
    folder = trial.save(tmp_path / "trial")
    assert load_trial(folder).goals == trial.goals
    # a folder from before goals.json: goals rebuilt from trial.json, with a warning
    (folder / TRIAL_FILES["goals"]).unlink()
    with pytest.warns(DataWarning, match="no goals.json"):
        old = load_trial(folder)
    for g, h in zip(old.goals, trial.goals):
        assert g.name == h.name and g.keypoint == h.keypoint
        np.testing.assert_allclose(g.positions_m, h.positions_m)
        np.testing.assert_allclose(np.abs(g.rotations_xyzw @ h.rotations_xyzw.T), 1.0)
    info = json.loads((folder / "trial.json").read_text())
    del info["morsels_m"]
    (folder / "trial.json").write_text(json.dumps(info))
    with pytest.raises(GazeassistError, match="no goals.json") as e:
        load_trial(folder)
    assert e.value.file.endswith("goals.json")
