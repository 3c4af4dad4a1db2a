"""The per-fixation fast paths of the streaming HMM labeler equal the generic formulas bit for bit.

The control step in which a fixation closes runs :meth:`HMMFilter.push` (constants per
parameter set, one-row costs, :func:`_forward_one`) and the packed keypoint form; these
tests hold them to the batch building blocks they replace (``hmm_costs``,
``log_transfer``, ``log_forward_step``, the mapping form) with exact equality, over
sequences with invisible keypoints, fixations without gaze, gaps, a calibration offset
and a parameter swap in the middle.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.labeling import FixationRecord, PackedKeypoints, StreamingLabeler
from gazeassist.labeling.decoding import initial_log_alpha, log_forward_step, log_transfer, viterbi_step
from gazeassist.labeling.features import velocity_distance
from gazeassist.labeling.hmm import HMMFilter, HMMParams, _forward_one, hmm_costs


class _Reference:
    """The streaming filter step written with the batch functions (what HMMFilter.push was)."""

    def __init__(self, n: int, max_gap_s: float | None) -> None:
        self.n, self.max_gap_s = n, max_gap_s
        self.prev = None
        self.delta = None
        self.log_alpha = None

    def push(self, params: HMMParams, start_s, end_s, g_raw, kp):
        n = self.n
        rv = np.atleast_2d(params.offset_rotvec_rad)[-1]
        inv = None if not np.any(rv) else Rotation.from_rotvec(rv).inv()

        def correct(g):
            return g if inv is None or not math.isfinite(g[0]) else inv.apply(g)

        prev = self.prev
        linked = prev is not None and (self.max_gap_s is None or start_s - prev[0] <= self.max_gap_s)
        g = correct(g_raw)
        d = kp - g
        position = 0.5 * np.einsum("ij,ij->i", d, d)
        position[position != position] = np.inf
        forced = not math.isfinite(g[0]) or not math.isfinite(float(position.min()))
        if linked:
            v = velocity_distance(correct(prev[1]), g, prev[2], kp)
            v[v != v] = 0.0
        else:
            v = np.zeros((n, n))
        unary, pairwise = hmm_costs(position[None], v[None], np.array([linked]), np.array([forced]), params)
        unary, pairwise = unary[0], pairwise[0]
        logw = log_transfer(unary[None], pairwise[None], np.array([linked]), 1.0)[0]
        if self.delta is None or not linked:
            best_prev = 0 if self.delta is None else int(self.delta.argmin())
            self.delta, _ = viterbi_step(np.zeros(n + 1) if self.delta is None else self.delta, unary, np.zeros((n + 1, n + 1)))
            back = np.full(n + 1, best_prev, dtype=np.int64)
            self.log_alpha, _ = log_forward_step(initial_log_alpha(n + 1), logw)
        else:
            self.delta, back = viterbi_step(self.delta, unary, pairwise)
            self.log_alpha, _ = log_forward_step(self.log_alpha, logw)
        self.prev = (end_s, g_raw, kp)
        return back


def _rays_sequence(rng, m: int, n: int):
    """m fixations of n keypoint rays near the optical axis, with holes: invisible keypoints,
    fixations without gaze, fixations with no keypoint at all."""
    out = []
    t = 0.0
    for i in range(m):
        kp = rng.normal(0, 0.15, (n, 3))
        kp[:, 2] = 1.0
        kp /= np.linalg.norm(kp, axis=1, keepdims=True)
        target = kp[rng.integers(n)]
        g = target + rng.normal(0, 0.01, 3)
        g /= np.linalg.norm(g)
        if rng.random() < 0.2:
            kp[rng.integers(n)] = np.nan
        if i % 17 == 5:
            g = np.full(3, np.nan)
        if i % 23 == 7:
            kp[:] = np.nan
        dur = rng.uniform(0.1, 0.6)
        gap = 2.0 if i % 29 == 13 else rng.uniform(0.03, 0.1)
        out.append((t, t + dur, g, kp))
        t += dur + gap
    return out


@pytest.mark.parametrize("offset_deg", [0.0, 4.0])
def test_hmm_filter_push_equals_batch_formulas_bit_for_bit(offset_deg):
    rng = np.random.default_rng(7)
    n, m = 6, 160
    names = [f"k{i}" for i in range(n)]
    start = HMMParams.start(n)
    p0 = HMMParams(start.sigma_position_rad, start.sigma_velocity_rad, start.outlier_velocity, start.stay, start.frequency,
                   np.array([[0.0, math.radians(offset_deg), 0.0]]), start.field_sr)
    freq = rng.dirichlet(np.ones(n + 1))
    freq[2] = 0.0  # a state the fit found never used: log π = −inf
    p1 = HMMParams(0.03, 0.05, 0.1, 0.6, freq, np.array([[0.01, -0.02, 0.005]]), start.field_sr)
    filt = HMMFilter(names, calibration_fixations=10**6, max_gap_s=1.0, start=p0)
    ref = _Reference(n, max_gap_s=1.0)
    for i, (s, e, g, kp) in enumerate(_rays_sequence(rng, m, n)):
        if i == m // 2:
            filt._swap_in(p1)  # what a refit does; the cached corrected gaze must not survive it
        back = ref.push(filt.params, s, e, g, kp)
        t, label, proba, _, _ = filt.push(s, e, g, kp)
        assert t == i
        np.testing.assert_array_equal(filt._delta, ref.delta)
        np.testing.assert_array_equal(filt._log_alpha, ref.log_alpha)
        np.testing.assert_array_equal(filt._back[-1], back)
        np.testing.assert_array_equal(proba, np.exp(ref.log_alpha[:n]))
        assert label == (names + ["none"])[int(ref.delta.argmin())]


def test_forward_one_equals_log_forward_step():
    rng = np.random.default_rng(3)
    for trial in range(200):
        k = 7
        la = np.log(rng.dirichlet(np.ones(k)))
        lw = rng.normal(-3, 2, (k, k))
        if trial % 3 == 0:
            lw[:, rng.integers(k)] = -np.inf  # an invisible keypoint: no way into it
        if trial % 5 == 0:
            la[rng.integers(k)] = -np.inf
        if trial % 7 == 0:
            lw[:] = -np.inf  # nothing possible: the general path's log-uniform answer
        np.testing.assert_array_equal(_forward_one(la, lw), log_forward_step(la, lw)[0])


def test_packed_keypoints_label_like_the_mapping_form():
    cam = CameraModel.pinhole(1280, 720, 800.0)
    names = ["a", "b", "c", "d"]
    rng = np.random.default_rng(5)
    by_map = StreamingLabeler(cam, names)
    by_pack = StreamingLabeler(cam, names)
    for i in range(60):
        frames = {n: rng.uniform(100, 1100, (int(rng.integers(1, 5)), 2)) for n in names if rng.random() < 0.8}
        look = frames[next(iter(frames))][0] if frames else np.array([640.0, 360.0])
        gaze = look + rng.normal(0, 3, (int(rng.integers(0, 9)), 2))
        s, e = i * 0.5, i * 0.5 + 0.3
        order = [k for k, n in enumerate(names) if n in frames]
        packed = PackedKeypoints(np.concatenate([frames[names[k]] for k in order]) if order else np.zeros((0, 2)),
                                 tuple(order), tuple(len(frames[names[k]]) for k in order))
        a = by_map.push_fixation(FixationRecord(s, e, gaze, frames, *look))
        b = by_pack.push_fixation(FixationRecord(s, e, gaze, packed, *look))
        assert (a.index, a.label) == (b.index, b.label)
        np.testing.assert_array_equal(a.probabilities, b.probabilities)


def test_packed_keypoints_with_wrong_counts_is_an_error():
    lab = StreamingLabeler(CameraModel.pinhole(1280, 720, 800.0), ["a", "b"])
    bad = PackedKeypoints(np.zeros((3, 2)), (0, 1), (1, 1))
    with pytest.raises(GazeassistError, match=r"PackedKeypoints: 3 rows but counts \[1, 1\] for columns \[0, 1\]$") as e:
        lab.push_fixation(FixationRecord(0.0, 0.2, np.zeros((2, 2)), bad))
    assert e.value.column == "keypoint_xy_px"
    # a column with no rows, and more owners than counts, are refused the same way
    for bad in (PackedKeypoints(np.zeros((1, 2)), (0, 1), (1, 0)), PackedKeypoints(np.zeros((1, 2)), (0, 1), (1,))):
        with pytest.raises(GazeassistError, match="PackedKeypoints") as e:
            lab.push_fixation(FixationRecord(0.0, 0.2, np.zeros((2, 2)), bad))
        assert e.value.column == "keypoint_xy_px"


def test_hmm_streaming_refuses_gamma_and_temperature_by_name():
    cam = CameraModel.pinhole(1280, 720, 800.0)
    for kw in ({"gamma": 0.3}, {"temperature": 0.5}):
        with pytest.raises(GazeassistError, match="sets its own weights; gamma and temperature are for method='viterbi'$") as e:
            StreamingLabeler(cam, ["a", "b"], method="hmm", **kw)
        assert e.value.column == "gamma"


def test_rays_then_push_rays_is_push_fixation():
    cam = CameraModel.pinhole(1280, 720, 800.0)
    one, two = StreamingLabeler(cam, ["a", "b"]), StreamingLabeler(cam, ["a", "b"])
    for i in range(30):
        rec = FixationRecord(i * 0.4, i * 0.4 + 0.25, np.array([[300.0 + i, 300.0]]),
                             {"a": np.array([[300.0, 300.0]]), "b": np.array([[700.0, 310.0 + i]])})
        r1 = one.push_fixation(rec)
        r2 = two.push_rays(rec.start_s, rec.end_s, *two.rays(rec))
        assert r1.label == r2.label
        np.testing.assert_array_equal(r1.probabilities, r2.probabilities)


class _Capture:
    """An executor that records what a refit is given and never finishes it."""

    def __init__(self):
        self.rays = []

    def submit(self, fn, rays, **kw):
        from concurrent.futures import Future

        self.rays.append(rays)
        return Future()


def test_refit_window_is_the_last_fixations_pushed():
    rng = np.random.default_rng(11)
    n, window = 4, 6
    ex = _Capture()
    filt = HMMFilter([f"k{i}" for i in range(n)], calibration_fixations=3, refit_every=5, window=window, max_gap_s=1.0,
                     refit_executor=ex)
    pushed = []
    for i, (s, e, g, kp) in enumerate(_rays_sequence(rng, 300, n)):
        linked_before = filt._prev is not None and s - filt._prev[0] <= 1.0
        pushed.append((0.5 * (s + e), g, kp, linked_before))
        n_sub = len(ex.rays)
        filt.push(s, e, g, kp)
        if len(ex.rays) > n_sub:
            got = ex.rays[-1]
            want = pushed[-min(len(pushed), window):]
            np.testing.assert_array_equal(got.mid_s, [w[0] for w in want])
            np.testing.assert_array_equal(got.gaze_ray, np.array([w[1] for w in want]))
            np.testing.assert_array_equal(got.keypoint_ray, np.array([w[2] for w in want]))
            assert got.link.tolist() == [False] + [w[3] for w in want[1:]]
            filt._refit_future = None  # "done" without a result: the next due refit is submitted
    assert len(ex.rays) > 40  # well past the buffers' growth and their compaction (2 x window)


def _clean_rays(rng, m: int, n: int):
    """m fixations, each 0.5° from one of n fixed keypoints 5° apart (no holes)."""
    az = np.radians(5.0 * np.arange(n))
    kp = np.stack([np.sin(az), np.zeros(n), np.cos(az)], axis=1)
    out = []
    for i in range(m):
        target = int(rng.integers(n))
        g = kp[target] + rng.normal(0, 0.005, 3)
        out.append((0.4 * i, 0.4 * i + 0.3, g / np.linalg.norm(g), kp.copy(), target))
    return out


class _Failing:
    """An executor whose every job has failed (what a refit that raises looks like)."""

    def __init__(self):
        self.n_submitted = 0

    def submit(self, fn, *args, **kw):
        from concurrent.futures import Future

        self.n_submitted += 1
        fut = Future()
        fut.set_exception(RuntimeError("refit failed"))
        return fut


def test_a_failed_background_refit_is_counted_once_and_keeps_the_parameters():
    from gazeassist.labeling.hmm import HMMFilter

    ex = _Failing()
    f = HMMFilter(("a", "b", "c"), calibration_fixations=3, window=50, refit_executor=ex)
    seq = _clean_rays(np.random.default_rng(3), 7, 3)
    for s, e, g, kp, _ in seq[:4]:
        f.push(s, e, g, kp)
    assert ex.n_submitted == 1 and f.n_refit_errors == 1 and f.n_refits == 0
    assert f.params is f.start and not f.refit_pending
    for s, e, g, kp, _ in seq[4:]:
        f.push(s, e, g, kp)
    assert ex.n_submitted == 2 and f.n_refit_errors == 2 and f.n_refits == 0


def test_a_finished_background_refit_is_swapped_in_at_the_next_push():
    from concurrent.futures import ThreadPoolExecutor

    from gazeassist.labeling.hmm import HMMFilter

    seq = _clean_rays(np.random.default_rng(4), 12, 3)
    with ThreadPoolExecutor(1) as ex:
        f = HMMFilter(("a", "b", "c"), calibration_fixations=10, window=50, refit_executor=ex)
        for s, e, g, kp, _ in seq[:10]:
            f.push(s, e, g, kp)
        assert f.refit_pending
        fitted = f._refit_future.result()[0]  # wait for the fit itself (no clock involved)
        assert f.n_refits == 0 and f.params is f.start
        s, e, g, kp, _ = seq[10]
        f.push(s, e, g, kp)
    assert f.n_refits == 1 and f.params is fitted and not f.refit_pending


def test_the_best_path_ends_in_the_last_fixations_best_state():
    from gazeassist.labeling.hmm import HMMFilter

    names = ("a", "b", "c")
    for target in range(3):
        f = HMMFilter(names, calibration_fixations=1000)
        seq = _clean_rays(np.random.default_rng(5), 6, 3)
        for s, e, g, kp, _ in seq:
            f.push(s, e, g, kp)
        az = np.radians(5.0 * target)
        _, label, _, _, _ = f.push(3.0, 3.3, np.array([np.sin(az), 0.0, np.cos(az)]), seq[0][3])
        assert label == names[target]
        path = f.best_path()
        assert len(path) == 7 and path[-1] == names[target]
        assert path[:6].tolist() == [names[x[4]] for x in seq]


def test_streaming_option_errors_name_their_column():
    cam = CameraModel.pinhole(1280, 720, 800.0)
    with pytest.raises(GazeassistError, match="max_gap_s") as e:
        StreamingLabeler(cam, ["a", "b"], max_gap_s=-1.0)
    assert e.value.column == "max_gap_s"


def test_flat_keypoint_pixel_arrays_are_read_as_rows_of_two():
    cam = CameraModel.pinhole(1280, 720, 800.0)
    one, two = StreamingLabeler(cam, ["a", "b"]), StreamingLabeler(cam, ["a", "b"])
    gaze = np.array([[610.0, 300.0]])
    flat = FixationRecord(0.0, 0.2, gaze, {"a": np.array([600.0, 300.0, 604.0, 300.0]), "b": np.array([900.0, 300.0])})
    rows = FixationRecord(0.0, 0.2, gaze, {"a": np.array([[600.0, 300.0], [604.0, 300.0]]), "b": np.array([[900.0, 300.0]])})
    ra, rb = one.push_fixation(flat), two.push_fixation(rows)
    assert ra.label == rb.label == "a"
    np.testing.assert_array_equal(ra.probabilities, rb.probabilities)
    np.testing.assert_array_equal(one.rays(flat)[1], two.rays(rows)[1])
