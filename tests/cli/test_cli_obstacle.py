"""``gazeassist obstacle ...``: help, offline inference on a simulated trial, bad input exits 2."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest

from gazeassist.cli import main
from gazeassist.sim import TrialConfig, run_trial
from gazeassist.study.obstacle_policies import ObstaclePolicy
from gazeassist.study.obstacle_study import sample_obstacle_user


@pytest.fixture(scope="module")
def trial_dir(tmp_path_factory):
    u = dataclasses.replace(sample_obstacle_user(np.random.default_rng(1), "u", "linked"), patience_s=6.0)
    res = run_trial(TrialConfig(user=u, seed=2, scenario="precarious"), policy=ObstaclePolicy("distance"))
    return res.save(tmp_path_factory.mktemp("trial") / "t")


def test_infer_writes_concern_and_beta(trial_dir, tmp_path):
    out = tmp_path / "c.csv"
    with pytest.raises(SystemExit) as e:
        main(["obstacle", "infer", str(trial_dir), "-o", str(out), "--score", "distance"])
    assert e.value.code in (0, None)
    df = pd.read_csv(out)
    assert list(df.columns)[:3] == ["timestamp_s", "r", "beta"] and len(df) > 100


@pytest.mark.parametrize("args", [
    pytest.param(["--score", "magic"], id="bad-score"),
    pytest.param(["--score", "learned"], id="learned-without-model"),
    pytest.param(["--obstacle-center", "1,2"], id="bad-vector"),
])
def test_bad_input_exits_2(trial_dir, tmp_path, args, capsys):
    with pytest.raises(SystemExit) as e:
        main(["obstacle", "infer", str(trial_dir), "-o", str(tmp_path / "c.csv"), *args])
    assert e.value.code == 2
    assert "error:" in capsys.readouterr().err


def test_study_help_lists_every_parameter(capsys):
    with pytest.raises(SystemExit):
        main(["obstacle", "study", "--help"])
    text = capsys.readouterr().out
    for opt in ("--obstacle", "--users", "--trials", "--workers", "--dask", "--gaze-link", "--conditions"):
        assert opt in text
