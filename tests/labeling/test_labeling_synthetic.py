"""The synthetic labeling benchmark's generator recovers the parameters it is given.

Every property here is one the docstring of :func:`make_synthetic` promises (segmentation,
keypoint walks, the offset's size and model, the pixel noise, the saccade interpolation, the
layout of the concatenated recording), checked from the generated data alone.
"""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.labeling.synthetic import GAP_S, default_camera, make_synthetic


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between unit rays, degrees (row by row)."""
    return np.rad2deg(np.arccos(np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)))


def _target_px(d) -> np.ndarray:
    """(n, 2) pixel position of each fixation sample's true keypoint (NaN in saccades)."""
    n_kp = len(d.names)
    kxy = np.column_stack([d.keypoints.x_px, d.keypoints.y_px]).reshape(len(d.gaze), n_kp, 2)
    out = np.full((len(d.gaze), 2), np.nan)
    fix = d.sample_label >= 0
    out[fix] = kxy[np.flatnonzero(fix), d.sample_label[fix]]
    return out


def _clean():
    """No noise, no offset: fixation gaze is exactly on its keypoint.

    Built in each test, not in a fixture: mutmut picks the tests to run against a mutant
    by which tests called the function, and a fixture's call is credited to the first test
    that set it up only (the others would never run against the generator's mutants)."""
    return make_synthetic(n_trajectories=3, n_samples=300, noise_deg=0.0, offset_deg=0.0, saccade_samples=3, seed=5)


def test_default_camera_is_the_pupil_core_like_pinhole():
    cam = default_camera()
    assert (cam.width, cam.height) == (1280, 720)
    assert cam.fx == pytest.approx(830.0)
    assert make_synthetic(n_trajectories=1, n_samples=10).camera.fx == pytest.approx(830.0)


def test_defaults_one_trajectory():
    """The documented defaults: 1000 samples at 30 Hz, 4 keypoints, 1 saccade sample,
    200 trajectories (the last one counted without generating all 200 000 samples twice)."""
    d = make_synthetic(n_trajectories=1)
    assert len(d.gaze) == 1000
    assert np.allclose(np.diff(d.gaze.timestamp_s), 1 / 30.0)
    assert d.names == ("kp0", "kp1", "kp2", "kp3")
    assert len(d.keypoints) == 4000
    # the default walk: 4 px per frame and axis
    x = d.keypoints.x_px.reshape(1000, 4)
    assert np.std(np.diff(x, axis=0)) == pytest.approx(4.0, rel=0.1)
    # the default seed is 0
    np.testing.assert_array_equal(d.gaze.x_px, make_synthetic(n_trajectories=1, seed=0).gaze.x_px)
    starts, ends = d.fixations.extra["start_index"], d.fixations.extra["end_index"]
    assert np.all(starts[1:] - ends[:-1] == 1)
    # no offset by default: the median fixation gaze - keypoint distance is the noise
    # (0.5° per axis at f = 830 px: 7.24 px; the distance of a 2-D Gaussian has median 1.177 σ)
    fix = d.sample_label >= 0
    err = np.linalg.norm(d.gaze.xy_px - _target_px(d), axis=1)[fix]
    assert np.median(err) == pytest.approx(1.1774 * np.deg2rad(0.5) * 830.0, rel=0.1)


def test_default_trajectory_count():
    d = make_synthetic(n_samples=2, median_fixation_s=0.05, fixation_range_s=(0.05, 0.05))
    assert len(d.gaze) == 400
    assert set(np.unique(d.sample_trajectory)) == set(range(200))


def test_recording_layout_trajectories_separated_by_the_gap():
    d = _clean()
    t = d.gaze.timestamp_s
    assert len(t) == 900
    assert t[0] == 0.0
    steps = np.diff(t)
    # within a trajectory: 1 / rate; between trajectories: GAP_S
    assert np.allclose(steps[[299, 599]], GAP_S)
    assert np.allclose(np.delete(steps, [299, 599]), 1 / 30.0)
    assert np.array_equal(d.sample_trajectory, np.repeat([0, 1, 2], 300))
    assert np.all(d.gaze.confidence == 1.0)
    # every keypoint in every frame, at the gaze timestamps, names in order
    assert np.array_equal(d.keypoints.timestamp_s, np.repeat(t, 4))
    assert np.array_equal(d.keypoints.name, np.tile(["kp0", "kp1", "kp2", "kp3"], 900))


def test_rate_hz_sets_the_sample_period():
    d = make_synthetic(n_trajectories=2, n_samples=50, rate_hz=60.0, seed=1)
    assert np.allclose(np.diff(d.gaze.timestamp_s)[:49], 1 / 60.0)
    assert d.gaze.timestamp_s[50] - d.gaze.timestamp_s[49] == pytest.approx(GAP_S)


def test_fixation_table_matches_the_sample_labels():
    d = _clean()
    f = d.fixations
    t = d.gaze.timestamp_s
    lo, hi = f.extra["start_index"], f.extra["end_index"]
    assert np.array_equal(f.extra["fixation_id"], np.arange(len(f)))
    assert np.array_equal(f.extra["n_samples"], hi - lo)
    assert np.all(hi > lo)
    assert np.array_equal(f.start_s, t[lo])
    assert np.array_equal(f.end_s, t[hi - 1])
    assert np.array_equal(f.extra["duration_s"], f.end_s - f.start_s)
    covered = np.zeros(len(t), dtype=bool)
    for i in range(len(f)):
        seg = slice(lo[i], hi[i])
        lab = d.sample_label[seg]
        assert np.all(lab == lab[0])
        assert f.extra["label"][i] == d.names[lab[0]]
        assert np.all(d.sample_trajectory[seg] == f.extra["trajectory"][i])
        # the fixation's position is the mean of its samples' gaze
        assert f.x_px[i] == pytest.approx(d.gaze.x_px[seg].mean(), abs=1e-9)
        assert f.y_px[i] == pytest.approx(d.gaze.y_px[seg].mean(), abs=1e-9)
        covered[seg] = True
    # the samples outside every fixation are the saccades (label -1), and only those
    assert np.array_equal(~covered, d.sample_label == -1)
    assert f.extra["label"].dtype.kind == "U"
    for key in ("fixation_id", "n_samples", "start_index", "end_index", "trajectory"):
        assert f.extra[key].dtype == np.int64


def test_saccades_have_the_given_length_and_fixations_start_each_trajectory():
    d = _clean()
    f = d.fixations
    lo, hi, traj = f.extra["start_index"], f.extra["end_index"], f.extra["trajectory"]
    same = traj[1:] == traj[:-1]
    assert np.all((lo[1:] - hi[:-1])[same] == 3)
    first = np.r_[True, ~same]
    assert np.array_equal(lo[first], [0, 300, 600])
    # a trajectory's last fixation is cut at its end or followed by at most the saccade
    last = np.r_[~same, True]
    assert np.all((np.array([300, 600, 900]) - hi[last] >= 0) & (np.array([300, 600, 900]) - hi[last] <= 3))


def test_fixation_durations_follow_the_clipped_log_normal():
    d = make_synthetic(n_trajectories=40, n_samples=1000, seed=2)
    f = d.fixations
    hi, traj = f.extra["end_index"], f.extra["trajectory"]
    # leave out each trajectory's last fixation (cut at the trajectory's end)
    whole = np.r_[traj[1:] == traj[:-1], False]
    n = f.extra["n_samples"][whole]
    assert n.min() == 6 and n.max() <= 36  # round(0.2 s · 30 Hz), round(1.2 s · 30 Hz)
    assert np.median(n) / 30.0 == pytest.approx(0.4, abs=0.02)
    # log-normal σ = 0.4: the inter-quartile ratio is exp(2 · 0.6745 · 0.4) = 1.715
    q25, q75 = np.percentile(n, [25, 75])
    assert q75 / q25 == pytest.approx(1.715, rel=0.12)
    assert (hi[~whole] <= (traj[~whole] + 1) * 1000).all()


def test_fixation_range_and_median_are_honoured():
    d = make_synthetic(n_trajectories=10, n_samples=600, median_fixation_s=1.0, fixation_range_s=(0.5, 0.7), seed=3)
    f = d.fixations
    whole = np.r_[f.extra["trajectory"][1:] == f.extra["trajectory"][:-1], False]
    n = f.extra["n_samples"][whole]
    # a median of 1 s clipped to at most 0.7 s: nearly every fixation is the longest one
    assert n.min() >= 15 and n.max() == 21
    assert np.mean(n == 21) > 0.75


def test_targets_are_uniform_over_the_keypoints():
    d = make_synthetic(n_trajectories=30, n_samples=500, n_keypoints=3, seed=4)
    assert d.names == ("kp0", "kp1", "kp2")
    counts = np.array([np.sum(d.fixations.extra["label"] == k) for k in d.names])
    assert counts.sum() == len(d.fixations)
    assert np.all(np.abs(counts / counts.sum() - 1 / 3) < 0.05)


def test_keypoints_walk_inside_the_image_with_the_given_step():
    d = make_synthetic(n_trajectories=20, n_samples=400, walk_px=6.0, seed=6)
    cam = d.camera
    x = d.keypoints.x_px.reshape(20, 400, 4)
    y = d.keypoints.y_px.reshape(20, 400, 4)
    assert x.min() >= 0 and x.max() <= cam.width
    assert y.min() >= 0 and y.max() <= cam.height
    # starts uniform in the image: mean at the centre, spread W / sqrt(12)
    assert x[:, 0].mean() == pytest.approx(640, abs=80)
    assert y[:, 0].mean() == pytest.approx(360, abs=45)
    assert x[:, 0].std() == pytest.approx(1280 / np.sqrt(12), rel=0.15)
    # the first step is zero (steps[0] = 0): the frames 0 and 1 differ by one step only
    dx = np.diff(x, axis=1)
    dy = np.diff(y, axis=1)
    # reflections only shorten a step: the steps' spread is the walk's σ
    assert np.std(dx) == pytest.approx(6.0, rel=0.05)
    assert np.std(dy) == pytest.approx(6.0, rel=0.05)
    assert abs(np.mean(dx)) < 0.2


def test_keypoints_reflect_at_the_border():
    """A walk much larger than the image still stays inside it, and reaches both halves."""
    d = make_synthetic(n_trajectories=2, n_samples=300, walk_px=400.0, seed=7)
    x, y = d.keypoints.x_px, d.keypoints.y_px
    assert x.min() >= 0 and x.max() <= 1280 and y.min() >= 0 and y.max() <= 720
    assert np.mean(x > 640) == pytest.approx(0.5, abs=0.1)
    assert np.mean(y > 360) == pytest.approx(0.5, abs=0.1)


def test_no_noise_no_offset_puts_gaze_on_the_keypoint():
    d = _clean()
    fix = d.sample_label >= 0
    assert np.allclose(d.gaze.xy_px[fix], _target_px(d)[fix], atol=1e-6)


def test_saccade_samples_move_linearly_between_the_fixations():
    d = _clean()
    f = d.fixations
    xy = d.gaze.xy_px
    lo, hi, traj = f.extra["start_index"], f.extra["end_index"], f.extra["trajectory"]
    n_checked = 0
    for i in range(len(f) - 1):
        if traj[i] != traj[i + 1]:
            continue
        a, b = xy[hi[i] - 1], xy[lo[i + 1]]
        for j, s in enumerate(range(hi[i], lo[i + 1])):
            w = (j + 1) / 4.0
            assert np.allclose(xy[s], (1 - w) * a + w * b, atol=1e-9)
            n_checked += 1
    assert n_checked > 30
    assert np.all(np.isfinite(xy))


@pytest.mark.parametrize("offset_deg", [3.0, 12.0])
def test_rotation_offset_has_the_given_angle(offset_deg):
    d = make_synthetic(n_trajectories=4, n_samples=200, noise_deg=0.0, offset_deg=offset_deg, seed=9)
    cam = d.camera
    fix = d.sample_label >= 0
    g = cam.pixels_to_rays(d.gaze.xy_px[fix])
    k = cam.pixels_to_rays(_target_px(d)[fix])
    # a rotation by θ turns a ray v by the angle with cos = cos θ + (1 − cos θ)(a·v)²: θ for a
    # ray perpendicular to the axis (the view direction z is), less for the others
    ang = _angle_deg(g, k)
    assert ang.max() <= offset_deg + 1e-9
    assert ang.max() > 0.9 * offset_deg
    # one rotation per trajectory, about an axis (cos φ, sin φ, 0) perpendicular to the view;
    # different trajectories have different directions
    from scipy.spatial.transform import Rotation

    axes = []
    for tr in range(4):
        sel = d.sample_trajectory[fix] == tr
        R, _ = Rotation.align_vectors(g[sel], k[sel])
        rv = R.as_rotvec()
        assert np.linalg.norm(rv) == pytest.approx(np.deg2rad(offset_deg), abs=1e-9)
        assert abs(rv[2]) < 1e-9
        assert np.allclose(R.apply(k[sel]), g[sel], atol=1e-9)
        a = rv / np.linalg.norm(rv)
        c = np.cos(np.deg2rad(offset_deg))
        assert np.allclose(np.cos(np.deg2rad(ang[sel])), c + (1 - c) * (k[sel] @ a) ** 2, atol=1e-9)
        axes.append(a)
    assert np.linalg.norm(axes[0] - axes[1]) > 1e-3


@pytest.mark.parametrize("offset_deg", [4.0, 10.0])
def test_pixel_offset_is_a_constant_shift_of_f_tan(offset_deg):
    d = make_synthetic(n_trajectories=4, n_samples=200, noise_deg=0.0, offset_deg=offset_deg,
                       offset_model="pixels", seed=9)
    fix = d.sample_label >= 0
    shift = d.gaze.xy_px[fix] - _target_px(d)[fix]
    assert np.allclose(np.linalg.norm(shift, axis=1), 830.0 * np.tan(np.deg2rad(offset_deg)), atol=1e-9)
    for tr in range(4):
        s = shift[d.sample_trajectory[fix] == tr]
        assert np.allclose(s, s[0], atol=1e-9)
    # at the image centre the pixel shift is the rotation's: the same direction as the
    # rotation model's offset of a point near the centre (x right, y down; axis (c, s, 0)
    # turns the forward ray toward (s, -c) in the image)
    r = make_synthetic(n_trajectories=4, n_samples=200, noise_deg=0.0, offset_deg=offset_deg, seed=9)
    rs = r.gaze.xy_px[fix] - _target_px(r)[fix]
    kp = _target_px(r)[fix]
    near = np.linalg.norm(kp - [640, 360], axis=1) < 60
    assert near.sum() > 0
    ang = lambda v: np.arctan2(v[:, 1], v[:, 0])  # noqa: E731
    diff = np.angle(np.exp(1j * (ang(rs[near]) - ang(shift[near]))))
    assert np.all(np.abs(diff) < 0.05)


def test_offset_changes_only_the_gaze():
    """For a fixed seed every other draw is the same: keypoints, segmentation, labels, noise."""
    a = make_synthetic(n_trajectories=3, n_samples=200, offset_deg=0.0, seed=11)
    b = make_synthetic(n_trajectories=3, n_samples=200, offset_deg=15.0, seed=11)
    assert np.array_equal(a.keypoints.x_px, b.keypoints.x_px)
    assert np.array_equal(a.sample_label, b.sample_label)
    assert np.array_equal(a.fixations.start_s, b.fixations.start_s)
    assert np.array_equal(a.fixations.extra["label"], b.fixations.extra["label"])
    assert not np.allclose(a.gaze.x_px, b.gaze.x_px)
    # noise is the same draw: gaze(offset, noise) - gaze(offset, no noise) is equal
    an = make_synthetic(n_trajectories=3, n_samples=200, offset_deg=0.0, noise_deg=0.0, seed=11)
    bn = make_synthetic(n_trajectories=3, n_samples=200, offset_deg=15.0, noise_deg=0.0, seed=11)
    assert np.allclose(a.gaze.xy_px - an.gaze.xy_px, b.gaze.xy_px - bn.gaze.xy_px, atol=1e-9)


@pytest.mark.parametrize("noise_deg", [0.5, 2.0])
def test_pixel_noise_has_the_given_spread(noise_deg):
    noisy = make_synthetic(n_trajectories=10, n_samples=300, noise_deg=noise_deg, seed=12)
    clean = make_synthetic(n_trajectories=10, n_samples=300, noise_deg=0.0, seed=12)
    e = noisy.gaze.xy_px - clean.gaze.xy_px
    sigma = np.deg2rad(noise_deg) * 830.0
    assert np.std(e[:, 0]) == pytest.approx(sigma, rel=0.05)
    assert np.std(e[:, 1]) == pytest.approx(sigma, rel=0.05)
    assert abs(np.mean(e)) < 0.1 * sigma


def test_a_given_camera_is_used():
    from gazeassist.base.camera import CameraModel

    cam = CameraModel.pinhole(640, 480, 500.0)
    d = make_synthetic(n_trajectories=2, n_samples=200, camera=cam, noise_deg=1.0, walk_px=50.0, seed=13)
    assert d.camera is cam
    assert d.keypoints.x_px.max() <= 640 and d.keypoints.y_px.max() <= 480
    clean = make_synthetic(n_trajectories=2, n_samples=200, camera=cam, noise_deg=0.0, walk_px=50.0, seed=13)
    assert np.std(d.gaze.x_px - clean.gaze.x_px) == pytest.approx(np.deg2rad(1.0) * 500.0, rel=0.1)


def test_seed_reproduces_and_changes_the_data():
    a = make_synthetic(n_trajectories=1, n_samples=100, seed=14)
    b = make_synthetic(n_trajectories=1, n_samples=100, seed=14)
    c = make_synthetic(n_trajectories=1, n_samples=100, seed=15)
    assert np.array_equal(a.gaze.x_px, b.gaze.x_px)
    assert not np.array_equal(a.gaze.x_px, c.gaze.x_px)


def test_unknown_offset_model_is_refused():
    with pytest.raises(ValueError, match="offset_model must be 'pixels' or 'rotation', got 'shift'"):
        make_synthetic(n_trajectories=1, n_samples=20, offset_model="shift")


def test_a_fixation_is_at_least_one_sample():
    d = make_synthetic(n_trajectories=2, n_samples=30, fixation_range_s=(0.01, 0.01), saccade_samples=1, seed=16)
    assert np.all(d.fixations.extra["n_samples"] == 1)
    assert len(d.fixations) == 30  # fixation, saccade, fixation, ... : 15 per trajectory


def test_offset_directions_are_uniform_around_the_view_axis():
    """The offset's direction (the pixel shift's angle) is uniform on [0, 2π): equal shares
    in each of 8 sectors, and some in the first radian."""
    d = make_synthetic(n_trajectories=400, n_samples=8, noise_deg=0.0, offset_deg=5.0, offset_model="pixels",
                       median_fixation_s=0.2, fixation_range_s=(0.2, 0.2), seed=17)
    first = np.r_[True, d.sample_trajectory[1:] != d.sample_trajectory[:-1]]
    shift = (d.gaze.xy_px - _target_px(d))[first]
    ang = np.mod(np.arctan2(shift[:, 1], shift[:, 0]), 2 * np.pi)
    counts = np.histogram(ang, bins=8, range=(0, 2 * np.pi))[0]
    chi2 = np.sum((counts - 50.0) ** 2 / 50.0)
    assert chi2 < 24.3  # χ²(7) 99.9 % quantile
    assert np.mean(ang < 1.0) == pytest.approx(1 / (2 * np.pi), abs=0.06)


def test_every_frame_after_the_first_is_one_walk_step_on():
    """steps[0] = 0 (frame 0 is the start); every later frame, the second included, is one
    Gaussian step from the one before."""
    d = make_synthetic(n_trajectories=200, n_samples=3, walk_px=5.0, median_fixation_s=0.05,
                       fixation_range_s=(0.05, 0.05), seed=8)
    x = d.keypoints.x_px.reshape(200, 3, 4)
    assert np.std(x[:, 1] - x[:, 0]) == pytest.approx(5.0, rel=0.15)
    assert np.std(x[:, 2] - x[:, 1]) == pytest.approx(5.0, rel=0.15)
