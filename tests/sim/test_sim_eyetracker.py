"""Eye-tracker error model: noise and calibration-offset magnitudes, blinks, dropouts, exactness without errors."""

import numpy as np
import pytest

from gazeassist.base import CameraModel
from gazeassist.sim.eyetracker import (
    EyeTracker,
    TrackerParams,
    angles_deg_to_rays,
    rays_to_angles_deg,
    sample_tracker,
)

CAM = CameraModel(1280, 720, np.array([[830.0, 0, 640], [0, 830.0, 360], [0, 0, 1]]),
                  np.array([-0.13, 0.1, 0.0, 0.0, -0.02]))


def track(params, duration_s, seed=0, rays_fn=None):
    rng = np.random.default_rng(seed)
    et = EyeTracker(CAM, params, rng)
    t = np.arange(int(duration_s * params.rate_hz)) / params.rate_hz
    ang = np.column_stack([8 * np.sin(0.3 * t), 5 * np.cos(0.2 * t)])
    rays = angles_deg_to_rays(ang) if rays_fn is None else rays_fn(t)
    outs = [et.measure(t[i:i + 10], rays[i:i + 10]) for i in range(0, len(t), 10)]
    cat = {f: np.concatenate([getattr(o, f) for o in outs]) for f in outs[0].__dataclass_fields__}
    return t, rays, cat


def test_angles_round_trip():
    ang = np.array([[0.0, 0.0], [10.0, -5.0], [-30.0, 20.0]])
    np.testing.assert_allclose(rays_to_angles_deg(angles_deg_to_rays(ang)), ang, atol=1e-9)


def test_without_errors_reports_the_true_pixel():
    p = TrackerParams(noise_deg=0.0, offset_deg=0.0, drift_deg_per_min=0.0, blink_rate_hz=0.0,
                      lowconf_rate_hz=0.0, dropout_prob=0.0)
    _, rays, out = track(p, 5.0)
    np.testing.assert_allclose(out["x_px"], out["true_x_px"], atol=1e-6)
    np.testing.assert_allclose(out["y_px"], out["true_y_px"], atol=1e-6)
    np.testing.assert_allclose(np.column_stack([out["true_x_px"], out["true_y_px"]]), CAM.rays_to_pixels(rays), atol=1e-9)
    assert np.all(out["confidence"] >= 0.8)


@pytest.mark.parametrize("noise_deg", [0.5, 1.0])
def test_noise_magnitude(noise_deg):
    p = TrackerParams(noise_deg=noise_deg, offset_deg=1.5, drift_deg_per_min=0.0, blink_rate_hz=0.0,
                      lowconf_rate_hz=0.0, dropout_prob=0.0)
    _, rays, out = track(p, 150.0, seed=1)
    meas = rays_to_angles_deg(CAM.pixels_to_rays(np.column_stack([out["x_px"], out["y_px"]])))
    err = meas - rays_to_angles_deg(rays) - out["offset_deg"]
    rms = np.sqrt(np.mean(np.sum(err**2, axis=1)))
    assert rms == pytest.approx(noise_deg, rel=0.2)
    # most of it is slow: sample-to-sample differences are far smaller than the spread
    s2s = np.sqrt(np.mean(np.sum(np.diff(err, axis=0) ** 2, axis=1)))
    assert s2s < 0.35 * rms


def test_offset_starts_at_magnitude_drifts_slowly_and_stays_capped():
    p = TrackerParams(noise_deg=0.0, offset_deg=2.0, drift_deg_per_min=3.0, max_offset_deg=3.0,
                      blink_rate_hz=0.0, lowconf_rate_hz=0.0, dropout_prob=0.0)
    _, _, out = track(p, 120.0, seed=2)
    mag = np.linalg.norm(out["offset_deg"], axis=1)
    assert mag[0] == pytest.approx(2.0, abs=0.01)
    assert mag.max() <= 3.0 + 1e-9
    per_s = np.linalg.norm(out["offset_deg"][120:] - out["offset_deg"][:-120], axis=1)
    assert per_s.max() <= 3.0 / 60.0 + 1e-6  # no faster than the drift speed
    assert np.linalg.norm(out["offset_deg"][-1] - out["offset_deg"][0]) > 0.5  # but it does move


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


def test_population_of_sessions_is_in_range():
    rng = np.random.default_rng(0)
    ps = [sample_tracker(rng) for _ in range(50)]
    assert all(0.5 <= p.noise_deg <= 1.0 for p in ps)
    assert len({round(p.offset_deg, 6) for p in ps}) == 50
