"""The main-sequence rule (VOR / pursuit vs saccades): one predicate, batch == streaming, head-free gaze."""

import math

import numpy as np
import pytest

from gazeassist.base import CameraModel, GazeSamples
from gazeassist.base.errors import GazeassistError
from gazeassist.events import StreamingDetector, detect_fixations, make_detector
from gazeassist.events.mainseq import MainSequenceParams, MainSequenceStream, is_pursuit, pursuit_mask
from gazeassist.events.postprocess import FIX, NOISE, SAC
from gazeassist.events.synthetic import synthetic_gaze, synthetic_head_free_gaze

from events_testutil import intervals

P = MainSequenceParams()


def _plain(gaze):
    """The same gaze without its head-orientation columns."""
    return GazeSamples(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence)


def _sweep_share(events, truth) -> float:
    sweep = (truth.kind == 2) | (truth.kind == 3)
    return float(np.isin(events[sweep], ["fixation", "pursuit"]).mean())


def _kappa(a: np.ndarray, b: np.ndarray) -> float:
    po = np.mean(a == b)
    pe = a.mean() * b.mean() + (1 - a.mean()) * (1 - b.mean())
    return float((po - pe) / (1 - pe))


@pytest.fixture(scope="module")
def headfree(camera):
    return synthetic_head_free_gaze(90.0, 120.0, camera, seed=101, blink_rate_hz=0.1)


@pytest.mark.parametrize(
    "duration_s, amplitude_deg, peak_deg_s, expected",
    [
        pytest.param(0.065, 20.0, 450.0, False, id="20deg-saccade"),
        pytest.param(0.030, 2.0, 150.0, False, id="2deg-saccade"),
        pytest.param(0.5, 30.0, 120.0, True, id="30deg-in-500ms"),
        pytest.param(0.12, 8.0, 70.0, True, id="slow-peak"),
        pytest.param(0.25, 80.0, 600.0, True, id="longer-than-max"),
    ],
)
def test_rule_on_floats_and_arrays(duration_s, amplitude_deg, peak_deg_s, expected):
    assert bool(is_pursuit(duration_s, amplitude_deg, peak_deg_s, P, math.exp)) is expected
    arr = is_pursuit(np.array([duration_s]), np.array([amplitude_deg]), np.array([peak_deg_s]), P)
    assert arr.tolist() == [expected]


def test_bad_parameters_are_user_errors():
    with pytest.raises(GazeassistError, match="main_sequence_peak_fraction=1.5: must be in"):
        MainSequenceParams(peak_fraction=1.5)
    with pytest.raises(GazeassistError, match="main_sequence_duration_factor=0.5") as e:
        make_detector("ivt", main_sequence_duration_factor=0.5)
    assert e.value.column == "main_sequence_duration_factor"


def test_stream_driver_equals_batch_driver_with_gaps_and_long_runs():
    rng = np.random.default_rng(5)
    n = 4000
    # Runs of random lengths (some beyond max_saccade_s), random links (gaps), random rays.
    labels = np.repeat(rng.choice([FIX, SAC, NOISE], size=400, p=[0.5, 0.4, 0.1]), rng.integers(1, 20, 400))[:n]
    n = len(labels)
    rays = rng.normal(size=(n, 3)) * 0.05 + [0, 0, 1]
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    v = rng.uniform(10, 500, n)
    link = rng.uniform(size=n) > 0.03
    link[0] = False
    batch = labels.copy()
    batch[pursuit_mask(labels, rays, v, link, 0.01, P)] = FIX
    ms = MainSequenceStream(P, 0.01)
    got = {}
    for i in range(n):
        for j, lab in ms.push(i, int(labels[i]), *rays[i], float(v[i]), bool(link[i])):
            assert j not in got
            got[j] = lab
    for j, lab in ms.flush():
        got[j] = lab
    assert [got[i] for i in range(n)] == batch.tolist()
    assert (batch != labels).any()  # the data exercises the rule


@pytest.mark.parametrize("method", ["ivt", "ibmm"])
@pytest.mark.parametrize("with_head", [False, True], ids=["head-unknown", "head-known"])
def test_streaming_equals_batch_on_head_free_gaze(method, with_head, headfree, camera):
    gaze, _ = headfree
    gaze = gaze if with_head else _plain(gaze)
    det = make_detector(method).fit(gaze, camera)
    batch = det.predict(gaze, camera).fixations
    sd = StreamingDetector(det, camera)
    got = []
    q = np.column_stack([gaze.extra[c] for c in ("head_qx", "head_qy", "head_qz", "head_qw")]) if with_head else None
    for i in range(len(gaze)):
        f = sd.push(gaze.timestamp_s[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i], head=None if q is None else q[i])
        got += intervals(f)
    got += intervals(sd.flush())
    assert got == intervals(batch)


def test_streaming_delay_bound_with_the_rule(headfree, camera):
    """The documented bound: the old one plus max_saccade_s and one sample."""
    gaze, _ = headfree
    gaze = _plain(gaze)
    det = make_detector("ibmm").fit(gaze, camera)
    sd = StreamingDetector(det, camera)
    t = gaze.timestamp_s
    delays = []
    for i in range(len(gaze)):
        f = sd.push(t[i], gaze.x_px[i], gaze.y_px[i], gaze.confidence[i])
        delays += [t[i] - t[e - 1] for e in f.extra["end_index"]]
    p = det.post
    bound_s = max(p.max_gap_s, p.max_hole_s) + p.merge_window_s + det.main_sequence_params.max_saccade_s + 2 * det.sample_period_s_ + 0.05
    assert delays and max(delays) <= bound_s


@pytest.mark.parametrize("method", ["ivt", "ibmm"])
def test_head_free_sweeps_are_fixation_or_pursuit_and_saccades_stay(method, camera):
    """Held-out seeds (defaults were set on seeds 0-2): >= 90 % of VOR/pursuit samples are
    fixation or pursuit; saccade kappa on ordinary synthetic gaze does not drop."""
    gaze, truth = synthetic_head_free_gaze(120.0, 120.0, camera, seed=202, blink_rate_hz=0.1)
    plain = _plain(gaze)
    before = np.asarray(detect_fixations(plain, camera, method=method, main_sequence=False).events.event).astype(str)
    after = np.asarray(detect_fixations(plain, camera, method=method).events.event).astype(str)
    assert _sweep_share(before, truth) < 0.6  # the problem is real without the rule
    assert _sweep_share(after, truth) >= 0.9
    assert _kappa(truth.labels == SAC, after == "saccade") >= _kappa(truth.labels == SAC, before == "saccade")
    g2, t2 = synthetic_gaze(120.0, 120.0, camera, seed=203, blink_rate_hz=0.1)
    k_before = _kappa(t2.labels == SAC, np.asarray(detect_fixations(g2, camera, method=method, main_sequence=False).events.event) == "saccade")
    k_after = _kappa(t2.labels == SAC, np.asarray(detect_fixations(g2, camera, method=method).events.event) == "saccade")
    assert k_after >= k_before - 0.005


def test_pursuit_samples_are_labelled_pursuit_and_lie_in_fixations(camera):
    gaze, truth = synthetic_head_free_gaze(60.0, 120.0, camera, seed=7)
    res = detect_fixations(_plain(gaze), camera, method="ivt")
    ev = np.asarray(res.events.event).astype(str)
    assert (ev == "pursuit").sum() > 0.3 * ((truth.kind == 2) | (truth.kind == 3)).sum()
    inside = np.zeros(len(gaze), dtype=bool)
    for s, e in intervals(res.fixations):
        inside[s:e] = True
    # Pursuit lies in fixations, except final saccade runs the after-merge check turned
    # into pursuit (events only: fixations are not re-merged across them).
    assert inside[ev == "pursuit"].mean() > 0.99


def test_detector_parameters_round_trip(tmp_path, camera):
    gaze, _ = synthetic_gaze(5.0, 120.0, camera, seed=1)
    det = make_detector("ivt", main_sequence_peak_fraction=0.3, max_saccade_s=0.15).fit(gaze, camera)
    back = make_detector("ivt").load(det.save(tmp_path / "d.json"))
    assert back.get_params() == det.get_params()
    assert back.main_sequence_params == MainSequenceParams(duration_factor=2.5, peak_fraction=0.3, max_saccade_s=0.15)


def test_lund_saccade_kappa_holds_with_the_rule(lund_dir):  # default suite: ~6 s, real data
    """Real human-labelled data (Lund 2013): I-BMM image saccade kappa stays >= .83 with the
    rule on, and neither detector's saccade kappa drops against the rule off."""
    from gazeassist.bench.headfree import lund_rows
    from gazeassist.io.lund import read_lund

    rows = {(r.method, r.main_sequence): r.kappa for r in lund_rows(read_lund(lund_dir))}
    assert rows[("ibmm", True)][("saccade", "img")] >= 0.83
    for m in ("ivt", "ibmm"):
        for stim in ("img", "dots"):
            assert rows[(m, True)][("saccade", stim)] >= rows[(m, False)][("saccade", stim)] - 0.005


def _kept(truth_sac: np.ndarray, ev: np.ndarray) -> float:
    """Share of true saccades with at least half their samples saccade or pso."""
    e = np.diff(np.concatenate([[0], truth_sac.astype(np.int8), [0]]))
    st, en = np.flatnonzero(e == 1), np.flatnonzero(e == -1)
    return float(np.mean([np.isin(ev[a:b], ["saccade", "pso"]).mean() >= 0.5 for a, b in zip(st, en)]))


@pytest.mark.parametrize("method", ["ibmm", "ivt"])
@pytest.mark.parametrize("seed", [pytest.param(11, id="seed11"), pytest.param(13, id="seed13")])
def test_vor_without_head_pose_is_fixation_or_pursuit_and_real_saccades_are_kept(camera, method, seed):
    """A person holding targets while turning the head, no head pose (the rules were set on seeds 0-2):
    >= 90 % of the holding samples are fixation or pursuit, >= 95 % of the real saccades kept."""
    from gazeassist.events.synthetic import synthetic_vor_gaze

    gaze, truth = synthetic_vor_gaze(40.0, 120.0, camera, seed=seed)
    ev = np.asarray(detect_fixations(gaze, camera, method=method).events.event).astype(str)
    hold = truth.labels != SAC
    assert np.isin(ev[hold], ["fixation", "pursuit"]).mean() >= 0.9
    assert _kept(truth.labels == SAC, ev) >= 0.95
    assert _kappa(truth.labels == SAC, ev == "saccade") >= 0.75
    # Without the rule the same trace is the problem the issue describes.
    off = np.asarray(detect_fixations(gaze, camera, method=method, main_sequence=False).events.event).astype(str)
    assert np.isin(off[hold], ["fixation", "pursuit"]).mean() < 0.8


def test_after_merge_check_on_a_joined_saccade_run():
    """Post-processing joins two candidate runs across a short dip; the joined run is checked again."""
    from gazeassist.events.mainseq import MIN_SACCADE_S, short_runs

    mask = np.array([0, 1, 0, 1, 1, 1, 0, 0], bool)
    link = np.ones(8, bool)
    link[4] = False  # a time gap cuts the second run in two
    np.testing.assert_array_equal(short_runs(mask, link, 1 / 120, MIN_SACCADE_S), [0, 1, 0, 1, 0, 0, 0, 0])


def test_each_bad_parameter_is_named_as_the_detector_parameter():
    for kw, param in ((dict(duration_factor=0.5), "main_sequence_duration_factor"),
                      (dict(peak_fraction=1.0), "main_sequence_peak_fraction"),
                      (dict(max_saccade_s=0.0), "max_saccade_s"),
                      (dict(max_saccade_s=math.inf), "max_saccade_s")):
        with pytest.raises(GazeassistError) as e:
            MainSequenceParams(**kw)
        v = next(iter(kw.values()))
        assert e.value.column == param and f"invalid main-sequence parameter {param}={v!r}: must be" in str(e.value)
