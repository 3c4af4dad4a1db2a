"""Angular velocity: true deg/s, fallbacks at lost samples, smoothing, streaming twin."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gazeassist.events import angular_velocity_deg_s
from gazeassist.events.velocity import VelocityStream, link_mask, savgol_window_samples, smooth_rays, velocity_from_links, _check_window


def rays_from_angles(az_deg, el_deg=None):
    az = np.deg2rad(np.asarray(az_deg, float))
    el = np.zeros_like(az) if el_deg is None else np.deg2rad(np.asarray(el_deg, float))
    r = np.column_stack([np.tan(az), np.tan(el), np.ones_like(az)])
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def test_constant_rotation_gives_its_rate_in_deg_per_s():
    t = np.arange(50) / 500.0
    rays = rays_from_angles(100.0 * t)  # 100 deg/s horizontally
    v = angular_velocity_deg_s(rays, t)
    np.testing.assert_allclose(v, 100.0, rtol=1e-6)


def test_is_an_angle_not_a_cosine_distance():
    # ibmmpy's arcsin(1 - cos) would give ~theta^2/2: 0.5 deg steps at 100 Hz would be ~0.2 "deg/s".
    t = np.array([0.0, 0.01, 0.02])
    v = angular_velocity_deg_s(rays_from_angles([0.0, 0.5, 1.0]), t)
    np.testing.assert_allclose(v, 50.0, rtol=1e-6)


def test_diagonal_motion_uses_the_full_angle():
    t = np.arange(3) * 0.01
    a = np.array([0.0, 0.3, 0.6])
    v = angular_velocity_deg_s(rays_from_angles(a, a), t)
    assert v[1] == pytest.approx(math.hypot(0.3, 0.3) / 0.01, rel=1e-3)


def test_lost_samples_are_nan_and_neighbours_fall_back_to_one_side():
    t = np.arange(6) * 0.01
    rays = rays_from_angles([0, 1, 2, 3, 4, 5])
    rays[2] = np.nan
    v = angular_velocity_deg_s(rays, t)
    assert np.isnan(v[2])
    np.testing.assert_allclose(v[[0, 1, 3, 4, 5]], 100.0, rtol=1e-6)


def test_isolated_valid_sample_has_no_velocity():
    t = np.arange(3) * 0.01
    rays = rays_from_angles([0, 1, 2])
    rays[[0, 2]] = np.nan
    assert np.isnan(angular_velocity_deg_s(rays, t)).all()


def test_too_short_input():
    assert angular_velocity_deg_s(np.zeros((0, 3)), np.zeros(0)).shape == (0,)
    assert np.isnan(angular_velocity_deg_s(rays_from_angles([1.0]), np.zeros(1))).all()


def test_bad_shapes_and_windows_raise():
    with pytest.raises(ValueError):
        angular_velocity_deg_s(np.zeros((3, 2)), np.zeros(3))
    with pytest.raises(ValueError):
        angular_velocity_deg_s(rays_from_angles([0, 1, 2]), np.arange(3.0), savgol_window=4)


def test_savgol_reduces_noise_but_keeps_a_constant_rate():
    rng = np.random.default_rng(0)
    t = np.arange(400) / 500.0
    clean = rays_from_angles(20.0 * t)
    noisy = rays_from_angles(20.0 * t + rng.normal(0, 0.02, len(t)))
    raw = angular_velocity_deg_s(noisy, t)
    sm = angular_velocity_deg_s(noisy, t, savgol_window=11)
    assert np.nanstd(sm - 20.0) < 0.5 * np.nanstd(raw - 20.0)
    np.testing.assert_allclose(angular_velocity_deg_s(clean, t, savgol_window=11), 20.0, rtol=1e-3)


def test_savgol_window_in_seconds_is_rate_independent():
    assert savgol_window_samples(0.02, 1 / 500) == 11
    assert savgol_window_samples(0.02, 1 / 120) is None  # 3 samples: no smoothing
    assert savgol_window_samples(0.05, 1 / 120) == 7
    assert savgol_window_samples(None, 0.01) is None


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.tuples(st.floats(-20, 20), st.floats(-20, 20), st.booleans(), st.sampled_from([0.002, 0.004, 0.3])), min_size=1, max_size=80),
    st.sampled_from([None, 5, 9]),
)
def test_streaming_velocity_equals_batch(samples, window):
    az = np.array([s[0] for s in samples])
    el = np.array([s[1] for s in samples])
    rays = rays_from_angles(az, el)
    valid = np.array([s[2] for s in samples])
    rays[~valid] = np.nan
    t = np.cumsum([s[3] for s in samples])
    link = link_mask(valid, t, 0.1)
    vb = velocity_from_links(smooth_rays(rays, link, _check_window(window)), t, link)
    vs = VelocityStream(window, 0.1)
    out = []
    for i in range(len(t)):
        out += vs.push(float(t[i]), *map(float, rays[i]), bool(valid[i]))
    out += vs.flush()
    assert [o[0] for o in out] == list(range(len(t)))
    v = np.array([o[1] for o in out])
    np.testing.assert_array_equal(np.isnan(v), np.isnan(vb))
    np.testing.assert_allclose(v[~np.isnan(v)], vb[~np.isnan(vb)], rtol=1e-9, atol=1e-9)
