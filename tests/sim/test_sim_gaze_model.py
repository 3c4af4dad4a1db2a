"""Statistics of the simulated gaze: tool share, planning glances, durations, main sequence, pursuit/VOR."""

import numpy as np
import pytest

from gazeassist.sim.gaze_model import (
    FIXATION,
    PURSUIT,
    SACCADE,
    TOOL_TARGETS,
    GazeContext,
    GazeModel,
    GazeParams,
    main_sequence_peak_deg_s,
    saccade_duration_s,
)

EYE = np.array([0.6, -0.45, 1.25])


def scene(t, *, moving=True, obstacle=False):
    """A small eating scene: a tool moving on a slow arc, three morsels, two joints."""
    ee = np.array([0.30 + 0.1 * np.sin(t), 0.1 * np.sin(0.5 * t), 0.95]) if moving else np.array([0.3, 0.0, 0.95])
    pts = {
        "end_effector": ee,
        "fork_tip": ee + np.array([0.0, 0.0, -0.15]),
        "morsel_0": np.array([0.50, 0.20, 0.78]),
        "morsel_1": np.array([0.45, 0.28, 0.78]),
        "morsel_2": np.array([0.56, 0.12, 0.78]),
        "joint_2": np.array([0.0, 0.0, 1.05]),
        "joint_3": np.array([0.15, -0.05, 1.2]),
    }
    if obstacle:
        pts["obstacle"] = pts["fork_tip"] + np.array([0.05, 0.0, 0.0])
    return pts


def run(params, seed, duration_s, *, phase_fn=None, mode_fn=None, stuck_fn=None, obstacle=False,
        planning_s=1.5, eye_fn=None, moving=True):
    rng = np.random.default_rng(seed)
    model = GazeModel(params, rng)
    phase_fn = phase_fn or (lambda t: "planning" if t < planning_s else "moving")
    mode_fn = mode_fn or (lambda t: 0)
    stuck_fn = stuck_fn or (lambda t: None)
    eye_fn = eye_fn or (lambda t: EYE)

    def ctx(t):
        return GazeContext(t, eye_fn(t), scene(t, moving=moving, obstacle=obstacle), phase_fn(t), mode_fn(t),
                           "morsel_0", stuck_fn(t))

    model.reset(ctx(0.0), planning_s=planning_s)
    step = 0.04  # the context changes every 40 ms; samples in between are interpolated
    batches = [model.advance(ctx(k * step)) for k in range(1, int(round(duration_s / step)) + 1)]
    model.finish(duration_s)
    cat = {f: np.concatenate([getattr(b, f) for b in batches]) for f in
           ("timestamp_s", "point_m", "eye_m", "target", "event", "fixation_id")}
    return model, cat


def test_tool_share_matches_configured_value():
    for p_tool in (0.68, 0.8):
        params = GazeParams(p_tool=p_tool)
        targets = []
        for seed in range(1):
            model, _ = run(params, seed, 300.0)
            targets += [f.target for f in model.fixations]
        share = np.isin(targets, TOOL_TARGETS).mean()
        assert len(targets) > 450
        assert share == pytest.approx(p_tool, abs=0.05)


def test_planning_glance_rate_and_shape():
    params = GazeParams(p_planning_glance=0.76)
    n, hits = 200, 0
    for seed in range(n):
        model, _ = run(params, seed, 1.6, planning_s=1.5)
        fx = model.fixations
        seq = [f.target in TOOL_TARGETS for f in fx]
        goal_before_moving = any(f.target == "morsel_0" for f in fx if f.start_s < 1.5)
        assert goal_before_moving == model.planning_glance
        if model.planning_glance:
            hits += 1
            # tool -> goal -> tool, and the return to the tool happens while still
            assert seq[:3] == [True, False, True]
            assert fx[1].target == "morsel_0"
            assert fx[2].start_s < 1.5
    assert hits / n == pytest.approx(0.76, abs=0.08)


def test_fixation_durations_in_range():
    model, _ = run(GazeParams(), 1, 120.0)
    d = np.array([f.end_s - f.start_s for f in model.fixations[:-1]])  # the last is cut by the trial end
    assert d.min() >= 0.2 - 1e-6
    assert d.max() <= 1.2 + 1.0 / 120 + 1e-6
    assert 0.3 < np.median(d) < 0.6


def test_saccades_follow_main_sequence():
    params = GazeParams()
    _, s = run(params, 2, 60.0, moving=False)
    d = s["point_m"] - s["eye_m"]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    step_deg = np.degrees(np.arccos(np.clip(np.sum(d[1:] * d[:-1], axis=1), -1, 1)))
    vel = step_deg * 120.0
    sac = s["event"] == SACCADE
    # group consecutive saccade samples
    idx = np.flatnonzero(sac)
    runs = np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)
    amps, peaks = [], []
    for r in runs:
        if len(r) < 3 or r[0] == 0 or r[-1] + 1 >= len(d):
            continue
        amps.append(np.degrees(np.arccos(np.clip(d[r[0] - 1] @ d[r[-1] + 1], -1, 1))))
        peaks.append(vel[r[0] - 1:r[-1] + 1].max())
    amps, peaks = np.array(amps), np.array(peaks)
    big = amps > 4.0
    assert big.sum() > 30
    ratio = peaks[big] / main_sequence_peak_deg_s(amps[big])
    # 120 Hz sampling can only under-read a 40–80 ms velocity peak
    assert 0.6 < np.median(ratio) < 1.1
    assert np.corrcoef(amps[big], peaks[big])[0, 1] > 0.7
    # durations grow with amplitude
    assert saccade_duration_s(20.0) > saccade_duration_s(5.0) > 0.035


def test_monitoring_glances_more_in_translation_than_rotation():
    params = GazeParams()
    rates = {}
    for mode in (0, 2):
        n_goal, total_t = 0, 0.0
        for seed in range(1):
            model, _ = run(params, 10 + seed, 150.0, mode_fn=lambda t, m=mode: m, planning_s=0.0,
                           phase_fn=lambda t: "moving")
            n_goal += sum(f.reason == "goal_check" for f in model.fixations)
            total_t += 150.0
        rates[mode] = n_goal / total_t
    assert rates[0] > 1.3 * rates[2]


def test_stuck_joint_and_close_obstacle_draw_glances():
    params = GazeParams()
    model, _ = run(params, 3, 60.0, stuck_fn=lambda t: "joint_3" if t > 30 else None)
    stuck = [f for f in model.fixations if f.target == "joint_3"]
    assert stuck and all(f.start_s > 30 for f in stuck)
    assert len(stuck) >= 5
    near, _ = run(params, 4, 60.0, obstacle=True)  # obstacle 5 cm from the tool: worrying
    far = sum(f.target == "obstacle" for f in near.fixations)
    assert far >= 5


def test_pursuit_of_moving_tool_and_vor_with_moving_head():
    params = GazeParams(drift_deg=0.0)
    # moving tool, still head: tool fixations are mostly pursuit
    _, s = run(params, 5, 30.0)
    on_tool = np.isin(s["target"], TOOL_TARGETS) & (s["event"] != SACCADE)
    assert (s["event"][on_tool] == PURSUIT).mean() > 0.5
    # still scene, moving head: the looked-at 3-D point stays put while the eye's direction changes (VOR)
    eye_fn = lambda t: EYE + np.array([0.03 * np.sin(2 * t), 0.02 * np.cos(1.5 * t), 0.0])
    model, s = run(params, 6, 30.0, moving=False, eye_fn=eye_fn)
    for fid in np.unique(s["fixation_id"][s["fixation_id"] >= 0])[:20]:
        sel = s["fixation_id"] == fid
        pts = s["point_m"][sel]
        assert np.ptp(pts, axis=0).max() < 1e-9
    fix = (s["event"] == FIXATION)
    assert fix.mean() > 0.6


def test_same_seed_same_gaze():
    _, a = run(GazeParams(), 42, 10.0)
    _, b = run(GazeParams(), 42, 10.0)
    _, c = run(GazeParams(), 43, 10.0)
    np.testing.assert_array_equal(a["point_m"], b["point_m"])
    assert not np.array_equal(a["point_m"], c["point_m"])
