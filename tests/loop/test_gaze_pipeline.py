"""The gaze pipeline's helpers and guards (mutation round 3): the nearest-frame search against
``argmin``, the fit workers, the calibration window on a tracker clock that does not start at
zero, the sample-time bound, unknown keypoint rows, and the open fixation's one-hot label."""

from __future__ import annotations

import concurrent.futures as cf
import os

import numpy as np
import pytest
from test_loop_equals_old_tracker import _inputs

from gazeassist.base.errors import GazeassistError
from gazeassist.loop.assist_loop import default_gaze_model
from gazeassist.loop.gaze_pipeline import GazePipeline, KeypointStore, _nearest, make_executor


def test_nearest_is_the_first_argmin_of_the_distance():
    rng = np.random.default_rng(3)
    for _ in range(3000):
        n = int(rng.integers(1, 7))
        # few distinct times: repeats at the start, the end and in between
        t = sorted(float(v) for v in rng.choice([0.0, 0.25, 0.5, 1.0], n))
        mid = float(rng.choice([-0.5, 0.0, 0.125, 0.25, 0.4, 0.75, 1.0, 2.0]))
        assert _nearest(t, mid) == int(np.argmin(np.abs(np.asarray(t) - mid))), (t, mid)
    # by hand: two equal times before the middle, the first of them
    assert _nearest([0.0, 0.0, 1.0], 0.4) == 0


def test_each_fit_mode_gets_its_worker():
    assert make_executor("inline") is None
    th = make_executor("thread")
    try:
        assert isinstance(th, cf.ThreadPoolExecutor) and th.submit(os.getpid).result() == os.getpid()
    finally:
        th.shutdown()
    # one spawned process (the test of its niceness cannot tell a thread from a process when
    # the tests themselves run at niceness 19: both then report 19)
    pr = make_executor("background")
    try:
        assert isinstance(pr, cf.ProcessPoolExecutor) and pr._max_workers == 1
        assert pr.submit(os.getpid).result(timeout=300) != os.getpid()
    finally:
        pr.shutdown()


def test_unknown_fits_message_lists_the_choices():
    with pytest.raises(GazeassistError) as e:
        make_executor("magic")
    assert str(e.value) == "column 'fits': fits must be one of inline, background, thread, got 'magic'"


def _pipeline(shift_s: float = 0.0):
    old, goals, camera, gaze, kp, js, rb = _inputs()
    names = [str(n) for n in old["keypoint_names"]]
    pipe = GazePipeline(goals, camera, names, default_gaze_model())
    pipe.add_gaze(gaze.timestamp_s + shift_s, gaze.x_px, gaze.y_px, gaze.confidence)
    pipe.keypoints.add(kp.timestamp_s + shift_s, kp.name, kp.x_px, kp.y_px)
    return pipe, gaze, camera, kp, names


def test_calibration_waits_for_its_window_on_a_tracker_clock_far_from_zero():
    shift = 1000.0
    pipe, gaze, *_ = _pipeline(shift)
    t0 = float(gaze.timestamp_s[0]) + shift
    pipe.advance(t0 + 0.5 * pipe.calibration_s)
    assert not pipe.calibrated and pipe.n_calibration_failures == 0
    pipe.advance(t0 + pipe.calibration_s + 0.1)
    assert pipe.calibrated and pipe.n_calibration_failures == 0


def test_sample_times_from_1e12_on_are_rejected():
    pipe, *_ = _pipeline()
    n0 = pipe.n_rejected_samples
    pipe.add_gaze([1e12], [100.0], [100.0], [1.0])
    assert pipe.n_rejected_samples == n0 + 1
    fresh = GazePipeline(*_inputs()[1:3], ["a"], default_gaze_model())
    fresh.add_gaze([-1e12, 1e12, 1e12 - 1.0], [1.0] * 3, [1.0] * 3, [1.0] * 3)
    assert fresh.n_rejected_samples == 2 and fresh.last_sample_t_s == 1e12 - 1.0


def test_rows_of_unknown_keypoints_and_lost_detections_are_ignored_not_rejected():
    store = KeypointStore(["a"])
    store.add([0.0, 0.1, 0.2], ["zz", "a", "a"], [5.0, float("nan"), 7.0], [5.0, 6.0, float("nan")])
    assert store.n_rejected == 0 and store.during(-1.0, 1.0, 1.0) == {}
    store.add([0.3], ["a"], [8.0], [9.0])
    np.testing.assert_array_equal(store.during(-1.0, 1.0, 1.0)["a"], [[8.0, 9.0]])


def _brute_open_label(pipe, o, names):
    """The keypoint whose newest frame inside the fixation (else the nearest frame to its
    middle within tolerance) is nearest in angle to the fixation's mean pixel; ``none`` if no
    keypoint has such a frame."""
    ray = pipe.camera.ray_function()
    g = np.array(ray(o["x_px"], o["y_px"]))
    frames = pipe.keypoints.during(o["start_s"], o["end_s"], o["end_s"])
    best, label = -np.inf, "none"
    for n in names:
        if n in frames:
            k = np.array(ray(*frames[n][-1]))
            if g @ k > best:
                best, label = g @ k, n
    return label


def test_the_open_fixation_is_the_detectors_labeled_one_hot_by_the_nearest_keypoint_ray():
    pipe, gaze, camera, kp, names = _pipeline()
    seen, labels = 0, set()
    for t in np.arange(float(gaze.timestamp_s[0]), float(gaze.timestamp_s[-1]), 0.02):
        pipe.advance(float(t))
        o = pipe.open_fixation()
        if o is None:
            continue
        d = pipe._sd.open_fixation
        assert o == {"start_s": d.start_s, "end_s": d.end_s, "dwell_s": d.dwell_s, "x_px": d.x_px, "y_px": d.y_px,
                     "label": o["label"], "p": o["p"]}
        assert o["label"] == _brute_open_label(pipe, o, names)
        assert o["p"] == {n: (1.0 if n == o["label"] else 0.0) for n in names}
        seen += o["label"] != "none"
        labels.add(o["label"])
    assert seen > 10 and len(labels) >= 3


def test_gaze_rows_out_of_order_repeated_or_absurd_are_dropped_and_counted():
    pipe = GazePipeline(*_inputs()[1:3], ["a"], default_gaze_model())
    nan = float("nan")
    # one call: a repeat, a step back, a NaN time (which must not block what follows)
    pipe.add_gaze([0.0, 0.1, 0.1, 0.05, nan, 0.2], [1.0] * 6, [2.0] * 6, [0.5, -0.5, 1.0, 1.0, 1.0, 1.5])
    assert pipe.n_rejected_samples == 3 and pipe.last_sample_t_s == 0.2
    np.testing.assert_array_equal(pipe._g_t[-1], [0.0, 0.1, 0.2])
    np.testing.assert_array_equal(pipe._g_c[-1], [0.5, 0.0, 1.0])  # confidence clipped into [0, 1]
    # the next call: before or at the last sample is dropped; the count adds up
    pipe.add_gaze([0.15, 0.2, 0.3], [1e7, 5.0, 1e7 - 1], [5.0, 1e7, 6.0], [nan, 0.3, np.inf])
    assert pipe.n_rejected_samples == 5 and pipe.last_sample_t_s == 0.3
    np.testing.assert_array_equal(pipe._g_t[-1], [0.3])
    assert pipe._g_x[-1].tolist() == [1e7 - 1] and pipe._g_c[-1].tolist() == [0.0]  # inf confidence: 0
    # one sample as scalars (a GazeSample); |x| or |y| of 1e7 is a lost position
    pipe.add_gaze(0.4, 1e7, 3.0, 0.7)
    pipe.add_gaze(0.5, 3.0, -1e7, float("nan"))
    assert np.isnan(pipe._g_x[-2][0]) and np.isnan(pipe._g_y[-1][0]) and pipe._g_c[-2].tolist() == [0.7]
    assert pipe._g_c[-1].tolist() == [0.0] and pipe.last_sample_t_s == 0.5 and pipe.n_rejected_samples == 5


def test_keypoint_frames_at_the_tolerance_and_at_now_count_and_pruning_waits_a_second():
    store = KeypointStore(["a"], frame_tolerance_s=0.03125)  # binary-exact times
    store.add([0.53125], ["a"], [1.0], [2.0])
    np.testing.assert_array_equal(store.during(0.5, 0.5, 0.53125)["a"], [[1.0, 2.0]])  # |t - mid| = tolerance, t = now
    assert store.during(0.5, 0.5, 0.53125 - 2 ** -20) == {}  # not yet seen
    assert store.during(0.49, 0.49, 1.0) == {}  # just over the tolerance
    store.add([1e12, 2.0], ["a", "a"], [1.0, 1.0], [1.0, 1.0])
    assert store.n_rejected == 1 and store.during(1.9, 2.1, 3.0)["a"].shape == (1, 2)
    ts = np.arange(0, 40, 0.25)
    big = KeypointStore(["a"])
    big.add(ts, ["a"] * len(ts), ts, ts)
    big.prune(30.0)
    assert big._t["a"][0] == 30.0
    big.prune(30.75)  # less than a second past the last prune: nothing yet
    assert big._t["a"][0] == 30.0
    big.prune(31.0)  # a second past it: pruned
    assert big._t["a"][0] == 31.0


def test_a_failed_calibration_waits_one_more_second_each_time():
    pipe = GazePipeline(*_inputs()[1:3], ["a"], default_gaze_model())
    t = np.arange(0.0, 3.6, 1 / 120)
    pipe.add_gaze(t, np.full(len(t), np.nan), np.full(len(t), np.nan), np.zeros(len(t)))  # the tracker sees nothing
    pipe.advance(10.0)
    # tried at 1.5 s, 2.5 s and 3.5 s of gaze; not at every sample after the first failure
    assert pipe.n_calibration_failures == 3 and pipe.calibration_s == 4.5 and not pipe.calibrated


def test_an_open_fixation_with_no_keypoint_in_view_is_none():
    pipe, gaze, camera, kp, names = _pipeline()
    pipe.keypoints = KeypointStore(names)  # the scene camera found no keypoint at all
    nones = 0
    for t in np.arange(float(gaze.timestamp_s[0]), float(gaze.timestamp_s[0]) + 6.0, 0.05):
        pipe.advance(float(t))
        o = pipe.open_fixation()
        if o is not None:
            assert o["label"] == "none" and set(o["p"].values()) == {0.0}
            nones += 1
    assert nones > 5
