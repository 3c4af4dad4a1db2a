"""Eye-tracker error model: each systematic error alone (rotation, image shift, parallax, drift), noise, blinks,
dropouts, exactness without errors, and that the errors together are not one rotation."""

from dataclasses import replace

import numpy as np
import pytest

from gazeassist.base import CameraModel
from gazeassist.sim.eyetracker import (
    EyeTracker,
    TrackerParams,
    angles_deg_to_rays,
    rays_to_angles_deg,
    parallax_rays,
    sample_tracker,
)

CAM = CameraModel(1280, 720, np.array([[830.0, 0, 640], [0, 830.0, 360], [0, 0, 1]]),
                  np.array([-0.13, 0.1, 0.0, 0.0, -0.02]))


#: No error at all: the base the single-error tests switch one knob on from.
CLEAN = TrackerParams(noise_deg=0.0, offset_deg=0.0, shift_px=0.0, eye_offset_m=(0.0, 0.0, 0.0), drift_deg_per_min=0.0,
                      blink_rate_hz=0.0, lowconf_rate_hz=0.0, dropout_prob=0.0)


def angle_error_deg(out, rays):
    """(n,) angle between the measured and the true ray, degrees."""
    meas = CAM.pixels_to_rays(np.column_stack([out["x_px"], out["y_px"]]))
    return np.degrees(np.arccos(np.clip(np.sum(meas * rays, axis=1), -1, 1)))


def track(params, duration_s, seed=0, rays_fn=None, depth_fn=None):
    rng = np.random.default_rng(seed)
    et = EyeTracker(CAM, params, rng)
    t = np.arange(int(duration_s * params.rate_hz)) / params.rate_hz
    ang = np.column_stack([8 * np.sin(0.3 * t), 5 * np.cos(0.2 * t)])
    rays = angles_deg_to_rays(ang) if rays_fn is None else rays_fn(t)
    depth = None if depth_fn is None else depth_fn(t)
    outs = [et.measure(t[i:i + 10], rays[i:i + 10], None if depth is None else depth[i:i + 10]) for i in range(0, len(t), 10)]
    cat = {f: np.concatenate([getattr(o, f) for o in outs]) for f in outs[0].__dataclass_fields__}
    return t, rays, cat


def test_angles_round_trip():
    ang = np.array([[0.0, 0.0], [10.0, -5.0], [-30.0, 20.0]])
    np.testing.assert_allclose(rays_to_angles_deg(angles_deg_to_rays(ang)), ang, atol=1e-9)


def test_without_errors_reports_the_true_pixel():
    _, rays, out = track(CLEAN, 5.0, depth_fn=lambda t: 0.3 + 0.1 * t)
    np.testing.assert_allclose(out["x_px"], out["true_x_px"], atol=1e-6)
    np.testing.assert_allclose(out["y_px"], out["true_y_px"], atol=1e-6)
    np.testing.assert_allclose(np.column_stack([out["true_x_px"], out["true_y_px"]]), CAM.rays_to_pixels(rays), atol=1e-9)
    np.testing.assert_allclose(out["offset_deg"], 0.0, atol=1e-6)
    assert np.all(out["confidence"] >= 0.8)


@pytest.mark.parametrize("noise_deg", [0.5, 1.0])
def test_noise_magnitude(noise_deg):
    p = replace(TrackerParams(noise_deg=noise_deg, drift_deg_per_min=0.0), blink_rate_hz=0.0, lowconf_rate_hz=0.0,
                dropout_prob=0.0)
    _, rays, out = track(p, 150.0, seed=1, depth_fn=lambda t: 0.5 + 0.2 * np.sin(t))
    meas = rays_to_angles_deg(CAM.pixels_to_rays(np.column_stack([out["x_px"], out["y_px"]])))
    err = meas - rays_to_angles_deg(rays) - out["offset_deg"]
    rms = np.sqrt(np.mean(np.sum(err**2, axis=1)))
    assert rms == pytest.approx(noise_deg, rel=0.2)
    # most of it is slow: sample-to-sample differences are far smaller than the spread
    s2s = np.sqrt(np.mean(np.sum(np.diff(err, axis=0) ** 2, axis=1)))
    assert s2s < 0.35 * rms


def test_rotation_offset_alone_is_a_constant_angle():
    _, rays, out = track(replace(CLEAN, offset_deg=0.8), 5.0, seed=4)
    err = angle_error_deg(out, rays)
    np.testing.assert_allclose(err, 0.8, atol=0.02)  # az/el offsets are not exactly great-circle angles off-axis
    np.testing.assert_allclose(np.linalg.norm(out["offset_deg"], axis=1), 0.8, atol=1e-6)


def test_image_shift_alone_is_a_constant_pixel_offset_whose_angle_depends_on_where_it_is():
    # a ray sweep from the centre out to 35 degrees: the same pixel shift is a smaller angle
    # at the edge (tan and the barrel distortion both shrink the pixels per degree there)
    rays_fn = lambda t: angles_deg_to_rays(np.column_stack([35.0 * t / t[-1], np.zeros_like(t)]))  # noqa: E731
    _, rays, out = track(replace(CLEAN, shift_px=10.0), 5.0, seed=5, rays_fn=rays_fn)
    d = np.column_stack([out["x_px"] - out["true_x_px"], out["y_px"] - out["true_y_px"]])
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 10.0, atol=1e-6)
    np.testing.assert_allclose(d, np.broadcast_to(d[0], d.shape), atol=1e-6)
    err = angle_error_deg(out, rays)
    assert err[0] == pytest.approx(np.degrees(np.arctan(10.0 / 830.0)), rel=0.02)
    assert err[-1] < 0.85 * err[0]


@pytest.mark.parametrize("baseline_m", [0.02, 0.03])
def test_parallax_is_zero_at_the_calibration_depth_and_grows_off_it(baseline_m):
    p = replace(CLEAN, eye_offset_m=(0.0, baseline_m, 0.0), calibration_depth_m=1.0)
    depths = np.array([0.35, 0.5, 0.7, 1.0, 1.5, 3.0])
    rays = np.tile([0.0, 0.0, 1.0], (len(depths), 1))
    et = EyeTracker(CAM, p, np.random.default_rng(0))
    out = et.measure(np.arange(len(depths)) / 120.0, rays, depths)
    err = angle_error_deg(vars(out), rays)
    # |b| (1/d - 1/d_cal) for an eye at distance b from the camera, perpendicular to the ray
    expected = np.degrees(baseline_m * np.abs(1.0 / depths - 1.0))
    np.testing.assert_allclose(err, expected, rtol=0.05, atol=1e-3)
    assert err[3] < 0.01  # the calibration depth is the eye's distance, 1 mm off the camera's here
    assert err[0] > 1.8  # several degrees close to the eyes (the arm's hand)
    np.testing.assert_allclose(np.linalg.norm(out.parallax_deg, axis=1), err, atol=0.01)


def test_parallax_rays_follow_the_geometry_exactly():
    e = np.array([0.01, 0.025, -0.005])
    rays = angles_deg_to_rays(np.array([[10.0, -5.0], [-20.0, 15.0]]))
    depth = np.array([0.4, 2.0])
    got = parallax_rays(rays, depth, e, 0.8)
    # the eye looks at the true point; the mapper reports the point 0.8 m along that look
    for r, d, g in zip(rays, depth, got):
        look = r * d - e
        q = e + 0.8 * look / np.linalg.norm(look)
        np.testing.assert_allclose(g, q / np.linalg.norm(q), atol=1e-12)


def test_drift_starts_at_zero_moves_no_faster_than_its_speed_and_stays_capped():
    p = replace(CLEAN, drift_deg_per_min=3.0, max_drift_deg=1.0)
    _, _, out = track(p, 120.0, seed=2)
    mag_px = np.linalg.norm(out["shift_px"], axis=1)
    f = 830.0
    assert mag_px[0] <= 1.001 * f * np.tan(np.radians(3.0 / 60.0 / 120.0))  # one sample's worth
    assert mag_px.max() <= f * np.tan(np.radians(1.0)) + 1e-6
    per_s = np.linalg.norm(out["shift_px"][120:] - out["shift_px"][:-120], axis=1)
    assert per_s.max() <= f * np.tan(np.radians(3.0 / 60.0)) + 1e-6
    assert mag_px.max() > 0.9 * f * np.tan(np.radians(1.0))  # it does get there in two minutes


def test_errors_together_are_not_a_single_rotation():
    """The offset-estimating labeler fits one az/el offset: the simulated tracker must not be that model."""
    p = replace(CLEAN, offset_deg=0.4, shift_px=6.0, eye_offset_m=(0.008, 0.024, 0.0), calibration_depth_m=1.0)
    n = 400
    rng = np.random.default_rng(7)
    ang = np.column_stack([rng.uniform(-30, 30, n), rng.uniform(-15, 20, n)])
    rays = angles_deg_to_rays(ang)
    depth = rng.choice([0.4, 0.75, 1.5], n)
    out = EyeTracker(CAM, p, np.random.default_rng(1)).measure(np.arange(n) / 120.0, rays, depth)
    err = out.offset_deg
    resid = err - err.mean(axis=0)  # the best constant az/el offset, in the least-squares sense
    assert np.sqrt(np.mean(np.sum(resid**2, axis=1))) > 0.4
    # at the calibration depth and near the centre, the total is Pupil Core's ~0.6 deg
    centre = (depth == 0.75) & (np.abs(ang).max(axis=1) < 10)
    assert 0.3 < np.median(np.linalg.norm(err[centre], axis=1)) < 1.3


def test_blinks_lowconfidence_and_dropouts():
    p = TrackerParams(blink_rate_hz=0.3, lowconf_rate_hz=0.1, dropout_prob=0.01)
    _, _, out = track(p, 200.0, seed=3)
    lost = np.isnan(out["x_px"])
    assert np.array_equal(lost, out["blink"] | out["dropout"])
    assert np.all(out["confidence"][out["blink"]] <= 0.1)
    assert np.all(out["confidence"][out["dropout"]] == 0.0)
    assert np.all((out["confidence"] >= 0) & (out["confidence"] <= 1))
    # blink count ~ rate x duration: count starts of blink runs
    starts = np.flatnonzero(np.diff(out["blink"].astype(int)) == 1)
    assert 30 < len(starts) < 95
    assert 0.005 < out["dropout"].mean() < 0.015
    clean = ~(out["blink"] | out["low_confidence"] | out["dropout"])
    assert out["confidence"][clean].min() >= 0.8
    assert out["confidence"][out["low_confidence"]].max() <= 0.6


def test_population_of_sessions_is_spread_around_the_typical_tracker():
    rng = np.random.default_rng(0)
    ps = [sample_tracker(rng) for _ in range(50)]
    assert all(0.5 <= p.noise_deg <= 1.0 for p in ps)
    assert len({round(p.offset_deg, 6) for p in ps}) == 50
    assert all(0.2 <= p.offset_deg <= 0.6 and 3.0 <= p.shift_px <= 9.0 for p in ps)
    assert all(0.6 <= p.calibration_depth_m <= 2.0 for p in ps)
    assert all(0.8 * 0.0253 - 1e-3 <= p.parallax_baseline_m <= 1.2 * 0.0253 + 1e-3 for p in ps)
    # a knob at zero switches that error off in every session
    off = replace(TrackerParams(), shift_px=0.0, eye_offset_m=(0.0, 0.0, 0.0))
    qs = [sample_tracker(rng, off) for _ in range(20)]
    assert all(q.shift_px == 0.0 and q.parallax_baseline_m == 0.0 for q in qs)
    assert all(q.offset_deg > 0 for q in qs)


def test_ground_truth_offset_is_the_measured_minus_true_angle_without_noise():
    """offset_deg (all systematic parts) agrees with undistorting the measured pixel, across the image."""
    p = replace(CLEAN, offset_deg=0.5, shift_px=40.0, eye_offset_m=(0.01, 0.025, 0.0), calibration_depth_m=0.8)
    n = 300
    rng = np.random.default_rng(3)
    ang = np.column_stack([rng.uniform(-35, 35, n), rng.uniform(-20, 20, n)])
    rays = angles_deg_to_rays(ang)
    out = EyeTracker(CAM, p, np.random.default_rng(2)).measure(np.arange(n) / 120.0, rays, rng.uniform(0.3, 2.0, n))
    exact = rays_to_angles_deg(CAM.pixels_to_rays(np.column_stack([out.x_px, out.y_px]))) - ang
    np.testing.assert_allclose(out.offset_deg, exact, atol=0.01)
