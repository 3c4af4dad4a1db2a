"""Across-seed protocol tables from metrics.json files."""

from __future__ import annotations

import json

import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.study.protocol_summary import protocol_rows


def test_rows_from_metrics_files(tmp_path):
    m = {"config": {"gaze_generator": "taskstate", "seed": 5, "n_trials": 1, "gaze_model": "constant"},
         "trust": {"gaze_weight_mean": 0.5},
         "conditions": {"teleoperation": {"n_users": 6, "joystick_log_loss_integral_time": 0.7,
                                          "fused_log_loss_integral_time": 0.6, "completion_time_s_mean": 17.0,
                                          "success_rate": 1.0}},
         "hypotheses": {"H1_teleoperation": {"p_value": 0.2, "holds": False},
                        "H3_joystick+gaze_vs_goal-agnostic": {"p_value": 0.03, "holds": True, "mean_diff": -2.0}},
         "control": {"gaze_brings_no_gain": True},
         "mismatch": {"0": {"no_harm": {"trusted": {"fused_minus_joystick": 0.01, "holds": True}}}}}
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "metrics.json").write_text(json.dumps(m))
    t = protocol_rows([tmp_path / "a"])
    r = t.iloc[0]
    assert r["gaze_generator"] == "taskstate" and r["n_users"] == 6 and r["fused_LL"] == 0.6
    assert r["H3_joystick+gaze_vs_goal-agnostic_holds"] and r["mismatch_0_trusted_no_harm"]
    assert r["time_teleoperation_s"] == 17.0 and r["control_no_gain"]
    with pytest.raises(GazeassistError):
        protocol_rows([tmp_path / "missing"])
