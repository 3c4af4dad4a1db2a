"""StreamingDetector: same fixations as batch, each emitted once, with bounded delay."""

import math

import numpy as np
import pytest

from gazeassist.base import CameraModel, GazeSamples
from gazeassist.base.errors import GazeassistError
from gazeassist.events import METHODS, StreamingDetector, make_detector

from events_testutil import intervals


def stream_all(sd, gaze):
    got, closed_at = [], []
    for i in range(len(gaze)):
        f = sd.push(gaze.timestamp_s[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i])
        got += intervals(f)
        closed_at += [i] * len(f)
        assert list(f.extra["fixation_id"]) == list(range(len(got) - len(f), len(got)))
    f = sd.flush()
    got += intervals(f)
    closed_at += [len(gaze)] * len(f)
    return got, closed_at


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("data", ["gaze120", "gaze500"])
def test_streaming_equals_batch(method, data, camera, request):
    gaze, _ = request.getfixturevalue(data)
    det = make_detector(method).fit(gaze, camera)
    batch = det.predict(gaze, camera).fixations
    got, _ = stream_all(StreamingDetector(det, camera), gaze)
    assert got == intervals(batch)


def test_streaming_positions_equal_batch(gaze500, camera):
    gaze, _ = gaze500
    det = make_detector("ibmm").fit(gaze, camera)
    batch = det.predict(gaze, camera).fixations
    sd = StreamingDetector(det, camera)
    xs, ts = [], []
    for i in range(len(gaze)):
        f = sd.push(gaze.timestamp_s[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i])
        xs += list(f.x_px)
        ts += list(f.start_s)
    f = sd.flush()
    xs += list(f.x_px)
    ts += list(f.start_s)
    np.testing.assert_allclose(xs, batch.x_px, atol=1e-6)
    np.testing.assert_array_equal(ts, batch.start_s)


def test_streaming_with_a_distorted_camera_equals_batch(gaze120):
    cam = CameraModel(1280, 720, np.array([[900.0, 0, 640], [0, 900.0, 360], [0, 0, 1]]), np.array([-0.2, 0.05, 0.0, 0.0, 0.0]))
    gaze, _ = gaze120
    part = gaze.slice(slice(0, 3000))
    det = make_detector("ivt").fit(part, cam)
    got, _ = stream_all(StreamingDetector(det, cam), part)
    assert got == intervals(det.predict(part, cam).fixations)


def test_delay_is_bounded(gaze500, camera):
    gaze, _ = gaze500
    det = make_detector("ibmm").fit(gaze, camera)
    got, closed_at = stream_all(StreamingDetector(det, camera), gaze)
    p = det.post
    bound_s = max(p.max_gap_s, p.max_hole_s) + p.merge_window_s + 0.05
    t = gaze.timestamp_s
    for (s, e), c in zip(got, closed_at):
        if c < len(gaze):
            assert t[c] - t[e - 1] <= bound_s


def test_long_fixation_is_emitted_while_it_lasts(camera):
    t = np.arange(2000) / 500.0  # 4 s of steady gaze
    gaze = GazeSamples(t, np.full(2000, 640.0), np.full(2000, 360.0), np.ones(2000))
    det = make_detector("ivt").fit(gaze, camera)
    got, closed_at = stream_all(StreamingDetector(det, camera), gaze)
    assert len(got) == 4
    assert closed_at[0] < 600  # the first 1 s piece comes out ~1 s in, not at the end


def test_needs_a_fitted_detector_and_increasing_time(camera):
    with pytest.raises(GazeassistError, match="not fitted"):
        StreamingDetector(make_detector("ivt"), camera)
    gaze = GazeSamples(np.arange(10) * 0.01, np.full(10, 600.0), np.full(10, 300.0), np.ones(10))
    sd = StreamingDetector(make_detector("ivt").fit(gaze, camera), camera)
    sd.push(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(GazeassistError, match="increase"):
        sd.push(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(GazeassistError, match="unknown streaming parameter"):
        StreamingDetector(make_detector("ivt").fit(gaze, camera), camera, bogus=1)


def test_lost_and_low_confidence_pushes(camera):
    gaze = GazeSamples(np.arange(10) * 0.01, np.full(10, 600.0), np.full(10, 300.0), np.ones(10))
    sd = StreamingDetector(make_detector("ivt").fit(gaze, camera), camera)
    for i in range(100):
        assert len(sd.push(i * 0.01, math.nan, math.nan, 0.0)) == 0
    for i in range(100, 200):
        sd.push(i * 0.01, 600.0, 300.0, 0.1)  # below min_confidence
    assert len(sd.flush()) == 0


def test_memory_stays_bounded_over_long_loss_and_long_fixation(camera):
    gaze = GazeSamples(np.arange(100) * 0.01, np.full(100, 600.0), np.full(100, 300.0), np.ones(100))
    sd = StreamingDetector(make_detector("ivt").fit(gaze, camera), camera)
    t = 0.0
    for _ in range(30000):  # ~4 min of tracking loss at 120 Hz
        t += 1 / 120
        sd.push(t, math.nan, math.nan, 0.0)
    assert len(sd._post.T) < 10000
    for _ in range(30000):  # then ~4 min of steady gaze (cut every max_duration_s)
        t += 1 / 120
        sd.push(t, 600.0, 300.0, 1.0)
    assert len(sd._post.T) < 10000


@pytest.mark.parametrize("method", METHODS)
def test_interleaved_low_confidence_rows_stream_like_batch(method, gaze500, camera):
    # Pupil Core's binocular gaze interleaves low-confidence monocular rows; they must not
    # break velocity, windows or fixations (they are skipped, up to max_gap_s).
    gaze, truth = gaze500
    rng = np.random.default_rng(7)
    c = gaze.confidence.copy()
    c[rng.random(len(c)) < 0.2] = 0.1
    g = GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, c)
    det = make_detector(method).fit(g, camera)
    res = det.predict(g, camera)
    got, _ = stream_all(StreamingDetector(det, camera), g)
    assert got == intervals(res.fixations)
    # Still about one fixation per true fixation.
    assert abs(len(res.fixations) - len(truth.fixation_start_s)) <= 0.1 * len(truth.fixation_start_s) + 2
    assert (res.events.event[c < 0.6] == "noise").all()


def test_fixation_before_a_long_loss_comes_out_during_the_loss(camera):
    t = np.arange(1000) / 500.0
    x = np.full(1000, 640.0)
    x[300:] = np.nan  # 0.6 s of steady gaze, then tracking is lost
    gaze = GazeSamples(t, x, np.full(1000, 360.0), np.where(np.isnan(x), 0.0, 1.0))
    sd = StreamingDetector(make_detector("ivt").fit(gaze, camera), camera)
    closed = None
    for i in range(1000):
        if len(sd.push(t[i], x[i], 360.0, gaze.confidence[i])):
            closed = i
            break
    assert closed is not None and t[closed] - t[299] <= 0.1


from hypothesis import HealthCheck, given, settings, strategies as st  # noqa: E402


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    steps=st.lists(
        st.tuples(st.sampled_from([0.002, 0.002, 0.002, 0.008, 0.03, 0.2]), st.floats(-40, 40), st.floats(-40, 40), st.sampled_from([1.0, 1.0, 1.0, 0.2]), st.booleans()),
        min_size=30, max_size=400,
    ),
    method=st.sampled_from(METHODS),
)
def test_streaming_equals_batch_on_arbitrary_gaze(steps, method, camera):
    # Random walk of fixation-like holds and jumps, with lost rows, low confidence and gaps.
    t = np.cumsum([s[0] for s in steps])
    x = 640 + np.cumsum([s[1] if s[4] else 0.0 for s in steps])
    y = 360 + np.cumsum([s[2] if s[4] else 0.0 for s in steps])
    c = np.array([s[3] for s in steps])
    x[c < 0.5] = np.where(np.arange((c < 0.5).sum()) % 2 == 0, np.nan, x[c < 0.5])
    g = GazeSamples(t, x, y, c)
    try:
        det = make_detector(method).fit(g, camera)
    except GazeassistError:
        return  # I-BMM with too little usable data
    batch = det.predict(g, camera).fixations
    got, _ = stream_all(StreamingDetector(det, camera), g)
    assert got == intervals(batch)


def _binocular_gaze(gaze, camera, seed):
    """Per-eye gaze normals: eye0 with short glitches, eye1 noisier, both with own dropouts."""
    rng = np.random.default_rng(seed)
    rays = camera.pixels_to_rays(gaze.xy_px)
    extra = {}
    n = len(gaze)
    for e in (0, 1):
        r = rays * rng.uniform(0.5, 2.0, (n, 1))  # not unit: the detector normalises
        if e == 0:
            for i in rng.choice(n - 5, 40, replace=False):
                r[i : i + 3] += np.array([0.05, 0.0, 0.0])  # one eye jumps ~3 deg
        else:
            r[:, :2] += rng.normal(0, 0.0015, (n, 2))
        conf = np.where(rng.random(n) < 0.1, 0.2, 0.95)
        r[rng.random(n) < 0.03] = np.nan
        for k, c in enumerate("xyz"):
            extra[f"gaze_normal{e}_{c}"] = r[:, k]
        extra[f"eye{e}_confidence"] = conf
    c = gaze.confidence.copy()
    c[rng.random(n) < 0.1] = 0.3  # interleaved low-confidence world rows
    return GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, c, extra)


def stream_binocular(sd, g):
    got = []
    cols = {e: [g.extra[f"gaze_normal{i}_{c}"] for c in "xyz"] + [g.extra[f"eye{i}_confidence"]] for i, e in enumerate(("eye0", "eye1"))}
    for i in range(len(g)):
        eyes = {e: (v[0][i], v[1][i], v[2][i], v[3][i]) for e, v in cols.items()}
        got += intervals(sd.push(g.timestamp_s[i], g.x_px[i], g.y_px[i], g.confidence[i], eyes=eyes))
    return got + intervals(sd.flush())


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("data", ["gaze120", "gaze500"])
def test_binocular_streaming_equals_batch(method, data, camera, request):
    gaze, _ = request.getfixturevalue(data)
    g = _binocular_gaze(gaze.slice(slice(0, 6000)), camera, seed=2)
    det = make_detector(method).fit(g, camera)
    batch = intervals(det.predict(g, camera).fixations)
    mono = make_detector(method, binocular=False).fit(g, camera)
    assert batch != intervals(mono.predict(g, camera).fixations)  # the eyes matter here
    assert stream_binocular(StreamingDetector(det, camera), g) == batch


def test_binocular_streaming_needs_eyes_from_the_start(gaze120, camera):
    gaze, _ = gaze120
    det = make_detector("ivt").fit(gaze, camera)
    sd = StreamingDetector(det, camera)
    sd.push(0.0, 600.0, 300.0, 1.0)
    with pytest.raises(GazeassistError, match="first push") as e:
        sd.push(0.01, 600.0, 300.0, 1.0, eyes={"eye0": (0.0, 0.0, 1.0, 1.0)})
    assert (e.value.row, e.value.column) == (2, "eyes")  # the second push
    with pytest.raises(GazeassistError, match="unknown eye"):
        StreamingDetector(det, camera).push(0.0, 600.0, 300.0, 1.0, eyes={"left": (0.0, 0.0, 1.0, 1.0)})
