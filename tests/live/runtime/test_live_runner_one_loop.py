"""The test that proves it is one loop: a study trial's closed loop, ``gazeassist live`` and ``infer`` agree step for step.

One simulated trial of the goal study's ``joystick+gaze`` condition is run by (a) the
study's closed-loop path (:func:`run_trial` with the condition's ``LoopPolicy``) and saved.
Its logs (gaze, keypoints, joystick, robot) are then replayed through

(b) ``gazeassist live --loopback --robot sim --replay TRIAL --condition joystick+gaze``:
    the live runner on real sockets. The trial's gaze is published by the loopback Pupil
    server and received by a live session (ZMQ SUB, msgpack, ``samples.csv``), the
    joystick and robot logs are the in-process robot link's sources, the keypoint log the
    scene source, at wall-clock pace (``--pace`` 20 to stay quick);
(c) ``gazeassist infer TRIAL`` (the fused belief per control step) and its engine
    :func:`~gazeassist.loop.replay.replay_beliefs` with the condition's configuration
    (twists and all three beliefs).

(a) and (c) agree *exactly* (bit for bit): the same samples reach the same loop. (b) is
asserted to float rounding (relative 1e-9), not exactly, for one reason: Pupil's wire
format carries gaze as ``norm_pos`` = (x / W, 1 - y / H), and x / W * W is x only to within
one rounding (observed bit-identical on this trial and on a 1073-step one, but not
guaranteed). Nothing in (b) resamples: its steps are the log's control steps (a lockstep
link), the tracker clock is the trial's (shared), and the runner waits (event-driven, a
barrier on the count of published samples) until every sample published up to a step
has arrived, so no wall-clock jitter can change what a step sees.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

CONDITION = "joystick+gaze"


@pytest.fixture(scope="module")
def closed_loop_trial(tmp_path_factory):
    from gazeassist.intent.gaze_constant import ConstantGazeGoalModel
    from gazeassist.loop import DEFAULT_ALPHA
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.sim.user import UserParams
    from gazeassist.study.goal_policies import goal_policy_factory

    # live's default gaze model is the loop's (constant, alpha = DEFAULT_ALPHA): the same here
    policy = goal_policy_factory(CONDITION, gaze_model=ConstantGazeGoalModel(alpha=DEFAULT_ALPHA))()
    res = run_trial(TrialConfig(user=UserParams(user_id="u1", patience_s=4.0), seed=4, trial_id="t"), policy=policy)
    folder = res.save(tmp_path_factory.mktemp("one_loop") / "trial")
    return folder, res, policy.outputs


def _live_steps(out) -> list[dict]:
    recs = [json.loads(line) for line in (out / "outputs.jsonl").read_text().splitlines()]
    return [r for r in recs if r.get("stage") == "loop" and r.get("kind") == "step"]


def test_study_closed_loop_live_runner_and_infer_agree_step_for_step(closed_loop_trial, tmp_path):
    from typer.testing import CliRunner

    from gazeassist.cli._app import app
    from gazeassist.loop import TWIST_NAMES
    from gazeassist.loop.replay import replay_beliefs
    from gazeassist.study.goal_policies import goal_condition_config

    folder, res, online = closed_loop_trial
    names = json.loads((folder / "trial.json").read_text())["keypoint_names"]
    # (c) the replay engine of infer, with the condition's loop: bit for bit the closed loop
    loop = replay_beliefs(res.goals, joystick=res.joystick, robot=res.robot, gaze=res.gaze, keypoints=res.keypoints, camera=res.camera,
                          keypoint_names=names, config=goal_condition_config(CONDITION), keep_outputs=True)
    offline = loop.outputs
    assert len(online) == len(offline) > 300
    for a, c in zip(online, offline):
        assert a.t_s == c.t_s
        for k in ("joystick", "gaze", "fused"):
            np.testing.assert_array_equal(a.beliefs[k], c.beliefs[k])
        np.testing.assert_array_equal(a.twist, c.twist)
    # the case is not trivial: gaze moved the belief and assistance changed the twist
    assert max(np.abs(o.beliefs["fused"] - o.beliefs["joystick"]).max() for o in online) > 0.02
    assert max(np.abs(o.twist - o.user_twist).max() for o in online) > 1e-4
    # (c) gazeassist infer itself: the fused belief per control step, exactly
    cli = CliRunner()
    r = cli.invoke(app, ["infer", str(folder), "-o", str(tmp_path / "belief.csv")])
    assert r.exit_code == 0, r.output
    belief = pd.read_csv(tmp_path / "belief.csv")
    goals = list(res.goals.names)
    np.testing.assert_array_equal(belief["timestamp_s"].to_numpy(), [o.t_s for o in online])
    np.testing.assert_array_equal(belief[[f"p_{g}" for g in goals]].to_numpy(), np.array([o.beliefs["fused"] for o in online]))
    # (b) gazeassist live on the loopback tracker with the replayed logs as the robot's sources
    out = tmp_path / "live"
    r = cli.invoke(app, ["live", "--loopback", "--robot", "sim", "--replay", str(folder), "--condition", CONDITION,
                         "--fits", "inline", "--pace", "20", "--command-timeout-s", "60", "-o", str(out)])
    assert r.exit_code == 0, r.output
    steps = _live_steps(out)
    assert len(steps) == len(online), (len(steps), len(online))
    samples = pd.read_csv(out / "samples.csv")
    # every sample up to the last control step crossed the sockets, in order
    assert len(samples) == int(np.sum(res.gaze.timestamp_s <= online[-1].t_s)) and set(samples["status"]) == {"ok"}
    for rec, a in zip(steps, online):
        assert rec["t_s"] == a.t_s
        assert rec["goals"] == goals
        for k in ("joystick", "gaze", "fused"):
            np.testing.assert_allclose(rec["beliefs"][k], a.beliefs[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose([rec[f"p_{g}"] for g in goals], a.beliefs["fused"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose([rec[f"twist_{n}"] for n in TWIST_NAMES], a.twist, rtol=1e-9, atol=1e-12)
        assert rec["safety"]["reasons"] == list(a.safety.reasons)
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert not [e for e in events if e["event"] == "gaze_barrier_timeout"]
