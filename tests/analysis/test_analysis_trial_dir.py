"""Glance statistics of simulated trial folders: from the simulator's truth and from detection + labeling."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from gazeassist.analysis.trial_dir import analyze_trial_dir
from gazeassist.base.errors import GazeassistError
from gazeassist.cli import main


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    from gazeassist.sim import TrialConfig, run_trial

    return run_trial(TrialConfig(seed=5, trial_id="glances")).save(tmp_path_factory.mktemp("trial"))


def test_truth_and_detected_fixations_give_comparable_statistics(trial):
    truth, used = analyze_trial_dir(trial, source="truth")
    assert used == "truth" and truth.summary["n_fixations"] > 10
    ft = pd.read_csv(trial / "fixations_truth.csv")
    # the simulator's own share of tool fixations is what the analysis counts from its truth
    assert truth.summary["tool_share"] == pytest.approx(ft["target"].isin(["end_effector", "fork_tip"]).mean())
    det, used = analyze_trial_dir(trial, source="auto")
    assert used == "detect"
    assert abs(det.summary["tool_share"] - truth.summary["tool_share"]) < 0.25
    assert det.summary["goal"] == json.loads((trial / "trial.json").read_text())["final_goal"]


def test_labeled_file_is_used_when_present(trial, tmp_path):
    import shutil

    folder = tmp_path / "t"
    shutil.copytree(trial, folder)
    pd.DataFrame({"start_s": [0.1, 0.5, 0.9], "end_s": [0.4, 0.8, 1.2], "x_px": [0.0] * 3, "y_px": [0.0] * 3,
                  "label": ["fork_tip", "morsel_0", "fork_tip"]}).to_csv(folder / "labeled.csv", index=False)
    res, used = analyze_trial_dir(folder, goal="morsel_0")
    assert used == "labeled" and res.summary["n_fixations"] == 3 and res.summary["n_planning"] == 1


def test_unknown_source_and_goal_are_user_errors(trial, tmp_path):
    with pytest.raises(GazeassistError, match="fixation source"):
        analyze_trial_dir(trial, source="magic")
    (tmp_path / "x").mkdir()
    for name in ("joystick.csv", "robot.csv", "fixations_truth.csv"):
        (tmp_path / "x" / name).write_bytes((trial / name).read_bytes())
    with pytest.raises(GazeassistError, match="goal"):
        analyze_trial_dir(tmp_path / "x", source="truth")


def test_cli_writes_tables_json_and_plots(trial, tmp_path):
    out = tmp_path / "an"
    try:
        main(["analyze", str(trial), str(trial), "-o", str(out), "--fixations", "truth"])
    except SystemExit as exc:
        assert not exc.code
    for name in ("glances.csv", "segments.csv", "modes.csv", "summary.json", "modes.png"):
        assert (out / name).exists(), name
    assert len(list(out.glob("timeline_*.png"))) == 2
    s = json.loads((out / "summary.json").read_text())
    assert s["pooled"]["n_trials"] == 2 and s["pooled"]["thesis_tool_share"]["mean"] == 0.681
