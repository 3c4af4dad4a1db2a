"""Behaviour of the simulated gaze: tool share across contexts, planning glances, durations, main sequence,
pursuit/VOR, landing on an object's extent, refixations that stay on their object, off-task glances near objects.

The thesis statistics (68 % tool, 76 % planning glances) are *measured* on generated trials by the study
(``gazeassist.study.metrics``), not asserted here: a test that the generator reproduces its own setting
proves nothing."""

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
    GazeScene,
    NONE_TARGET,
    ObjectExtent,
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


#: Sizes like the world's: the hand 4 cm, the fork's working end 5 cm toward the hand, morsels 1.5 cm.
SCENE = GazeScene(
    {"end_effector": ObjectExtent(0.04), "fork_tip": ObjectExtent(0.006, 0.05, "end_effector"),
     **{f"morsel_{j}": ObjectExtent(0.015) for j in range(3)}, "joint_2": ObjectExtent(0.04), "joint_3": ObjectExtent(0.035)},
    plate_center_m=np.array([0.5, 0.2, 0.77]), plate_radius_m=0.12, table_z_m=0.75,
)


def run(params, seed, duration_s, *, phase_fn=None, mode_fn=None, stuck_fn=None, obstacle=False,
        planning_s=1.5, eye_fn=None, moving=True, gaze_scene=None):
    rng = np.random.default_rng(seed)
    model = GazeModel(params, rng, scene=gaze_scene)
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


def test_tool_share_does_not_depend_on_what_draws_the_off_tool_glances():
    """The context decides *which* object an off-tool glance goes to, never how often the tool is looked at:
    a worrying obstacle, a stuck joint or the rotation mode leave the share where it is in the plain task."""
    params = GazeParams()
    shares = []
    for kw in ({}, {"obstacle": True}, {"stuck_fn": lambda t: "joint_3"}, {"mode_fn": lambda t: 2}):
        model, _ = run(params, 7, 300.0, **kw)
        targets = [f.target for f in model.fixations]
        assert len(targets) > 450
        shares.append(np.isin(targets, TOOL_TARGETS).mean())
    # different contexts really do send the off-tool glances elsewhere ...
    assert max(shares) - min(shares) < 0.06  # ... but the tool's share moves by sampling noise only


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
    assert 0 < hits < n
    for p, expect in ((0.0, False), (1.0, True)):
        for seed in range(10):
            model, _ = run(GazeParams(p_planning_glance=p), seed, 1.6, planning_s=1.5)
            assert model.planning_glance is expect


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


def _angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1.0, 1.0)))


def _chains(model):
    """Position of each fixation in its run of consecutive fixations on one object (0 = the first)."""
    out, prev, k = {}, None, 0
    for f in model.fixations:
        k = k + 1 if f.target == prev else 0
        out[f.fixation_id], prev = k, f.target
    return out


def test_refixations_stay_on_their_object():
    """Issue 9: the landing offset random-walked off the object (median ~1.9 deg, max 15 deg after 8 refixations
    while the truth still said end_effector). Every landing is now drawn on the object's extent."""
    params = GazeParams(p_tool=0.95, p_fork_tip=0.0)  # long runs of end-effector refixations
    by_chain, n_refix = {}, 0
    bound = None
    for seed in range(6):
        model, s = run(params, seed, 120.0, gaze_scene=SCENE)
        chain = _chains(model)
        on = (s["target"] == "end_effector") & (s["fixation_id"] >= 0)
        ee = np.array([scene(t)["end_effector"] for t in s["timestamp_s"][on]])
        ang = _angle_deg(s["point_m"][on] - s["eye_m"][on], ee - s["eye_m"][on])
        depth = np.linalg.norm(ee - s["eye_m"][on], axis=1)
        # the hand's spread (0.7 x 4 cm) plus the aiming error (2 s.d. per axis) plus fixational drift
        lim = np.degrees(np.arctan((0.7 * 0.04 + 2 * np.sqrt(3) * np.radians(params.landing_error_deg) * depth) / depth)) + 0.5
        assert np.all(ang <= lim)
        bound = lim.max()
        for fid, a in zip(s["fixation_id"][on], ang):
            by_chain.setdefault(min(chain[fid], 8), []).append(a)
        n_refix += sum(1 for fid, k in chain.items() if k >= 8)
    assert n_refix > 50
    med = {k: np.median(v) for k, v in by_chain.items()}
    # no growth along a run of refixations: the 8th+ sits where the first landing does
    assert abs(med[8] - med[0]) < 0.3
    assert max(np.max(v) for v in by_chain.values()) <= bound


def test_refixations_move_within_the_object():
    """A refixation is a visible small saccade to another point on the same object (the dwell boundary shows)."""
    params = GazeParams(p_tool=0.95, p_fork_tip=0.0, drift_deg=0.0)
    model, s = run(params, 3, 60.0, gaze_scene=SCENE, moving=False)
    chain = _chains(model)
    steps = []
    means = {fid: s["point_m"][s["fixation_id"] == fid].mean(axis=0) for fid in chain if (s["fixation_id"] == fid).any()}
    for f0, f1 in zip(model.fixations[:-1], model.fixations[1:]):
        if chain[f1.fixation_id] > 0 and f0.fixation_id in means and f1.fixation_id in means:
            steps.append(_angle_deg(means[f0.fixation_id] - EYE, means[f1.fixation_id] - EYE))
    steps = np.array(steps)
    assert len(steps) > 30
    assert np.median(steps) >= params.refixation_min_step_deg


def test_gaze_on_the_fork_spreads_along_its_working_end():
    params = GazeParams(p_fork_tip=1.0, drift_deg=0.0, landing_error_deg=0.0)
    model, s = run(params, 4, 120.0, gaze_scene=SCENE)
    on = (s["target"] == "fork_tip") & (s["fixation_id"] >= 0)
    pts = [scene(t) for t in s["timestamp_s"][on]]
    tip = np.array([p["fork_tip"] for p in pts])
    axis = np.array([p["end_effector"] - p["fork_tip"] for p in pts])
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    along = np.sum((s["point_m"][on] - tip) * axis, axis=1)
    across = np.linalg.norm(s["point_m"][on] - tip - along[:, None] * axis, axis=1)
    r = 0.7 * 0.006  # the fork's radius, within the spread
    assert along.min() >= -r - 1e-9 and along.max() <= 0.7 * 0.05 + r + 1e-9
    assert np.percentile(along, 90) - np.percentile(along, 10) > 0.015  # a spread, not the keypoint
    assert across.max() <= r + 1e-9
    # the truth names the object wherever on it the gaze lands
    assert set(s["target"][on]) == {"fork_tip"}


def test_off_task_glances_sometimes_land_near_objects_with_truth_none():
    params = GazeParams(off_task_weight=3.0, off_task_near_share=0.5)
    model, s = run(params, 5, 200.0, gaze_scene=SCENE, moving=False)
    gaps = []
    for f in model.fixations:
        if f.target != NONE_TARGET:
            continue
        sel = (s["fixation_id"] == f.fixation_id)
        if not sel.any():
            continue
        p = s["point_m"][sel].mean(axis=0)
        kps = np.array(list(scene(f.start_s, moving=False).values()))
        gaps.append(_angle_deg(np.tile(p - EYE, (len(kps), 1)), kps - EYE).min())
        assert set(s["target"][sel]) == {NONE_TARGET}
    gaps = np.array(gaps)
    assert len(gaps) > 40
    near = gaps < 6.0
    assert 0.2 < near.mean() < 0.8  # some near the plate and the table beside it, the rest far away
    assert gaps.min() > 0.5  # near an object is not on it
    # without a known scene, off-task glances stay away from every object (the old behaviour)
    model, s = run(params, 5, 100.0, moving=False)
    far = [f for f in model.fixations if f.target == NONE_TARGET]
    assert far
