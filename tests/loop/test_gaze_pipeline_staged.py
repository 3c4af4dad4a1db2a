"""The gaze pipeline's fast lookups and its staged mode (background and thread fits).

The keypoint store finds the same frames as the array search it replaced (``searchsorted``
inside the fixation, ``argmin`` of |t − middle| outside); staged labeling gives the same
labeled fixations, in the same order, as labeling them in the closing step, each two
control steps later (one after a burst of more than two).
"""

import numpy as np
from test_loop_equals_old_tracker import _inputs

from gazeassist.loop.gaze_pipeline import GazePipeline, KeypointStore


def _reference_during(store_t, store_xy, start_s, end_s, now_s, tol):
    """The array implementation the store had (the oracle)."""
    out = {}
    mid = 0.5 * (start_s + end_s)
    for n, t in store_t.items():
        t = np.asarray(t, dtype=float)
        xy = np.asarray(store_xy[n], dtype=float).reshape(-1, 2)
        if not len(t):
            continue
        a = int(np.searchsorted(t, start_s, side="left"))
        b = int(np.searchsorted(t, end_s, side="right"))
        if b > a:
            out[n] = xy[a:b]
            continue
        j = int(np.argmin(np.abs(t - mid)))
        if abs(t[j] - mid) <= tol and t[j] <= now_s:
            out[n] = xy[j:j + 1]
    return out


def test_keypoint_store_finds_the_frames_the_array_search_found():
    rng = np.random.default_rng(0)
    names = ["a", "b", "c"]
    store = KeypointStore(names, frame_tolerance_s=0.05)
    ref_t = {n: [] for n in names}
    ref_xy = {n: [] for n in names}
    t = 0.0
    for _ in range(400):
        t += float(rng.choice([0.0, 1 / 30, 0.1, 0.5]))  # repeated times, gaps, frames with some keypoints missing
        for n in names:
            if rng.random() < 0.7:
                x, y = rng.uniform(0, 1000, 2)
                store.add([t], [n], [x], [y])
                ref_t[n].append(t)
                ref_xy[n].append((x, y))
    for _ in range(600):
        s = float(rng.uniform(-1, t + 1))
        e = s + float(rng.choice([0.0, 0.01, 0.2, 0.7]))
        now = e + float(rng.choice([0.0, -0.02, 0.3]))
        got = store.during(s, e, now)
        want = _reference_during(ref_t, ref_xy, s, e, now, 0.05)
        assert got.keys() == want.keys()
        for n in want:
            np.testing.assert_array_equal(got[n], want[n])
        packed = store.during_packed(s, e, now)
        assert [names[i] for i in packed.index] == list(want)
        assert list(packed.counts) == [len(want[n]) for n in want]
        np.testing.assert_array_equal(packed.xy_px, np.concatenate(list(want.values())) if want else np.zeros((0, 2)))


def test_keypoint_store_prune_keeps_what_later_fixations_read():
    store = KeypointStore(["a"], frame_tolerance_s=1 / 30)
    ts = np.arange(0, 60, 1 / 30)
    store.add(ts, ["a"] * len(ts), ts * 10, ts * 20)
    before = store.during(40.0, 40.5, 41.0)["a"].copy()
    store.prune(30.0)
    assert store._t["a"][0] >= 30.0 and len(store._t["a"]) == len(store._xy["a"]) // 2
    np.testing.assert_array_equal(store.during(40.0, 40.5, 41.0)["a"], before)


def _run(staged: bool):
    old, goals, camera, gaze, kp, js, rb = _inputs()
    names = [str(n) for n in old["keypoint_names"]]
    from gazeassist.loop.assist_loop import default_gaze_model

    pipe = GazePipeline(goals, camera, names, default_gaze_model(), stage_fixations=staged)
    pipe.add_gaze(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence)
    pipe.keypoints.add(kp.timestamp_s, kp.name, kp.x_px, kp.y_px)
    out = []
    t0, t1 = float(gaze.timestamp_s[0]), float(gaze.timestamp_s[-1])
    for k, t in enumerate(np.arange(t0, t1 + 0.1, 0.01)):
        out += [(k, f) for f in pipe.advance(float(t))]
    return out, pipe


def test_staged_labeling_gives_the_same_fixations_two_steps_later():
    inline, p_inline = _run(False)
    staged, p_staged = _run(True)
    assert len(inline) == len(staged) > 10
    same_step = {}
    for k_i, _ in inline:
        same_step[k_i] = same_step.get(k_i, 0) + 1
    for (k_i, a), (k_s, b) in zip(inline, staged):
        # two steps later; a burst of more than two (the detector's start-up replay closes
        # three at once) is caught up in the next step
        assert k_s == k_i + (2 if same_step[k_i] <= 2 else 1)
        assert a.keys() == b.keys() and a["label"] == b["label"] and a["p"] == b["p"]
        assert (a["start_s"], a["end_s"], a["x_px"], a["y_px"]) == (b["start_s"], b["end_s"], b["x_px"], b["y_px"])
        np.testing.assert_array_equal(a["belief"], b["belief"])
    assert p_staged.n_pending_fixations == 0
    assert p_inline.n_fixation_stages == p_staged.n_fixation_stages == 3 * len(inline)


def _niceness() -> int:
    import os

    return os.nice(0)


def test_background_fit_worker_runs_at_lower_priority():
    import os

    from gazeassist.loop.gaze_pipeline import WORKER_NICE, make_executor

    assert WORKER_NICE > 0
    ex = make_executor("background", worker_nice=5)
    try:
        got = ex.submit(_niceness).result(timeout=120)
    finally:
        ex.shutdown()
    assert got == min(os.nice(0) + 5, 19)


def test_two_fixations_closed_at_once_are_staged_one_stage_per_step():
    """Exactly two pending fixations (not a burst of more): one stage per step, so the first
    comes out two steps after closing and the second two steps after it."""
    inline, _ = _run(False)
    old, goals, camera, gaze, kp, js, rb = _inputs()
    names = [str(n) for n in old["keypoint_names"]]
    from gazeassist.loop.assist_loop import default_gaze_model

    pipe = GazePipeline(goals, camera, names, default_gaze_model(), stage_fixations=True)
    pipe.add_gaze(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence)
    pipe.keypoints.add(kp.timestamp_s, kp.name, kp.x_px, kp.y_px)
    t0 = float(gaze.timestamp_s[0])
    got = []
    for t in np.arange(t0, t0 + 4.0, 0.01):  # past the start-up burst
        got += pipe.advance(float(t))
    for _ in range(5):  # drain what is pending
        got += pipe.advance(float(t))
    assert pipe.n_pending_fixations == 0
    n0 = len(got)
    # the next two fixations the detector closes (found on the inline run, same 0.01 s grid):
    # advance in one jump to the step that closed the second of them
    closed_before = pipe.n_fixation_stages
    closing = [k for k, _ in inline]
    assert closing[n0 + 2] > closing[n0 + 1]  # the third closes later: exactly two in the jump
    t_jump = t0 + 0.01 * closing[n0 + 1]
    out = pipe.advance(float(t_jump))
    assert out == [] and pipe.n_pending_fixations == 2
    seq = [len(pipe.advance(float(t_jump))) for _ in range(4)]
    assert seq == [0, 1, 0, 1]
    assert pipe.n_fixation_stages == closed_before + 6
