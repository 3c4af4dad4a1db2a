"""I-VT, I-DT and I-BMM on synthetic gaze with known fixations (120 Hz and 500 Hz)."""

import numpy as np
import pytest

from gazeassist.base import GazeSamples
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
        # fixation or pursuit: both count as fixation; I-VT calls this 10 deg/s stretch pursuit
        # in its events (events/pursuit.py), I-DT (split off by default) fixation
        assert np.isin(res.events.event, ["fixation", "pursuit"]).mean() > 0.9, method


def _drifting_gaze(camera, rate_hz=400.0, duration_s=2.0, drift_deg_s=5.0):
    """Gaze drifting slowly (a fixation with drift) at ``rate_hz``: (timestamps, x_px, y_px)."""
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    az = np.deg2rad(drift_deg_s * t - 5.0)
    x = camera.K[0, 2] + camera.fx * np.tan(az)
    return t, x, np.full(len(t), camera.K[1, 2])


def test_idt_window_is_a_duration_not_a_sample_count(camera):
    # Pupil Core interleaves low-confidence monocular rows with the binocular ones, so the
    # usable stream is sparser than the median row spacing. The I-DT window must still
    # last min_duration_s (100 ms: 0.5° of drift here, a fixation), not a fixed number of
    # samples counted at the median spacing of all rows (41 samples, 300 ms, 1.5°).
    t, x, y = _drifting_gaze(camera)
    c = np.where(np.arange(len(t)) % 3 == 0, 1.0, 0.2)
    interleaved = GazeSamples(t, x, y, c)
    keep = c >= 0.6
    stripped = GazeSamples(t[keep], x[keep], y[keep], c[keep])
    det = make_detector("idt", dispersion_threshold_deg=1.0)
    lab_i, _ = det.fit(interleaved, camera).raw_labels(interleaved, camera)
    lab_s, _ = det.fit(stripped, camera).raw_labels(stripped, camera)
    assert (lab_s == FIX).mean() > 0.95
    np.testing.assert_array_equal(lab_i[keep], lab_s)
    assert (lab_i[~keep] == NOISE).all()


def test_idt_window_spans_at_least_min_duration_on_irregular_timestamps(camera):
    # A window is the shortest run of samples lasting at least min_duration_s: 30 ms steps
    # need 4 samples (90 ms) + 1 for 100 ms; a 0.6° drift over 120 ms passes 1.0°.
    t = np.array([0.0, 0.03, 0.06, 0.09, 0.12])
    az = np.deg2rad(np.array([0.0, 0.15, 0.3, 0.45, 0.6]))
    x = camera.K[0, 2] + camera.fx * np.tan(az)
    g = GazeSamples(t, x, np.full(5, camera.K[1, 2]), np.ones(5))
    det = make_detector("idt", dispersion_threshold_deg=1.0)
    lab, _ = det.fit(g, camera).raw_labels(g, camera)
    assert (lab == FIX).all()
    # Four samples last only 90 ms: no window is complete, nothing is a fixation.
    g4 = GazeSamples(t[:4], x[:4], g.y_px[:4], np.ones(4))
    lab4, _ = det.fit(g4, camera).raw_labels(g4, camera)
    assert (lab4 == SAC).all()


def test_window_range_equals_brute_force():
    from gazeassist.events.idt import window_range

    rng = np.random.default_rng(0)
    v = rng.normal(size=300)
    lo = rng.integers(0, 300, 500)
    hi = np.minimum(lo + rng.integers(0, 70, 500), 299)
    expect = [np.ptp(v[a : b + 1]) for a, b in zip(lo, hi)]
    np.testing.assert_array_equal(window_range(v, lo, hi), expect)
    assert window_range(v, np.zeros(0, int), np.zeros(0, int)).shape == (0,)
    for w in (2, 13, 14):  # one window length (regular sampling): the sliding-filter path
        lo = np.arange(300 - w + 1)
        expect = [np.ptp(v[a : a + w]) for a in lo]
        np.testing.assert_allclose(window_range(v, lo, lo + w - 1), expect, rtol=0, atol=0)


# ---------------------------------------------------------------------------- parameter checks (mutation round 2)
@pytest.mark.parametrize("method", ["ivt", "ibmm"])
@pytest.mark.parametrize("bad", [0.0, 1.0, 1.5, -0.1])
def test_pso_fraction_must_lie_strictly_between_0_and_1(method, bad):
    from gazeassist.base.errors import GazeassistError

    with pytest.raises(GazeassistError, match="pso_velocity_fraction must be in") as e:
        make_detector(method, pso_velocity_fraction=bad)
    assert e.value.column == "pso_velocity_fraction"
    assert make_detector(method, pso_velocity_fraction=0.99).pso_velocity_fraction == 0.99
    assert make_detector(method, pso_velocity_fraction=None).pso_velocity_fraction is None


@pytest.mark.parametrize("bad", [0.0, -1.0])
def test_idt_dispersion_threshold_is_checked_by_name(bad):
    from gazeassist.base.errors import GazeassistError

    with pytest.raises(GazeassistError, match="dispersion_threshold_deg must be positive") as e:
        make_detector("idt", dispersion_threshold_deg=bad)
    assert e.value.column == "dispersion_threshold_deg"


def test_gaze_a_detector_cannot_use_is_refused_naming_row_and_column():
    from gazeassist.base.errors import GazeassistError
    from gazeassist.events.detector import check_gaze

    def g(t, x=None, c=None):
        n = len(t)
        return GazeSamples(np.asarray(t, dtype=float), np.full(n, 100.0) if x is None else np.asarray(x, dtype=float),
                           np.full(n, 100.0), np.ones(n) if c is None else np.asarray(c, dtype=float))

    cases = [
        (g([0.0, np.nan, np.inf]), "timestamp is not finite (2 such rows)", 2, "timestamp_s"),
        (g([0.0, 0.1, 0.1]), "timestamps must be strictly increasing: 0.1 after 0.1", 3, "timestamp_s"),
        (g([0.0, 0.1], c=[1.0, 1.5]), "confidence must be in [0, 1], got 1.5", 2, "confidence"),
        (g([0.0, 0.1, 0.2], x=[1.0, np.nan, -np.inf]), "gaze position is infinite (use NaN for a lost sample)", 3, "x_px"),
    ]
    for gaze, msg, row, column in cases:
        with pytest.raises(GazeassistError) as e:
            check_gaze(gaze)
        assert (e.value.row, e.value.column) == (row, column)
        assert msg in str(e.value)
    check_gaze(g([0.0, 0.1], x=[np.nan, 1.0]))  # NaN is a lost sample, not an error


def test_idt_stream_window_exactly_at_the_threshold_is_a_fixation():
    """The dispersion is "at most" the threshold: a window whose dispersion equals it (computed
    as the classifier does) passes, one a little over it does not."""
    import math

    from gazeassist.events.idt import DispersionStreamClassifier

    az = np.deg2rad([0.0, 0.3, 0.7])
    rays = np.column_stack([np.sin(az), np.full(3, 0.01), np.cos(az)])
    t = [0.0, 0.05, 0.1]
    a = [math.atan2(r[0], r[2]) * 180.0 / math.pi for r in rays]
    e = [math.atan2(r[1], r[2]) * 180.0 / math.pi for r in rays]
    disp = max(a) - min(a) + max(e) - min(e)
    for thr, want in ((disp, FIX), (disp * (1 - 1e-12), SAC)):
        clf = DispersionStreamClassifier(0.1, thr, 1.0)
        out = []
        for ti, r in zip(t, rays):
            out += clf.push(ti, *map(float, r), True)
        out += clf.flush()
        assert sorted(out) == [(0, want), (1, want), (2, want)], thr


# ------------------------------------------------------------- I-DT: batch and streaming (round 3)
def _stream_idt(t, rays, valid, min_duration_s, threshold_deg, max_gap_s):
    """Labels of the streaming classifier, in push order, each sample once."""
    from gazeassist.events.idt import DispersionStreamClassifier

    clf = DispersionStreamClassifier(min_duration_s, threshold_deg, max_gap_s)
    out = []
    for ti, r, v in zip(t, rays, valid):
        out += clf.push(float(ti), *map(float, r), bool(v))
    out += clf.flush()
    assert [i for i, _ in out] == list(range(len(t)))  # every sample labelled once, in order
    return np.array([lab for _, lab in out], dtype=np.int8)


def _batch_idt(t, rays, valid, min_duration_s, threshold_deg, max_gap_s):
    """The batch labels (windows over the valid samples, broken at gaps), NOISE where invalid."""
    from gazeassist.events.idt import dispersion_labels
    from gazeassist.events.velocity import link_mask

    t = np.asarray(t, dtype=float)
    out = np.full(len(t), NOISE, dtype=np.int8)
    sel = np.flatnonzero(valid)
    # the stream breaks runs at invalid samples too: link only valid neighbours
    link = link_mask(np.ones(len(sel), dtype=bool), t[sel], max_gap_s) & np.r_[False, np.diff(sel) == 1]
    out[sel] = dispersion_labels(rays[sel], t[sel], link, min_duration_s, threshold_deg)
    return out


def _rays(az_deg, el_deg):
    a, e = np.deg2rad(az_deg), np.deg2rad(el_deg)
    r = np.column_stack([np.tan(a), np.tan(e), np.ones(len(a))])
    return r / np.linalg.norm(r, axis=1, keepdims=True)


def test_idt_stream_equals_batch_on_random_gaze_with_gaps_losses_and_exact_steps():
    rng = np.random.default_rng(5)
    for trial in range(300):
        n = int(rng.integers(1, 14))
        step = float(rng.choice([0.03125, 0.0625, 0.125, 0.25]))  # binary-exact
        dt = rng.choice([step, step, step, 2 * step, 0.5], n)  # some steps exactly max_gap, some over it
        t = np.cumsum(dt) - dt[0]
        rays = _rays(np.cumsum(rng.choice([0.0, 0.1, 0.4], n)), rng.normal(0, 0.05, n))
        valid = rng.random(n) > 0.15
        mind = float(rng.choice([0.0, step, 2 * step, 0.1]))
        thr = float(rng.choice([0.2, 0.5, 1.0]))
        gap = 0.25
        got = _stream_idt(t, rays, valid, mind, thr, gap)
        want = _batch_idt(t, rays, valid, mind, thr, gap)
        np.testing.assert_array_equal(got, want, err_msg=f"trial {trial}: t={t.tolist()} valid={valid.tolist()} min={mind}")


def test_idt_window_exactly_at_its_duration_minus_the_tolerance_is_complete():
    from gazeassist.events.idt import TIME_TOL_S

    t = np.array([0.0, 0.1 - TIME_TOL_S])  # the window's end exactly at min_duration_s - tolerance
    rays = _rays(np.zeros(2), np.zeros(2))
    ok = np.ones(2, dtype=bool)
    assert _batch_idt(t, rays, ok, 0.1, 1.0, 1.0).tolist() == [FIX, FIX]
    assert _stream_idt(t, rays, ok, 0.1, 1.0, 1.0).tolist() == [FIX, FIX]


def test_idt_batch_window_at_the_threshold_passes_and_two_samples_make_a_window():
    from gazeassist.events.idt import dispersion_labels, gaze_angles_deg, window_ends

    rays = _rays(np.array([0.0, 0.3, 0.7]), np.array([0.0, 0.01, 0.2]))
    az, el = gaze_angles_deg(rays)
    disp = np.ptp(az) + np.ptp(el)
    link = np.array([False, True, True])
    t = np.array([0.0, 0.05, 0.1])
    assert dispersion_labels(rays, t, link, 0.1, disp).tolist() == [FIX] * 3
    assert dispersion_labels(rays, t, link, 0.1, disp * (1 - 1e-12)).tolist() == [SAC] * 3
    # two samples lasting the window are a fixation; one sample is not
    assert dispersion_labels(rays[:2], np.array([0.0, 0.1]), link[:2], 0.1, 1.0).tolist() == [FIX, FIX]
    assert dispersion_labels(rays[:1], t[:1], link[:1], 0.1, 1.0).tolist() == [SAC]
    # a window has at least two samples, even of zero duration
    assert window_ends(np.array([0.0, 0.1, 0.2]), 0.0).tolist() == [1, 2, 3]


def test_idt_windows_do_not_reach_across_a_gap(camera):
    # two steady bursts of 60 ms, 0.3 s apart (> max_gap_s 0.075): no complete 100 ms window
    t = np.r_[np.arange(8) / 120, 0.36 + np.arange(8) / 120]
    g = GazeSamples(t, np.full(16, 640.0), np.full(16, 360.0), np.ones(16))
    det = make_detector("idt").fit(g, camera)
    lab, _ = det.raw_labels(g, camera)
    assert (lab == SAC).all()
    g1 = GazeSamples(np.r_[t[:8], t[8:] - 0.3], g.x_px, g.y_px, g.confidence)  # the gap closed: one fixation
    assert (det.raw_labels(g1, camera)[0] == FIX).all()


def test_idt_passes_its_own_and_the_shared_parameters_on():
    det = make_detector("idt", min_duration_s=0.2, pursuit_speed_deg_s=3.0, dispersion_threshold_deg=0.7)
    assert det.post.min_duration_s == 0.2 and det.pursuit_speed_deg_s == 3.0
    p = det.get_params()
    assert p["dispersion_threshold_deg"] == 0.7 and p["min_duration_s"] == 0.2 and p["pursuit_speed_deg_s"] == 3.0
    assert make_detector("idt").pursuit_speed_deg_s is None  # the slow-pursuit split is off by default for I-DT


def test_detector_parameter_checks_name_the_parameter():
    from gazeassist.base.errors import GazeassistError

    for kw, column, msg in ((dict(velocity_threshold_deg_s=-1.0), "velocity_threshold_deg_s", "velocity_threshold_deg_s must be positive, got -1.0"),
                            (dict(savgol_window_s=-0.1), "savgol_window_s", "savgol_window_s must be a non-negative number of seconds, got -0.1"),
                            (dict(pursuit_speed_deg_s=0.0), "pursuit_speed_deg_s", "pursuit_speed_deg_s must be > 0 (or None: off), got 0.0")):
        with pytest.raises(GazeassistError) as e:
            make_detector("ivt", **kw)
        assert e.value.column == column and msg in str(e.value)
    # any positive pursuit speed is allowed, below 1 deg/s too
    assert make_detector("ivt", pursuit_speed_deg_s=0.5).pursuit_speed_deg_s == 0.5
