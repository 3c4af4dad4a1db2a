"""``gazeassist score``: reproduces the study's labeling figure from a saved demo-like folder; errors exit 2."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from gazeassist.cli._app import app
import gazeassist.cli  # noqa: F401  (registers the commands)
from gazeassist.study import StudyConfig, run_study

runner = CliRunner()


@pytest.fixture(scope="module")
def demo_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    study = run_study(StudyConfig(n_users=1, n_trials=2, seed=3))
    study.save(out)
    return out, study


def test_score_reproduces_the_study_table(demo_folder):
    out, study = demo_folder
    trials = sorted((out / "trials").iterdir())
    assert len(trials) == 2
    res = runner.invoke(app, ["score", *map(str, trials), "--json", str(out / "score.json")], env={"COLUMNS": "200"})
    assert res.exit_code == 0, res.output
    doc = json.loads((out / "score.json").read_text())
    table = study.table.set_index("trial_id")
    for t in doc["trials"]:
        row = table.loc[t["name"]]
        assert t["labels"]["n_fixations"] == row["detected_n_fixations"]
        assert t["labels"]["accuracy"] == pytest.approx(row["label_accuracy"], abs=1e-12)
        assert t["labels"]["accuracy_tool_merged"] == pytest.approx(row["label_accuracy_tool_merged"], abs=1e-12)
        assert t["labels"]["tool_share_labels"] == pytest.approx(row["detected_tool_share"], abs=1e-12)
        assert t["events"]["fixation_agreement"] == pytest.approx(row["event_agreement"], abs=1e-12)
    # pooled over the trials = the study's summary (fixation-weighted)
    s = study.summary["overall"]
    assert doc["pooled"]["labels"]["accuracy"] == pytest.approx(s["label_accuracy"], abs=1e-12)
    assert doc["pooled"]["labels"]["accuracy_tool_merged"] == pytest.approx(s["label_accuracy_tool_merged"], abs=1e-12)
    assert "Fixation labels" in res.output and "kappa" in res.output


def test_score_with_an_external_reference_and_only_events(demo_folder, tmp_path):
    out, _ = demo_folder
    trial = sorted((out / "trials").iterdir())[0]
    import pandas as pd

    gt = pd.read_csv(trial / "ground_truth.csv", keep_default_na=False)
    gt[["timestamp_s", "target", "event"]].to_csv(tmp_path / "coded.csv", index=False)
    res = runner.invoke(app, ["score", str(trial), "--reference", str(tmp_path / "coded.csv"), "--events", "events.csv",
                              "--json", str(tmp_path / "s.json")])
    assert res.exit_code == 0, res.output
    doc = json.loads((tmp_path / "s.json").read_text())
    k = doc["pooled"]["events"]["kappa"]
    assert 0.0 < k["saccade"] <= 1.0 and np.isfinite(k["fixation_or_pursuit"])


@pytest.mark.parametrize(
    "make, needles",
    [
        pytest.param(lambda d: None, ["ground_truth.csv", "no reference"], id="no-ground-truth"),
        pytest.param(lambda d: (d / "ground_truth.csv").write_text("timestamp_s,label\n0,a\n"), ["ground_truth.csv", "'target'"], id="missing-column"),
        pytest.param(lambda d: (d / "ground_truth.csv").write_text("timestamp_s,target\n0,a\n"), ["nothing to score"], id="nothing-to-score"),
        pytest.param(lambda d: ((d / "ground_truth.csv").write_text("timestamp_s,target\n0,a\n"),
                                (d / "fixations_labeled.csv").write_text("start_s,end_s,x_px,y_px\n0,0.1,1,1\n")),
                     ["fixations_labeled.csv", "'label'"], id="labels-without-label-column"),
    ],
)
def test_errors_exit_2_naming_file_and_column(tmp_path, make, needles):
    make(tmp_path)
    res = runner.invoke(app, ["score", str(tmp_path)])
    assert res.exit_code != 0
    from gazeassist.base.errors import GazeassistError

    assert isinstance(res.exception, GazeassistError)
    for n in needles:
        assert n in str(res.exception), (n, str(res.exception))


def test_user_error_exits_2_in_a_real_process(tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, COLUMNS="400")
    proc = subprocess.run([sys.executable, "-m", "gazeassist", "score", str(tmp_path)], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "ground_truth.csv" in errors[0]
