"""The pose Kalman filter on a known trajectory: smoothing, bridging a gap, gating, batch = streaming."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.scene.kalman import PoseKalmanFilter
from gazeassist.scene.pose import CameraPoseEstimate

SIG_P, SIG_R = 0.004, np.deg2rad(0.4)
V = np.array([0.03, -0.02, 0.01])  # m/s
W = np.array([0.05, 0.1, -0.08])  # rad/s
P0 = np.array([0.2, -1.0, 0.45])
R0 = Rotation.from_euler("xyz", [-120, 5, 20], degrees=True)


def truth(t):
    return P0 + V * t, Rotation.from_rotvec(W * t) * R0


def measurement(t, rng, *, offset_m=0.0):
    p, R = truth(t)
    cov = np.diag([SIG_P**2] * 3 + [SIG_R**2] * 3)
    return CameraPoseEstimate(
        True, p + rng.normal(0, SIG_P, 3) + offset_m, (Rotation.from_rotvec(rng.normal(0, SIG_R, 3)) * R).as_quat(), cov, 4, 16, 16, 0.5
    )


def _err(pose, t):
    p, R = truth(t)
    return np.linalg.norm(pose.position_m - p), (Rotation.from_quat(pose.rotation_xyzw) * R.inv()).magnitude()


@pytest.fixture
def run():
    rng = np.random.default_rng(0)
    t = np.arange(0, 6, 1 / 30)
    meas = [measurement(ti, rng) for ti in t]
    kf = PoseKalmanFilter(accel_m_s2=0.05, angular_accel_rad_s2=0.05, floor_position_m=0.0, floor_rotation_deg=0.0)
    return t, meas, kf


def test_filter_beats_raw_measurements_on_a_constant_velocity_path(run):
    t, meas, kf = run
    out = kf.run(t, meas)
    late = t > 1.0
    f = np.array([_err(o, ti) for o, ti in zip(out, t)])[late]
    r = np.array([[np.linalg.norm(m.position_m - truth(ti)[0]), (m.rotation * truth(ti)[1].inv()).magnitude()] for m, ti in zip(meas, t)])[late]
    assert np.sqrt(np.mean(f[:, 0] ** 2)) < 0.5 * np.sqrt(np.mean(r[:, 0] ** 2))
    assert np.sqrt(np.mean(f[:, 1] ** 2)) < 0.5 * np.sqrt(np.mean(r[:, 1] ** 2))
    assert all(o.status == "measured" for o in out)


def test_gap_is_bridged_with_growing_covariance(run):
    t, meas, kf = run
    gap = (t >= 3.0) & (t < 3.6)
    out = kf.run(t, [None if g else m for m, g in zip(meas, gap)])
    inside = [o for o, g in zip(out, gap) if g]
    assert all(o.valid and o.status == "predicted" for o in inside)
    traces = [np.trace(o.covariance) for o in inside]
    assert np.all(np.diff(traces) > 0)
    # the prediction stays within 3 sigma of the truth on the constant-velocity path
    for o, ti in zip(inside, t[gap]):
        e_p, e_r = _err(o, ti)
        assert e_p < 3 * o.position_std_m and e_r < 3 * np.deg2rad(o.rotation_std_deg)


def test_pose_becomes_invalid_after_the_longest_bridge(run):
    t, meas, kf = run
    kf.max_bridge_s = 0.5
    out = kf.run(t, [m if ti < 2.0 else None for m, ti in zip(meas, t)])
    t_last = t[t < 2.0][-1]
    for o, ti in zip(out, t):
        if abs(ti - t_last - 0.5) > 1e-6:  # away from the boundary instant
            assert o.valid == (ti - t_last < 0.5)
    assert np.all(np.isnan(out[-1].position_m))


def test_outlier_is_gated_and_leaves_the_state(run):
    t, meas, kf = run
    rng = np.random.default_rng(9)
    meas = list(meas)
    k = 90
    meas[k] = measurement(t[k], rng, offset_m=0.3)
    out = kf.run(t, meas)
    assert out[k].status == "rejected" and kf.n_rejected == 1
    assert _err(out[k], t[k])[0] < 0.01


def test_restart_after_repeated_rejections(run):
    t, meas, kf = run
    rng = np.random.default_rng(2)
    # the camera is suddenly 0.5 m elsewhere (a new track): after reinit_after rejections the filter follows
    meas = [m if i < 60 else measurement(ti, rng, offset_m=0.5) for i, (m, ti) in enumerate(zip(meas, t))]
    out = kf.run(t, meas)
    assert kf.n_restarts == 1
    assert [o.status for o in out[60 : 60 + kf.reinit_after]] == ["rejected"] * (kf.reinit_after - 1) + ["measured"]


def test_streaming_equals_batch(run):
    t, meas, kf = run
    meas = [None if 2.0 < ti < 2.3 else m for m, ti in zip(meas, t)]
    batch = kf.run(t, meas)
    live = PoseKalmanFilter(accel_m_s2=0.05, angular_accel_rad_s2=0.05, floor_position_m=0.0, floor_rotation_deg=0.0)
    for o, ti, m in zip(batch, t, meas):
        s = live.step(ti, m)
        assert s.status == o.status
        np.testing.assert_array_equal(s.position_m, o.position_m)
        np.testing.assert_array_equal(s.covariance, o.covariance)


def test_time_must_not_go_backwards(run):
    t, meas, kf = run
    kf.step(1.0, meas[30])
    kf.step(1.1, meas[33])
    with pytest.raises(ValueError, match="backwards"):
        kf.step(1.05, meas[31])


def test_smoother_beats_the_filter_and_bridges_gaps_better(run):
    t, meas, kf = run
    gap = (t >= 3.0) & (t < 3.6)
    meas = [None if g else m for m, g in zip(meas, gap)]
    filt = kf.run(t, meas)
    smooth = kf.run(t, meas, smooth=True)
    assert [s.status for s in smooth] == [f.status for f in filt]
    ef = np.array([_err(o, ti) for o, ti in zip(filt, t)])
    es = np.array([_err(o, ti) for o, ti in zip(smooth, t)])
    assert np.sqrt(np.mean(es[:, 0] ** 2)) < 0.8 * np.sqrt(np.mean(ef[:, 0] ** 2))
    assert np.sqrt(np.mean(es[gap, 1] ** 2)) < np.sqrt(np.mean(ef[gap, 1] ** 2))
    # smoothing uses the future as well: less uncertain everywhere but at the last frame
    tr_f = np.array([np.trace(o.covariance) for o in filt])
    tr_s = np.array([np.trace(o.covariance) for o in smooth])
    assert np.all(tr_s[:-1] <= tr_f[:-1] + 1e-15) and tr_s[-1] == pytest.approx(tr_f[-1])


def test_smoother_does_not_reach_across_a_lost_track(run):
    t, meas, kf = run
    kf.max_bridge_s = 0.3
    meas = [None if 2.0 <= ti < 3.0 else m for m, ti in zip(meas, t)]
    filt = kf.run(t, meas)
    smooth = kf.run(t, meas, smooth=True)
    lost = [k for k, o in enumerate(filt) if not o.valid]
    assert lost and all(not smooth[k].valid for k in lost)
    first_back = lost[-1] + 1
    # the new track's first frame is smoothed by its own future only; the old track's last frame is the filter's
    last_old = lost[0] - 1
    np.testing.assert_allclose(smooth[last_old].position_m, filt[last_old].position_m)
    assert smooth[first_back].valid
