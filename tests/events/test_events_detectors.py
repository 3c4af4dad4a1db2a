"""I-VT, I-DT and I-BMM on synthetic gaze with known fixations (120 Hz and 500 Hz)."""

import numpy as np
import pytest

from gazeassist.events import METHODS, detect_fixations, make_detector
from gazeassist.events.ibmm import mixture_threshold
from gazeassist.events.postprocess import FIX, NOISE, SAC

from events_testutil import boundary_errors


@pytest.mark.parametrize("method", [pytest.param(m, id=m) for m in METHODS])
@pytest.mark.parametrize("data", [pytest.param("gaze120", id="120Hz"), pytest.param("gaze500", id="500Hz")])
def test_fixation_boundaries_match_the_truth(method, data, request):
    gaze, truth = request.getfixturevalue(data)
    res = detect_fixations(gaze, request.getfixturevalue("camera"), method=method)
    fix = res.fixations
    errs = boundary_errors(fix, truth)
    # True fixations cut by a blink are excluded: their boundaries are the blink's.
    lost = truth.labels == NOISE
    t = gaze.timestamp_s
    clean = np.array([not lost[(t >= s) & (t <= e)].any() for s, e in zip(truth.fixation_start_s, truth.fixation_end_s)])
    found = errs[clean]
    assert np.isfinite(found).mean() >= 0.97  # almost every fixation found
    tol_s = 0.035 if method == "idt" else 0.02  # I-DT's window blurs the edges more
    assert np.nanmedian(found) <= tol_s / 2
    assert np.nanpercentile(found, 90) <= tol_s
    # About as many fixations as there are (no fragmentation, no merging).
    assert abs(len(fix) - len(truth.fixation_start_s)) <= 0.05 * len(truth.fixation_start_s) + 2


@pytest.mark.parametrize("method", METHODS)
def test_sample_labels_agree_with_the_truth(method, gaze500, camera):
    gaze, truth = gaze500
    ev = detect_fixations(gaze, camera, method=method).events.event
    assert len(ev) == len(gaze)
    assert (ev[truth.labels == NOISE] == "noise").all()
    agree = (ev[truth.labels == FIX] == "fixation").mean()
    assert agree > 0.9
    if method != "idt":
        assert (ev[truth.labels == SAC] == "saccade").mean() > 0.6


def test_ivt_threshold_moves_boundaries(gaze500, camera):
    gaze, _ = gaze500
    low = detect_fixations(gaze, camera, method="ivt", velocity_threshold_deg_s=20.0).events.event
    high = detect_fixations(gaze, camera, method="ivt", velocity_threshold_deg_s=150.0).events.event
    assert (high == "saccade").sum() < (low == "saccade").sum()


def test_idt_dispersion_threshold(gaze120, camera):
    gaze, _ = gaze120
    tight = detect_fixations(gaze, camera, method="idt", dispersion_threshold_deg=0.05)
    loose = detect_fixations(gaze, camera, method="idt", dispersion_threshold_deg=1.0)
    assert (tight.events.event == "fixation").sum() < 0.5 * (loose.events.event == "fixation").sum()


def test_ibmm_learns_a_threshold_between_fixation_and_saccade_speeds(gaze500, camera):
    gaze, _ = gaze500
    det = make_detector("ibmm", min_threshold_deg_s=1.0).fit(gaze, camera)
    mix = det.mixtures_["world"]
    assert mix["means"][0] < mix["means"][1]
    v = det.velocity(camera.pixels_to_rays(gaze.xy_px), ~gaze.lost, gaze.timestamp_s)
    thr = det.threshold_deg_s()
    # Fixation noise at 0.03 deg / 500 Hz is a few deg/s; saccades peak at hundreds.
    assert 5.0 < thr < 150.0
    assert np.nanpercentile(v, 50) < thr


def test_ibmm_linear_velocity_option(gaze500, camera):
    gaze, truth = gaze500
    res = detect_fixations(gaze, camera, method="ibmm", log_velocity=False)
    assert (res.events.event[truth.labels == FIX] == "fixation").mean() > 0.9


def test_ibmm_fit_on_a_calibration_window_applies_to_new_data(camera):
    from gazeassist.events.synthetic import synthetic_gaze

    calib, _ = synthetic_gaze(20.0, 120.0, camera, seed=10)
    test, truth = synthetic_gaze(30.0, 120.0, camera, seed=11)
    det = make_detector("ibmm", fit_window_s=10.0).fit(calib, camera)
    res = det.predict(test, camera)
    assert (res.events.event[truth.labels == FIX] == "fixation").mean() > 0.9


def test_mixture_threshold_is_where_posteriors_cross():
    thr = mixture_threshold(np.array([0.0, 10.0]), np.array([1.0, 1.0]), np.array([0.5, 0.5]))
    assert thr == pytest.approx(5.0, abs=0.01)
    # A heavier fast component moves the boundary towards the slow one.
    assert mixture_threshold(np.array([0.0, 10.0]), np.array([1.0, 1.0]), np.array([0.1, 0.9])) < 5.0


def test_pursuit_counts_as_fixation(camera):
    # 10 deg/s smooth pursuit for 0.8 s: one object kept in view -> fixation, not saccade.
    from gazeassist.base import GazeSamples

    t = np.arange(400) / 500.0
    az = np.deg2rad(10.0 * t)
    rays = np.column_stack([np.tan(az), np.zeros_like(az), np.ones_like(az)])
    px = camera.rays_to_pixels(rays)
    gaze = GazeSamples(t, px[:, 0], px[:, 1], np.ones(len(t)))
    for method in ("ivt", "idt"):
        res = detect_fixations(gaze, camera, method=method)
        assert (res.events.event == "fixation").mean() > 0.9, method
