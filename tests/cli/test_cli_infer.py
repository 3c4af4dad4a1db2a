"""``gazeassist infer`` and ``gazeassist study`` through the real CLI: outputs and user errors (exit 2)."""

from __future__ import annotations

import json
import shutil

import pytest

from gazeassist.io import read_table

from cli_testutil import assert_user_error, run_gazeassist


def run(*args: str):
    return run_gazeassist(*args, timeout_s=300)  # infer and study simulate and analyse first


@pytest.fixture(scope="module")
def trial_dir(tmp_path_factory):
    from gazeassist.sim.trial import TrialConfig, run_trial

    folder = tmp_path_factory.mktemp("infer") / "trial"
    run_trial(TrialConfig(seed=7)).save(folder)
    return folder


def _copy(trial_dir, tmp_path):
    dst = tmp_path / "t"
    shutil.copytree(trial_dir, dst)
    return dst


def test_infer_writes_one_row_per_control_step(trial_dir, tmp_path):
    out = tmp_path / "belief.csv"
    proc = run("infer", str(trial_dir), "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    b = read_table(out, ("timestamp_s", "p_morsel_0", "p_morsel_1", "p_morsel_2"))
    js = read_table(trial_dir / "joystick.csv", ("timestamp_s", "done"))
    assert len(b) == int((js["done"].iloc[:-1] == 0).sum())
    assert (b.filter(regex="^p_").sum(axis=1) - 1).abs().max() < 1e-9
    info = json.loads((trial_dir / "trial.json").read_text())
    # by the end the belief favours the goal the user wanted (joystick + gaze)
    assert b[f"p_{info['final_goal']}"].iloc[-1] == b.filter(regex="^p_").iloc[-1].max()
    proc = run("infer", str(trial_dir), "--sources", "joystick", "-o", str(tmp_path / "j.csv"))
    assert proc.returncode == 0, proc.stderr


def test_goal_keypoint_missing_from_keypoints(trial_dir, tmp_path):
    t = _copy(trial_dir, tmp_path)
    goals = json.loads((t / "goals.json").read_text())
    goals["morsel_1"]["keypoint"] = "spoon"
    (t / "goals.json").write_text(json.dumps(goals))
    assert_user_error(run("infer", str(t), "-o", str(tmp_path / "b.csv")), "goals.json", "morsel_1.keypoint", "spoon")


def test_goal_without_poses(trial_dir, tmp_path):
    t = _copy(trial_dir, tmp_path)
    goals = json.loads((t / "goals.json").read_text())
    goals["morsel_2"]["poses"] = []
    (t / "goals.json").write_text(json.dumps(goals))
    assert_user_error(run("infer", str(t), "-o", str(tmp_path / "b.csv")), "goals.json", "morsel_2.poses")


@pytest.mark.parametrize(("missing", "sources"), [("joystick.csv", "joystick"), ("robot.csv", "joystick,gaze"),
                                                   ("keypoints.csv", "gaze")])
def test_sources_need_their_logs(trial_dir, tmp_path, missing, sources):
    t = _copy(trial_dir, tmp_path)
    (t / missing).unlink()
    assert_user_error(run("infer", str(t), "--sources", sources, "-o", str(tmp_path / "b.csv")), missing)


def test_hmm_file_of_another_goal_set(trial_dir, tmp_path):
    import numpy as np

    from gazeassist.intent.gaze_hmm import HMMGazeGoalModel

    m = HMMGazeGoalModel(n_states=1, tie_goals=False)
    uniform = {"startprob": [1.0], "transmat": [[1.0]], "emissionprob": [list(np.full(m.n_symbols, 1.0 / m.n_symbols))]}
    m.params_ = {"apple": uniform, "pear": uniform}
    m.n_states_ = 1
    path = tmp_path / "hmm.json"
    m.save(path)
    assert_user_error(run("infer", str(trial_dir), "--gaze-model", "hmm", "--model-file", str(path), "-o", str(tmp_path / "b.csv")),
                      "hmm.json", "morsel_0")


def test_bad_sources_and_model_kind(trial_dir, tmp_path):
    assert_user_error(run("infer", str(trial_dir), "--sources", "eeg", "-o", str(tmp_path / "b.csv")), "--sources")
    assert_user_error(run("infer", str(trial_dir), "--gaze-model", "hmm", "-o", str(tmp_path / "b.csv")), "--model-file")


def test_study_command_writes_metrics_trials_and_report(tmp_path):
    out = tmp_path / "study"
    proc = run("study", "--users", "1", "--trials", "1", "--conditions", "teleoperation,joystick", "--no-control",
               "--train-users", "1", "--train-trials", "1", "--workers", "1", "-o", str(out))
    assert proc.returncode == 0, proc.stderr
    m = json.loads((out / "metrics.json").read_text())
    assert set(m["conditions"]) == {"teleoperation", "joystick"}
    assert m["conditions"]["joystick"]["n_trials"] == 1
    assert (out / "trials.csv").exists() and (out / "report.html").exists()
    assert "Goal-assistance study" in (out / "report.html").read_text()


def test_study_bad_condition_and_level(tmp_path):
    assert_user_error(run("study", "--conditions", "teleoperation,telepathy", "-o", str(tmp_path)), "telepathy")
    assert_user_error(run("study", "--gaze-informativeness", "2", "-o", str(tmp_path)), "informativeness")
