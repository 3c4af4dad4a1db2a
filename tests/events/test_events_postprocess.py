"""Post-processing rules, each on its own, and batch == streaming on arbitrary label sequences."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gazeassist.base.errors import GazeassistError
from gazeassist.events.postprocess import FIX, NOISE, SAC, PostProcessParams, PostProcessStream, postprocess

P500 = 0.002  # 500 Hz


def build(spec, period=P500, step_deg=0.0):
    """Labels from [(label, n_samples), ...]; gaze moves ``step_deg`` at each fixation run."""
    labels = np.concatenate([np.full(n, lab, dtype=np.int8) for lab, n in spec])
    n = len(labels)
    t = np.arange(n) * period
    az = np.zeros(n)
    pos = 0.0
    i = 0
    for lab, k in spec:
        if lab == FIX:
            pos += step_deg
        az[i : i + k] = pos
        i += k
    x = 640 + 900 * np.tan(np.deg2rad(az))
    y = np.full(n, 360.0)
    rays = np.column_stack([np.tan(np.deg2rad(az)), np.zeros(n), np.ones(n)])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    x[labels == NOISE] = np.nan
    rays[labels == NOISE] = np.nan
    return labels, t, x, y, rays


def run_both(labels, t, x, y, rays, p, period=P500):
    ev, fb = postprocess(labels, t, x, y, rays, p, period)
    st_ = PostProcessStream(p, period)
    out = []
    for i in range(len(t)):
        xi = 0.0 if labels[i] == NOISE else float(x[i])
        r = rays[i] if labels[i] != NOISE else (0.0, 0.0, 0.0)
        out += st_.push(i, float(t[i]), int(labels[i]), xi, float(y[i]), *map(float, r))
    out += st_.flush()
    batch = list(zip(fb.start_index.tolist(), fb.end_index.tolist()))
    stream = [(o[0], o[1]) for o in out]
    assert stream == batch
    np.testing.assert_allclose([o[4] for o in out], fb.x_px, rtol=0, atol=1e-9)
    return ev, fb


def test_short_fixation_dip_inside_a_saccade_joins_it():
    p = PostProcessParams()
    spec = [(FIX, 100), (SAC, 10), (FIX, 3), (SAC, 10), (FIX, 100)]
    ev, fb = run_both(*build(spec, step_deg=5.0), p)
    assert (ev[100:123] == SAC).all()
    assert len(fb.start_index) == 2


def test_longer_fixation_after_a_saccade_is_kept():
    p = PostProcessParams(min_duration_s=0.0)
    spec = [(FIX, 100), (SAC, 10), (FIX, 20), (SAC, 10), (FIX, 100)]
    ev, fb = run_both(*build(spec, step_deg=5.0), p)
    assert (ev[110:130] == FIX).all()
    assert len(fb.start_index) == 3


def test_saccade_touching_lost_data_is_noise():
    p = PostProcessParams()
    spec = [(FIX, 100), (SAC, 5), (NOISE, 50), (SAC, 5), (FIX, 100)]
    ev, fb = run_both(*build(spec), p)
    assert (ev[100:160] == NOISE).all()
    assert (ev[:100] == FIX).all() and (ev[160:] == FIX).all()
    # 50 lost samples = 0.1 s > max_gap_s: the fixation does not span the blink.
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 100), (160, 260)]


def test_spike_between_two_fixations_at_one_place_is_filled():
    p = PostProcessParams()
    spec = [(FIX, 100), (SAC, 2), (FIX, 100)]
    ev, fb = run_both(*build(spec, step_deg=0.0), p)
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 202)]
    assert (ev == FIX).all()


def test_real_small_saccade_between_fixations_is_kept():
    p = PostProcessParams()
    spec = [(FIX, 100), (SAC, 2), (FIX, 100)]
    ev, fb = run_both(*build(spec, step_deg=2.0), p)  # 2 deg apart > merge_angle_deg
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 100), (102, 202)]
    assert (ev[100:102] == SAC).all()


def test_short_gap_is_spanned_long_gap_is_not():
    p = PostProcessParams(max_gap_s=0.075)
    short = [(FIX, 100), (NOISE, 20), (FIX, 100)]  # 0.042 s between the fixation samples
    ev, fb = run_both(*build(short), p)
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 220)]
    assert (ev[100:120] == NOISE).all()  # lost samples stay noise inside the fixation
    long = [(FIX, 100), (NOISE, 60), (FIX, 100)]
    _, fb = run_both(*build(long), p)
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 100), (160, 260)]


def test_time_jump_breaks_a_fixation():
    p = PostProcessParams(max_gap_s=0.075)
    labels, t, x, y, rays = build([(FIX, 200)])
    t[100:] += 0.5  # dropped rows
    _, fb = run_both(labels, t, x, y, rays, p)
    assert list(zip(fb.start_index, fb.end_index)) == [(0, 100), (100, 200)]


def test_long_fixation_is_cut_at_max_duration():
    p = PostProcessParams(max_duration_s=1.0)
    labels, t, x, y, rays = build([(FIX, 1250)])  # 2.5 s at 500 Hz
    ev, fb = run_both(labels, t, x, y, rays, p)
    dur = t[fb.end_index - 1] - t[fb.start_index]
    assert len(dur) == 3 and (dur <= 1.0 + 1e-12).all()
    assert fb.start_index[0] == 0 and fb.end_index[-1] == 1250
    assert (fb.start_index[1:] == fb.end_index[:-1]).all()
    assert (ev == FIX).all()


def test_short_fixation_is_dropped_to_noise():
    p = PostProcessParams(min_duration_s=0.1)
    spec = [(FIX, 100), (SAC, 10), (FIX, 30), (SAC, 10), (FIX, 100)]  # 30 samples = 0.058 s
    ev, fb = run_both(*build(spec, step_deg=5.0), p)
    assert len(fb.start_index) == 2
    assert (ev[110:140] == NOISE).all()


def test_fixation_mean_is_over_its_fixation_samples():
    p = PostProcessParams()
    labels, t, x, y, rays = build([(FIX, 100)])
    x[:50] = 100.0
    x[50:] = 200.0
    _, fb = run_both(labels, t, x, y, rays, p)
    assert fb.x_px[0] == pytest.approx(150.0)


def test_parameters_are_validated():
    with pytest.raises(GazeassistError, match="max_duration_s"):
        PostProcessParams(min_duration_s=2.0, max_duration_s=1.0)
    with pytest.raises(GazeassistError, match="min_confidence"):
        PostProcessParams(min_confidence=1.5)


def test_empty_input():
    ev, fb = postprocess(np.zeros(0, np.int8), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros((0, 3)), PostProcessParams(), 0.01)
    assert len(ev) == 0 and len(fb.start_index) == 0


runs = st.lists(st.tuples(st.sampled_from([FIX, SAC, NOISE]), st.integers(1, 120), st.floats(-3, 3)), min_size=1, max_size=40)


@settings(max_examples=60, deadline=None)
@given(
    runs,
    st.sampled_from([1 / 120, 1 / 500]),
    st.sampled_from([0.0, 0.1]),
    st.sampled_from([0.3, 1.0]),
    st.sampled_from([0.5, 5.0]),
    st.lists(st.integers(0, 3000), max_size=3),
)
def test_batch_equals_streaming_and_intervals_are_ordered(spec, period, min_d, max_d, angle, jumps):
    labels = np.concatenate([np.full(n, lab, dtype=np.int8) for lab, n, _ in spec])
    n = len(labels)
    az = np.concatenate([np.full(k, a) for _, k, a in spec]) + np.linspace(0, 0.5, n)
    t = np.arange(n) * period
    for j in jumps:
        if j < n:
            t[j:] += 0.2
    rays = np.column_stack([np.tan(np.deg2rad(az)), np.zeros(n), np.ones(n)])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    x = 640 + 900 * np.tan(np.deg2rad(az))
    y = np.full(n, 360.0)
    x[labels == NOISE] = np.nan
    rays[labels == NOISE] = np.nan
    p = PostProcessParams(min_duration_s=min_d, max_duration_s=max_d, merge_angle_deg=angle)
    ev, fb = run_both(labels, t, x, y, rays, p, period)
    assert len(ev) == n and set(np.unique(ev)) <= {FIX, SAC, NOISE}
    s, e = fb.start_index, fb.end_index
    assert (s < e).all() and (s[1:] >= e[:-1]).all() and (e <= n).all()
    assert (fb.start_s <= fb.end_s).all() and (fb.start_s[1:] > fb.end_s[:-1]).all()
    # Lost samples are never turned into fixation or saccade.
    assert (ev[labels == NOISE] == NOISE).all()
    assert np.isfinite(fb.x_px).all()


def test_pso_tail_is_split_off_a_saccade():
    from gazeassist.events.postprocess import PSO, label_pso

    ev = np.array([FIX] * 3 + [SAC] * 8 + [FIX] * 3, dtype=np.int8)
    v = np.array([5, 5, 5, 100, 300, 200, 50, 20, 60, 40, 30, 5, 5, 5], dtype=float)
    out = label_pso(ev, v, 0.3)
    # Peak 300; the first rise after falling below 90 deg/s is 20 -> 60: the tail from 60 on is PSO.
    np.testing.assert_array_equal(out[3:11], [SAC, SAC, SAC, SAC, SAC, PSO, PSO, PSO])
    np.testing.assert_array_equal(out[:3], ev[:3])
    # A saccade whose velocity only falls has no PSO.
    v2 = np.array([5, 5, 5, 100, 300, 200, 100, 80, 60, 40, 30, 5, 5, 5], dtype=float)
    np.testing.assert_array_equal(label_pso(ev, v2, 0.3), ev)


def test_pso_labels_do_not_change_fixations(gaze500, camera):
    from gazeassist.events import detect_fixations

    gaze, _ = gaze500
    a = detect_fixations(gaze, camera, method="ibmm")
    b = detect_fixations(gaze, camera, method="ibmm", pso_velocity_fraction=None)
    np.testing.assert_array_equal(a.fixations.start_s, b.fixations.start_s)
    assert "pso" not in set(b.events.event)
    changed = a.events.event != b.events.event
    assert set(a.events.event[changed]) <= {"pso"} and set(b.events.event[changed]) <= {"saccade"}


def test_pso_starts_where_the_fallen_velocity_rises_strictly():
    """The tail starts after the first sample past the peak that is below fraction x peak and
    followed by a strictly higher one: a flat minimum is not yet the rise."""
    from gazeassist.events.postprocess import PSO, label_pso

    events = np.full(10, SAC)
    events[[0, 9]] = FIX
    v = np.array([5.0, 100.0, 400.0, 150.0, 30.0, 30.0, 80.0, 20.0, 10.0, 5.0])
    out = label_pso(events, v, 0.2)  # 0.2 x 400 = 80: samples 4 and 5 are below, 5 -> 6 rises
    np.testing.assert_array_equal(out, [FIX, SAC, SAC, SAC, SAC, SAC, PSO, PSO, PSO, FIX])
    # a strict rise at once after the first sample below: the tail starts there
    v2 = v.copy()
    v2[5] = 60.0
    np.testing.assert_array_equal(label_pso(events, v2, 0.2), [FIX, SAC, SAC, SAC, SAC, PSO, PSO, PSO, PSO, FIX])
    # below the fraction only at the rise's foot: nothing before the peak counts
    np.testing.assert_array_equal(label_pso(events, v, 0.05), events)


def test_a_fixation_of_exactly_max_duration_is_not_cut():
    """Binary-exact times (1/128 s): the last sample is exactly ``max_duration_s`` after the
    first, which is not longer than the maximum (batch and streaming alike)."""
    p = PostProcessParams(max_duration_s=1.0)
    for n, pieces in ((129, 1), (257, 2)):
        labels, t, x, y, rays = build([(FIX, n)], period=1 / 128)
        ev, fb = run_both(labels, t, x, y, rays, p, period=1 / 128)
        assert len(fb.start_index) == pieces and fb.start_index[0] == 0 and fb.end_index[-1] == n
