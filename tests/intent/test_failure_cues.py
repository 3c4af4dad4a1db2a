"""Failure cues on constructed sequences: joint fixations, head motion while the goal is hidden, robot state."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.mico_kinematics import JOINT_LIMITS_RAD
from gazeassist.intent.failure_cues import KinematicCue, OcclusionCue, RobotStateCue, head_speed_deg_s, score_events

T = np.arange(0, 10, 0.01)


def test_joint_fixations_raise_the_kinematic_score_once_closed():
    start = np.array([1.0, 2.0, 5.0, 5.6])
    end = np.array([1.5, 2.4, 5.5, 6.0])
    labels = np.array(["fork_tip", "morsel_1", "joint_3", "joint_3"])
    score, joint = KinematicCue(tau_s=2.0).run(T, start, end, labels)
    assert np.all(score[T < 5.5] == 0)  # tool and goal fixations are normal; the joint one counts at its end
    k = np.searchsorted(T, 6.0)
    assert score[k] == pytest.approx(0.5 * np.exp(-0.5 / 2.0) + 0.4, rel=1e-6)
    assert joint[k] == "joint_3"
    assert np.all(np.diff(score[T > 6.05]) < 0)  # leaks afterwards
    ev = score_events(T, score, threshold=0.6, details=joint)
    assert len(ev) == 1 and ev[0].onset_s == pytest.approx(6.0) and ev[0].detail == "joint_3"


def test_streaming_equals_batch():
    rng = np.random.default_rng(0)
    start = np.sort(rng.uniform(0, 9, 30))
    end = start + rng.uniform(0.1, 0.4, 30)
    labels = rng.choice(["fork_tip", "joint_2", "joint_5", "none"], 30)
    batch, _ = KinematicCue().run(T, start, end, labels)
    live = KinematicCue()
    k = 0
    order = np.argsort(end)
    out = []
    for t in T:
        while k < 30 and end[order[k]] <= t:
            i = order[k]
            live.push_fixation(start[i], end[i], labels[i])
            k += 1
        out.append(live.score(t)[0])
    np.testing.assert_allclose(out, batch, rtol=1e-12)


def test_events_use_hysteresis():
    s = np.array([0, 0.6, 0.4, 0.6, 0.2, 0.0, 0.7, 0.7])
    ev = score_events(np.arange(8.0), s, threshold=0.5, release=0.3)
    assert [(e.onset_s, e.end_s) for e in ev] == [(1.0, 4.0), (6.0, 7.0)]
    assert ev[0].peak == 0.6


def test_head_motion_counts_only_while_the_goal_is_hidden():
    speed = np.where((T > 2) & (T < 3), 60.0, 5.0) + np.where((T > 6) & (T < 7), 55.0, 0.0)
    visible = ~((T > 5.5) & (T < 7.5))  # hidden 5.5-7.5 s; head moves 2-3 s (visible) and 6-7 s (hidden)
    score = OcclusionCue(speed_ref_deg_s=15.0, tau_s=1.0).run(T, speed, visible)
    assert score[T < 5.5].max() == 0.0
    assert score[np.searchsorted(T, 7.0)] > 1.0
    ev = score_events(T, score, threshold=1.0)
    assert len(ev) == 1 and 6.0 < ev[0].onset_s < 7.0


def test_head_speed_from_a_rotation_track():
    rot = Rotation.from_rotvec(np.column_stack([np.zeros_like(T), np.deg2rad(20.0) * T, np.zeros_like(T)])).as_quat()
    w = head_speed_deg_s(T, rot)
    np.testing.assert_allclose(w[1:], 20.0, rtol=1e-6)
    rot[500] = np.nan
    assert np.isnan(head_speed_deg_s(T, rot)[500:502]).all()


def test_robot_state_baseline_flags_limits_and_singularity():
    cue = RobotStateCue(manipulability_ref=0.01, limit_ref_rad=0.2)
    q = np.full(6, 3.0)
    assert cue.push(q, 0.05) == 0.0
    near = q.copy()
    near[1] = JOINT_LIMITS_RAD[1, 0] + 0.05  # joint 2, 0.05 rad from its hard stop
    assert cue.push(near, 0.05) == pytest.approx(0.75)
    assert cue.push(q, 0.002) == pytest.approx(0.8)


def test_occlusion_score_leaks_with_its_time_constant():
    cue = OcclusionCue(speed_ref_deg_s=10.0, tau_s=0.5)
    cue.push(0.0, 0.0, False)
    s1 = cue.push(0.1, 30.0, False)  # 0.1 s at twice the reference above it: 0.1 * 20 / 10
    assert s1 == pytest.approx(0.2)
    s2 = cue.push(0.6, 30.0, True)  # goal visible: no new evidence, 0.5 s of leak
    assert s2 == pytest.approx(0.2 * np.exp(-1.0))
    assert cue.push(1.6, 5.0, False) == pytest.approx(s2 * np.exp(-2.0))  # below the reference: only the leak


def test_robot_state_cue_wraps_joint_angles_and_ignores_an_unknown_manipulability():
    cue = RobotStateCue(manipulability_ref=0.01, limit_ref_rad=0.2)
    q = np.deg2rad([10.0, 180.0, 180.0, 0.0, 0.0, 0.0])  # far from every limit
    assert cue.push(q, np.nan) == 0.0  # nothing known of the manipulability: no cue from it
    assert cue.push(q, 0.005) == pytest.approx(0.5)
    # Kinova angles are read modulo a full turn: 2 pi more (or less) is the same pose
    near = np.deg2rad([0.0, 50.0, 180.0, 0.0, 0.0, 0.0])  # joint 2 at 3 deg from its 47 deg limit
    base = cue.push(near, 1.0)
    assert base == pytest.approx(1 - np.deg2rad(3.0) / 0.2)
    for shift in (2 * np.pi, -2 * np.pi, 4 * np.pi):
        assert cue.push(near + shift, 1.0) == pytest.approx(base)


def test_the_kinematic_score_never_grows_when_asked_about_an_earlier_time():
    cue = KinematicCue(tau_s=2.0)
    cue.push_fixation(0.0, 1.0, "joint_2")
    s3, joint = cue.score(3.0)
    assert s3 == pytest.approx(1.0 * np.exp(-1.0)) and joint == "joint_2"
    assert cue.score(2.0)[0] == pytest.approx(s3)  # time does not run back
    assert cue.score(3.0)[0] == pytest.approx(s3)
    cue.push_fixation(2.5, 2.8, "joint_2")  # closes "before" the time already seen
    assert cue.score(3.0)[0] == pytest.approx(s3 + 0.3)


def test_robot_state_run_is_push_per_row():
    q = np.deg2rad(np.array([[10.0, 180.0, 180.0, 0.0, 0.0, 0.0], [0.0, 50.0, 180.0, 0.0, 0.0, 0.0],
                             [10.0, 180.0, 180.0, 0.0, 0.0, 0.0]]))
    m = np.array([0.05, 1.0, 0.002])
    batch = RobotStateCue(manipulability_ref=0.01, limit_ref_rad=0.2).run(q, m)
    live = RobotStateCue(manipulability_ref=0.01, limit_ref_rad=0.2)
    np.testing.assert_array_equal(batch, [live.push(qi, mi) for qi, mi in zip(q, m)])
    assert batch[0] == 0.0 and batch[1] > 0.0 and batch[2] == pytest.approx(0.8)


def test_the_kinematic_memory_defaults_to_two_seconds():
    cue = KinematicCue()
    cue.push_fixation(0.0, 1.0, "joint_1")
    assert cue.score(3.0)[0] == pytest.approx(np.exp(-1.0))


def test_head_speed_is_zero_across_a_repeated_timestamp():
    t = np.array([0.0, 0.1, 0.1, 0.2])
    q = Rotation.from_rotvec(np.array([[0, 0, 0], [0, 0, 0.01], [0, 0, 0.02], [0, 0, 0.03]])).as_quat()
    s = head_speed_deg_s(t, q)
    assert np.all(np.isfinite(s))
    assert s[2] == 0.0
    assert s[1] == pytest.approx(np.rad2deg(0.1))
