"""``gazeassist study-protocol``: the protocol's runs read back from real study folders, side by side."""

import json
import shutil

import pandas as pd
from typer.testing import CliRunner

from gazeassist.cli import app

runner = CliRunner()


def test_runs_are_laid_out_with_the_mismatch_control_and_counted_per_generator(tmp_path):
    from gazeassist.study.goal_beliefs import default_gaze_model
    from gazeassist.study.goal_study import GoalStudyConfig, run_goal_study

    a = tmp_path / "taskstate_1"
    cfg = GoalStudyConfig(n_users=1, n_trials=1, conditions=("teleoperation",), trust="none", mismatch=(0.0,),
                          mismatch_conditions=("teleoperation",), seed=1)
    run_goal_study(cfg, gaze_model=default_gaze_model(), workers=1).save(a)
    # a second run folder: the same metrics under another seed (the command only reads metrics.json)
    b = tmp_path / "taskstate_2"
    shutil.copytree(a, b)
    doc = json.loads((b / "metrics.json").read_text())
    doc["config"]["seed"] = 2
    (b / "metrics.json").write_text(json.dumps(doc))
    res = runner.invoke(app, ["study-protocol", str(a), str(b), "-o", str(tmp_path / "rows.csv")], env={"COLUMNS": "400"})
    assert res.exit_code == 0, res.output
    rows = pd.read_csv(tmp_path / "rows.csv")
    assert list(rows["seed"]) == [1, 2]
    m = json.loads((a / "metrics.json").read_text())
    harm = m["mismatch"]["0"]["no_harm"]["trusted"]["fused_minus_joystick"]
    assert rows["mismatch_0_trusted_fused_minus_joy"].iloc[0] == harm
    assert f"{harm:+.3f}" in res.output
    joy = m["conditions"]["teleoperation"]["joystick_log_loss_integral_time"]
    assert f"{joy:.3f}" in res.output
    ok = sum(bool(m["mismatch"]["0"]["no_harm"]["trusted"]["holds"]) for _ in range(2))
    assert f"{ok}/2" in res.output


def test_a_folder_without_metrics_is_named(tmp_path):
    res = runner.invoke(app, ["study-protocol", str(tmp_path)])
    assert res.exit_code != 0
    assert "metrics.json" in str(res.exception) or "metrics.json" in res.output
