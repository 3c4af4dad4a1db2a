"""The simulated user's joystick behaviour, on the real MuJoCo world."""

from dataclasses import replace

import numpy as np
import pytest

from gazeassist.assist.modal import input_basis
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.trial import TrialConfig, run_trial
from gazeassist.sim.user import SimulatedUser, UserParams, mode_reduction, pose_error, sample_user
from gazeassist.sim.world import EatingWorld


def test_population_differs_and_is_reproducible():
    a = [sample_user(np.random.default_rng(s), f"u{s}") for s in range(30)]
    b = [sample_user(np.random.default_rng(s), f"u{s}") for s in range(30)]
    assert a == b
    skills = np.array([u.skill for u in a])
    assert skills.std() > 0.05 and 0 < skills.min() and skills.max() < 1
    assert len({u.noise for u in a}) == 30 and len({u.patience_s for u in a}) == 30
    assert len({u.gaze.p_tool for u in a}) == 30
    # skilled users switch modes faster
    sw = np.array([u.switch_delay_s for u in a])
    assert np.corrcoef(skills, sw)[0, 1] < -0.5


def test_the_mode_that_removes_most_error_is_preferred():
    world = EatingWorld(load_scenario("default"), seed=0)
    goal = world.morsel_names[0]
    R = world.ee_rotation()
    err = pose_error(world, goal)
    pure_xy = np.zeros(6)
    pure_xy[:2] = err[:2]
    red = [mode_reduction(pure_xy, m, R) for m in range(3)]
    assert int(np.argmax(red)) == 0 and red[2] == pytest.approx(0.0, abs=1e-9)
    # a motion inside one mode's span is removed completely by that mode, not by the others
    for mode in (1, 2):
        desired = input_basis(mode, R) @ np.array([0.3, -0.5])
        red = [mode_reduction(desired, m, R) for m in range(3)]
        full = np.linalg.norm(desired * np.array([100.0] * 3 + [48 / np.pi] * 3))
        assert red[mode] == pytest.approx(full, rel=1e-9)
        assert int(np.argmax(red)) == mode


def test_planning_pause_switch_delay_and_done():
    params = UserParams(planning_pause_s=2.0, switch_delay_s=0.8, pause_rate_hz=0.0)
    r = run_trial(TrialConfig(seed=1, user=params))
    js = r.joystick
    moving = (js.axis_0 != 0) | (js.axis_1 != 0)
    t_first = js.timestamp_s[np.argmax(moving)]
    assert t_first >= 2.0 - 1e-9
    # around every mode change the stick rests (let go, press, resume): ~0.8 s of stillness
    changes = np.flatnonzero(np.diff(js.mode)) + 1
    assert len(changes) >= 2
    for i in changes:
        t = js.timestamp_s[i]
        window = (js.timestamp_s > t - 0.3) & (js.timestamp_s < t + 0.3)
        assert not moving[window].any()
    assert r.info["success"]
    assert js.extra["done"][-1] == 1
    assert js.extra["mode_button"].sum() == r.info["n_mode_switches"]


def test_change_of_mind_and_running_out_of_patience():
    r = run_trial(TrialConfig(seed=2, user=UserParams(p_goal_change=1.0)))
    assert len(r.info["goal_changes"]) == 1
    assert r.info["final_goal"] != r.info["goal"]
    assert r.info["success"]  # at the new goal
    impatient = run_trial(TrialConfig(seed=2, user=UserParams(patience_s=4.0)))
    assert impatient.info["gave_up"] and not impatient.info["success"]
    assert impatient.info["completion_time_s"] == pytest.approx(4.0, abs=0.02)


def test_noisier_users_are_slower_on_average():
    base = UserParams(pause_rate_hz=0.0, p_goal_change=0.0)
    times = {}
    for noise, skill in ((0.03, 0.95), (0.35, 0.3)):
        u = replace(base, noise=noise, skill=skill, gain_per_s=2.0 + 2.0 * skill)
        ts = [run_trial(TrialConfig(seed=s, user=u)).info["completion_time_s"] for s in (10, 11)]
        times[noise] = np.mean(ts)
    assert times[0.35] > times[0.03]


def _drive_until_moving(user, world, t0=0.0, dt=0.01):
    t = t0
    while True:
        inp = user.act(t, world)
        if np.any(inp.axes != 0):
            return t, inp
        t += dt


def test_a_lasting_kinematic_failure_backs_off_then_detours():
    world = EatingWorld(load_scenario("default"), seed=0)
    params = UserParams(pause_rate_hz=0.0, p_goal_change=0.0, noise=0.0, planning_pause_s=0.2, switch_delay_s=0.5)
    user = SimulatedUser(params, np.random.default_rng(0), "morsel_0", world.morsel_names)
    t, inp = _drive_until_moving(user, world)
    mode, last = user.mode, inp.axes.copy()
    # the arm does not move (the world is never stepped) and every step reports stuck
    seen = []
    for k in range(1, 400):
        inp = user.act(t + 0.01 * k, world, stuck=True)
        seen.append(inp)
        if inp.mode != mode:
            break
    axes = np.array([s.axes for s in seen])
    # first the stick is held as commanded, then pushed the other way: a back-off
    back = np.flatnonzero(axes @ last < -1e-9)
    assert back.size, "no back-off"
    last = axes[back[0] - 1] if back[0] > 0 else last  # the command that ran into it
    b = axes[back[0]]
    np.testing.assert_allclose(b / np.linalg.norm(b), -last / np.linalg.norm(last), atol=1e-9)
    assert 0.6 <= 0.01 * (back[0] + 1) <= 0.6 + 2 * params.reaction_s + 0.05  # after the failure lasted 0.6 s
    # then a detour: another mode (button pressed after the back-off) or a side-step across
    after = axes[back[-1] + 1:]
    switched = seen[-1].mode != mode and seen[-1].mode_button
    side = [a for a in after if np.linalg.norm(a) > 0 and abs(a @ last) < 1e-9 * np.linalg.norm(last)]
    assert switched or side


def test_recovery_is_reproducible():
    r1 = run_trial(TrialConfig(seed=5, scenario="stuck", goal="morsel_1", user=UserParams(patience_s=25.0)))
    r2 = run_trial(TrialConfig(seed=5, scenario="stuck", goal="morsel_1", user=UserParams(patience_s=25.0)))
    np.testing.assert_array_equal(r1.joystick.axis_0, r2.joystick.axis_0)
    np.testing.assert_array_equal(r1.robot.q_rad, r2.robot.q_rad)
    assert r1.info["stuck_steps"] > 0  # the scenario does make the arm fail
