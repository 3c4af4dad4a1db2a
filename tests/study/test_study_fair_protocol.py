"""The fair goal study's pieces: config checks, the do-no-harm summary, the goal-agnostic
baseline, pre-registration (issue 19). The whole protocol at tiny size is the slow test."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.study.goal_study import NO_HARM_NATS, GoalStudyConfig, no_harm


@pytest.mark.parametrize("kw, column", [
    pytest.param({"gaze_generator": "nope"}, "gaze-generator", id="generator"),
    pytest.param({"mismatch": (0.0, 1.5)}, "mismatch", id="mismatch-range"),
    pytest.param({"trust": "blind"}, "trust", id="trust"),
    pytest.param({"conditions": ("teleoperation", "telepathy")}, "conditions", id="condition"),
])
def test_config_refuses_bad_settings(kw, column):
    with pytest.raises(GazeassistError) as exc:
        GoalStudyConfig(**kw)
    assert exc.value.column == column


def test_config_defaults_record_the_generator():
    cfg = GoalStudyConfig(conditions=("teleoperation", "goal-agnostic"))
    assert cfg.gaze_generator == "taskstate" and cfg.trust == "checked"


def test_no_harm_compares_fused_and_joystick_per_user():
    rows = []
    for u, (joy, fused, unc) in enumerate([(0.7, 0.72, 1.5), (0.8, 0.79, 1.2), (0.6, 0.64, 0.9)]):
        for k in range(2):
            rows.append({"condition": "teleoperation", "user_id": f"u{u}", "joystick_log_loss_integral_time": joy,
                         "fused_log_loss_integral_time": fused, "fused_uncal_log_loss_integral_time": unc})
    rows.append({"condition": "joystick+gaze", "user_id": "u0", "joystick_log_loss_integral_time": 0.0,
                 "fused_log_loss_integral_time": 9.0, "fused_uncal_log_loss_integral_time": 9.0})  # not teleoperation
    d = no_harm(pd.DataFrame(rows))
    assert d["trusted"]["holds"] and d["trusted"]["n_users"] == 3
    assert d["trusted"]["fused_minus_joystick"] == pytest.approx((0.02 - 0.01 + 0.04) / 3)
    assert not d["uncalibrated"]["holds"] and d["uncalibrated"]["fused_minus_joystick"] > NO_HARM_NATS


def test_goal_agnostic_policy_turns_to_fork_down_and_descends_only_while_the_user_drives():
    from gazeassist.sim.scenario import load_scenario
    from gazeassist.sim.trial import ControlState
    from gazeassist.sim.user import UserInput
    from gazeassist.sim.world import EatingWorld
    from gazeassist.study.agnostic_policy import GoalAgnosticPolicy
    from gazeassist.study.conditions import make_policy

    world = EatingWorld(load_scenario("default"), seed=0)
    pol = make_policy("goal-agnostic")
    assert isinstance(pol, GoalAgnosticPolicy)
    pol.reset(world, goal_names=world.morsel_names, rng=np.random.default_rng(0))
    pos, rot = world.tool_pose()
    ee_to_tool = world.ee_rotation().inv() * rot
    state = ControlState(0.0, world.q_rad, pos, world, ee_to_tool)
    idle = pol.twist(UserInput(0.0, np.zeros(2), 0), state, world, None)
    assert not np.any(idle)
    out = pol.twist(UserInput(0.0, np.array([0.5, 0.0]), 0), state, world, None)
    target = world.scenario.goal_rotation()
    err = (target * rot.inv()).as_rotvec()
    assert pos[2] > pol._height_m and out[2] < 0  # above the spearing height: down
    assert float(out[3:] @ err) > 0  # turning toward fork-down
    assert out[0] == pytest.approx(0.5 * 0.2)  # the user's own x translation passes through


def test_preregistration_states_the_protocol(tmp_path):
    from gazeassist.study.preregistration import FRESH_SEEDS, load_preregistration, preregistration_for

    cfg = GoalStudyConfig(n_users=24, mismatch=(0.0, 0.25, 0.5), conditions=("teleoperation", "joystick+gaze", "goal-agnostic"))
    d = preregistration_for(cfg, seeds=FRESH_SEEDS)
    assert d["alpha"] == 0.05 and d["users"] == 24 and d["meets_registered_size"]
    assert {"H1", "H2", "H3_goal_inference", "C_uninformative", "C_mismatch"} <= set(d["hypotheses"])
    assert d["controls"]["mismatch"] == [0.0, 0.25, 0.5] and d["controls"]["goal_agnostic"]
    p = tmp_path / "pre.json"
    p.write_text(json.dumps(d))
    assert load_preregistration(p)["seeds"] == list(FRESH_SEEDS)
    p.write_text("{")
    with pytest.raises(GazeassistError) as exc:
        load_preregistration(p)
    assert exc.value.file == str(p)


@pytest.mark.slow
def test_tiny_protocol_runs_end_to_end_with_mismatch_and_calibration():
    from gazeassist.study.goal_study import run_goal_study

    cfg = GoalStudyConfig(n_users=2, n_trials=1, conditions=("teleoperation", "joystick+gaze", "goal-agnostic"),
                          n_train_users=2, n_train_trials=1, mismatch=(0.0,), n_calibration_trials=1, seed=3)
    m = run_goal_study(cfg, workers=2).metrics()
    assert m["config"]["gaze_generator"] == "taskstate"
    assert set(m["mismatch"]["0"]["conditions"]) == {"teleoperation", "joystick+gaze", "goal-agnostic"}
    assert len(m["trust"]["gaze_weight_per_user"]) == 2
    assert "fused_uncal_log_loss_integral_time" in m["conditions"]["teleoperation"]
    assert {"trusted", "weight_only", "uncalibrated"} <= set(m["mismatch"]["0"]["no_harm"])


def test_trial_count_matches_the_trials_run_with_calibration_and_mismatch():
    """The CLI's progress total: every trial of training, calibration, the study and each mismatch level once."""
    from gazeassist.study.goal_study import goal_study_trial_count, run_goal_study

    cfg = GoalStudyConfig(n_users=1, n_trials=1, conditions=("teleoperation",), n_train_users=1, n_train_trials=1,
                          n_calibration_trials=1, mismatch=(0.0, 0.5), mismatch_conditions=("teleoperation",), seed=4)
    calls = []
    run_goal_study(cfg, workers=1, on_trial=lambda k, n, what: calls.append(what))
    assert goal_study_trial_count(cfg) == 1 + (1 + 1) + 2 * (1 + 1) == len(calls)
    assert goal_study_trial_count(cfg, trained=False) == len(calls) - 1
