"""``gazeassist live --loopback --robot sim``: an assisted trial at wall-clock pace through real sockets, its logs and trial folder."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from cli_testutil import assert_user_error, run_main
from typer.testing import CliRunner

from gazeassist.cli._app import app


@pytest.fixture(scope="module")
def live_trial(tmp_path_factory):
    """One whole assisted trial (at 8x pace; it ends when the simulated user is done) with goals from a goals.json.

    Not cut by wall time, and the arm waits for every twist (a generous --command-timeout-s):
    what the trial contains must not depend on how busy the machine is."""
    from gazeassist.io.goals import write_goals
    from gazeassist.sim.live_link import SimRobotLink, user_trial_config

    tmp = tmp_path_factory.mktemp("live_robot")
    goals, *_ = SimRobotLink(user_trial_config(user=1, seed=0)).scene_facts()
    write_goals(goals, tmp / "goals.json")
    out = tmp / "run"
    res = CliRunner().invoke(app, ["live", "--loopback", "--robot", "sim", "--user", "1", "--goals", str(tmp / "goals.json"),
                                   "--pace", "8", "--command-timeout-s", "60", "--fits", "inline", "-o", str(out)])
    assert res.exit_code == 0, res.output
    return out, goals, res.output


def test_live_robot_sim_logs_belief_and_twist_every_step_and_saves_the_trial(live_trial):
    out, goals, output = live_trial
    recs = [json.loads(line) for line in (out / "outputs.jsonl").read_text().splitlines()]
    steps = [r for r in recs if r["stage"] == "loop" and r["kind"] == "step"]
    assert len(steps) > 50 and [r["step"] for r in steps] == list(range(len(steps)))
    for r in steps[:: max(1, len(steps) // 20)]:
        p = [r[f"p_{g}"] for g in goals.names]
        assert abs(sum(p) - 1) < 1e-9 and {f"twist_{n}" for n in ("vx", "vy", "vz", "wx", "wy", "wz")} <= set(r)
        assert {"concern", "beta", "safety", "beliefs", "user_twist"} <= set(r)
    assert any(np.any([r[f"twist_{n}"] for n in ("vx", "vy", "vz")]) for r in steps)  # the arm was driven
    # the simulated user's gaze came over the loopback tracker's sockets, every sample logged
    samples = pd.read_csv(out / "samples.csv")
    assert len(samples) > 100 and (samples["status"] == "ok").all()
    events = [json.loads(line)["event"] for line in (out / "events.jsonl").read_text().splitlines()]
    assert "live_started" in events and "runner_started" in events and "runner_stopped" in events and "connected" in events
    info = json.loads((out / "trial.json").read_text())
    assert info["trial_id"] == "user_1_seed0" and "control steps" in output and "trial folder" in output


@pytest.mark.filterwarnings("ignore::gazeassist.base.errors.DataWarning")  # a simulated trial's lost samples, counted in trial.json
def test_the_live_trial_folder_is_read_by_infer_score_and_the_console_replay(live_trial, tmp_path):
    from gazeassist.report.console.replay import build_replay

    out, goals, _ = live_trial
    cli = CliRunner()
    r = cli.invoke(app, ["infer", str(out), "-o", str(tmp_path / "belief.csv")])
    assert r.exit_code == 0, r.output
    belief = pd.read_csv(tmp_path / "belief.csv")
    assert list(belief.columns) == ["timestamp_s", *[f"p_{g}" for g in goals.names]]
    # the live run's own loop (lockstep on the simulator's clock, inline fits) is what infer replays from its logs:
    # the same fused belief at every control step, to the float rounding of Pupil's norm_pos on the wire
    recs = [json.loads(line) for line in (out / "outputs.jsonl").read_text().splitlines()]
    live = {r["t_s"]: [r[f"p_{g}"] for g in goals.names] for r in recs if r["stage"] == "loop" and r["kind"] == "step"}
    both = belief[belief["timestamp_s"].isin(list(live))]
    assert len(belief) > 50 and len(both) >= len(belief) - 1  # (the step the run was cut at may be the infer's last)
    np.testing.assert_allclose(np.array([live[t] for t in both["timestamp_s"]]), both[[f"p_{g}" for g in goals.names]].to_numpy(),
                               rtol=1e-9, atol=1e-12)
    r = cli.invoke(app, ["score", str(out)])  # the loop's own labeled fixations against the simulator's truth
    assert r.exit_code == 0, r.output
    doc = build_replay(out, compute=False)
    assert doc and doc.get("gaze")


@pytest.mark.parametrize(("args", "needles"), [
    pytest.param(["--goals", "g.json"], ("--goals needs --robot",), id="goals-without-robot"),
    pytest.param(["--robot", "nope"], ("unknown --robot 'nope'", "sim"), id="unknown-robot"),
    pytest.param(["--robot", "sim", "--replay", "."], ("--replay needs --loopback",), id="replay-without-loopback"),
    pytest.param(["--robot", "sim", "--loopback", "--joystick-timeout-s", "0"], ("--joystick-timeout-s must be positive",), id="timeout"),
    pytest.param(["--robot", "sim", "--loopback", "--condition", "teleop-ish"], ("unknown --condition",), id="condition"),
])
def test_live_robot_user_errors(tmp_path, args, needles):
    assert_user_error(run_main("live", "-o", str(tmp_path / "o"), *args), *needles)
