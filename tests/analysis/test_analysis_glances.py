"""Glance statistics on constructed sequences: planning, monitoring, repeated monitoring, modes, shares, onset."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.analysis.glances import analyze_glances, control_segments, glance_table, object_group, pool_summaries, robot_motion
from gazeassist.base.types import JoystickLog, RobotLog

T = np.arange(0, 10.0, 0.01)


def _logs():
    """Still until 2 s; mode 0 translation 2-5 s; still 5-6 s; mode 2 rotation 6-8 s; still after."""
    trans = (T >= 2) & (T < 5)
    rot = (T >= 6) & (T < 8)
    x = 0.05 * np.clip(T - 2, 0, 3)  # 5 cm/s while translating
    pos = np.column_stack([x, np.zeros_like(T), np.full_like(T, 0.2)])
    ang = 0.3 * np.clip(T - 6, 0, 2)  # 0.3 rad/s while rotating
    quat = Rotation.from_rotvec(np.column_stack([np.zeros_like(T), np.zeros_like(T), ang])).as_quat()
    robot = RobotLog(T, np.zeros((len(T), 6)), pos, quat)
    mode = np.where(T < 5.5, 0, 2)
    joy = JoystickLog(T, np.where(trans | rot, 0.8, 0.0), np.zeros_like(T), mode)
    return joy, robot


def _fix(seq):
    """(start, end, label) triples -> arrays."""
    s, e, lab = zip(*seq)
    return np.array(s), np.array(e), np.array(lab)


def test_object_groups():
    assert [object_group(x, "morsel_1") for x in ("fork_tip", "end_effector", "morsel_1", "morsel_0", "joint_3", "obstacle", "none", "cup")] == [
        "tool", "tool", "goal", "other_morsel", "robot_body", "obstacle", "none", "other"]


def test_fixations_in_one_group_fuse_into_one_glance():
    s, e, lab = _fix([(0.0, 0.2, "end_effector"), (0.3, 0.5, "fork_tip"), (0.6, 0.9, "morsel_1"), (1.0, 1.2, "none")])
    g = glance_table(s, e, lab, "morsel_1")
    assert g["group"].tolist() == ["tool", "goal", "none"]
    assert g["n_fixations"].tolist() == [2, 1, 1] and g["end_s"].iat[0] == 0.5


def test_planning_glance_while_still_and_monitoring_while_moving():
    joy, robot = _logs()
    seq = [
        (0.2, 0.5, "fork_tip"), (0.6, 0.9, "morsel_1"), (1.0, 1.1, "none"), (1.2, 1.6, "fork_tip"),  # still: planning
        (2.2, 2.6, "fork_tip"), (2.7, 3.0, "morsel_1"), (3.1, 3.5, "fork_tip"), (3.6, 3.9, "morsel_1"), (4.0, 4.6, "end_effector"),  # moving, mode 0: 2 monitoring
        (6.1, 6.5, "fork_tip"), (6.6, 6.9, "morsel_1"), (7.0, 7.5, "fork_tip"),  # moving, mode 2: 1 monitoring
        (8.5, 8.9, "morsel_0"), (9.0, 9.3, "joint_3"),
    ]
    res = analyze_glances(*_fix(seq), "morsel_1", joy, robot)
    kinds = res.glances.loc[res.glances["kind"] != "", ["start_s", "kind"]].values.tolist()
    assert kinds == [[0.6, "planning"], [2.7, "monitoring"], [3.6, "monitoring"], [6.6, "monitoring"]]
    assert res.summary["has_planning_glance"] and res.summary["n_monitoring"] == 3
    assert res.segments["mode"].tolist() == [0, 2]
    assert res.segments["n_monitoring"].tolist() == [2, 1]
    assert res.summary["n_segments_repeated_monitoring"] == 1
    modes = res.modes.set_index("mode")
    assert modes.loc[0, "share_segments_repeated_monitoring"] == 1.0 and modes.loc[2, "share_segments_repeated_monitoring"] == 0.0
    assert modes.loc[0, "monitoring_per_min"] == pytest.approx(2 / 3.0 * 60, rel=0.01)
    # shares per group, beside the thesis
    sh = res.summary["fixation_share"]
    assert sh["tool"] == pytest.approx(7 / 14) and sh["goal"] == pytest.approx(4 / 14) and sh["robot_body"] == pytest.approx(1 / 14)
    assert res.summary["thesis_tool_share"]["mean"] == 0.681
    # the goal was first looked at 1.4 s before the first joystick input
    assert res.summary["first_goal_fixation_minus_onset_s"] == pytest.approx(0.6 - 2.0, abs=0.011)


def test_goal_glance_without_tool_on_both_sides_is_neither():
    joy, robot = _logs()
    res = analyze_glances(*_fix([(0.2, 0.5, "morsel_1"), (0.6, 0.9, "fork_tip"), (1.0, 1.3, "morsel_1"), (1.4, 1.6, "morsel_0")]), "morsel_1", joy, robot)
    assert (res.glances["kind"] == "").all() and not res.summary["has_planning_glance"]


def test_robot_motion_and_control_segments():
    joy, robot = _logs()
    t, moving = robot_motion(robot)
    assert not moving[(t > 0.5) & (t < 1.9)].any() and moving[(t > 2.1) & (t < 4.9)].all()
    assert moving[(t > 6.1) & (t < 7.9)].all() and not moving[t > 8.1].any()
    seg = control_segments(joy)
    np.testing.assert_allclose(seg[["start_s", "end_s"]].to_numpy(), [[2.0, 5.0], [6.0, 8.0]], atol=0.011)


def test_pool_summaries():
    joy, robot = _logs()
    a = analyze_glances(*_fix([(0.2, 0.5, "fork_tip"), (0.6, 0.9, "morsel_1"), (1.2, 1.6, "fork_tip")]), "morsel_1", joy, robot).summary
    b = analyze_glances(*_fix([(0.2, 0.5, "fork_tip"), (0.6, 0.9, "morsel_0")]), "morsel_1", joy, robot).summary
    pooled = pool_summaries([a, b])
    assert pooled["n_trials"] == 2 and pooled["planning_glance_rate"] == 0.5
    assert pooled["tool_share_mean"] == pytest.approx((2 / 3 + 1 / 2) / 2)


def test_pulsed_input_in_one_mode_is_one_segment():
    t = np.arange(0, 4, 0.01)
    pulses = (np.floor(t / 0.25) % 2 == 0) & (t > 0.5) & (t < 3.0)  # on/off every 0.25 s
    joy = JoystickLog(t, np.where(pulses, 0.7, 0.0), np.zeros_like(t), np.where(t < 2.0, 1, 0))
    seg = control_segments(joy)
    assert seg["mode"].tolist() == [1, 0]
    assert seg["start_s"].iat[0] == pytest.approx(0.5, abs=0.011) and seg["end_s"].iat[0] < 2.0


def test_planning_glance_after_the_first_motion_is_counted_but_not_the_thesis_figure():
    joy, robot = _logs()
    seq = [(2.2, 2.6, "fork_tip"), (5.1, 5.3, "fork_tip"), (5.4, 5.6, "morsel_1"), (5.7, 5.9, "fork_tip")]  # still 5-6 s
    res = analyze_glances(*_fix(seq), "morsel_1", joy, robot)
    assert res.summary["n_planning"] == 1 and not res.summary["has_planning_glance"]
