"""Concern scores on constructed fixation streams (batch == streaming, values by hand, errors)."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.intent.concern import DistanceConcern, LearnedConcern, WindowShareConcern


def _fix(intervals, labels, p_obstacle=None) -> Fixations:
    s = np.array([a for a, _ in intervals], dtype=float)
    e = np.array([b for _, b in intervals], dtype=float)
    extra = {"label": np.array(labels, dtype=object)}
    if p_obstacle is not None:
        extra["p_obstacle"] = np.array(p_obstacle, dtype=float)
    return Fixations(s, e, np.zeros(len(s)), np.zeros(len(s)), extra)


def test_window_share_by_hand():
    # 0-1 s tool, 1-2 s obstacle, 2-4 s tool; window 2 s, baseline 0.25
    fx = _fix([(0, 1), (1, 2), (2, 4)], ["fork_tip", "obstacle", "fork_tip"])
    m = WindowShareConcern(window_s=2.0, baseline_share=0.25, soft=False)
    r = m.predict(fx, np.array([2.0, 3.0, 4.0]))
    # t=2: fixations ended by 2 are the first two: window [0,2] holds 1 s obstacle of 2 s -> 0.5/0.25-1 = 1
    # t=3: the third fixation (ends at 4) is not closed yet: window [1,3] holds 1 s of obstacle of 1 s -> clipped share 1 -> 3
    # t=4: window [2,4]: 0 s obstacle of 2 s -> -1
    assert r == pytest.approx([1.0, 3.0, -1.0])


def test_window_share_soft_labels_weight_time():
    fx = _fix([(0, 1), (1, 2)], ["fork_tip", "obstacle"], p_obstacle=[0.2, 0.6])
    m = WindowShareConcern(window_s=2.0, baseline_share=0.2, r_max=10.0)
    r = m.predict(fx, np.array([2.0]))
    assert r[0] == pytest.approx((0.2 + 0.6) / 2 / 0.2 - 1)


def test_no_fixation_in_window_is_no_evidence():
    fx = _fix([(0, 1)], ["obstacle"])
    r = WindowShareConcern(window_s=1.0, soft=False).predict(fx, np.array([1.0, 5.0]))
    assert r[1] == 0.0 and r[0] > 0


def test_running_baseline_follows_the_user():
    # a user who always looks at the obstacle 50 % of the time: the running baseline
    # climbs toward 0.5, so the score falls toward 0 although the share stays high
    iv = [(i * 0.5, i * 0.5 + 0.5) for i in range(200)]
    fx = _fix(iv, ["obstacle" if i % 2 else "fork_tip" for i in range(200)])
    m = WindowShareConcern(window_s=2.0, baseline_share="running", prior_share=0.05, prior_s=5.0, soft=False)
    r = m.predict(fx, np.array([3.0, 99.0]))
    # t=3: 1.5 s of 3 s on the obstacle so far: baseline (1.5 + 0.05*5)/(3 + 5)
    assert r[0] == pytest.approx(0.5 / ((1.5 + 0.25) / 8.0) - 1.0)
    assert abs(r[1]) < 0.05


def test_fit_baseline_is_population_share():
    a = _fix([(0, 3), (3, 4)], ["fork_tip", "obstacle"])
    b = _fix([(0, 1), (1, 5)], ["obstacle", "none"])
    m = WindowShareConcern(soft=False).fit([a, b])
    assert m.baseline_share == pytest.approx(2 / 9)


@pytest.mark.parametrize("model", [
    pytest.param(WindowShareConcern(window_s=1.5), id="window"),
    pytest.param(WindowShareConcern(window_s=1.5, baseline_share="running"), id="running"),
])
def test_batch_equals_streaming(model):
    rng = np.random.default_rng(3)
    d = rng.uniform(0.2, 0.8, 60)
    ends = np.cumsum(d + 0.03)
    starts = ends - d
    labels = rng.choice(["fork_tip", "obstacle", "morsel_0"], 60, p=[0.7, 0.2, 0.1])
    fx = _fix(list(zip(starts, ends)), labels, p_obstacle=np.where(labels == "obstacle", 0.9, 0.05))
    times = np.arange(2.0, ends[-1], 0.01)
    batch = model.predict(fx, times)
    st = model.stream()
    out, j = [], 0
    for t in times:  # fixations pushed one at a time as they close, interleaved with reads
        while j < len(fx) and fx.end_s[j] <= t:
            st.push_fixation(fx.start_s[j], fx.end_s[j], labels[j], fx.extra["p_obstacle"][j])
            j += 1
        out.append(st.score(t))
    np.testing.assert_array_equal(batch, np.array(out))


def _concern_trial(rng, concerned_share: float):
    """Fixations where the obstacle is looked at often during 'concerned' stretches."""
    t, iv, lab = 0.0, [], []
    T = 60.0
    concern_on = lambda x: (x % 20.0) > 12.0  # noqa: E731
    while t < T:
        d = rng.uniform(0.2, 0.6)
        p = concerned_share if concern_on(t) else 0.03
        lab.append("obstacle" if rng.random() < p else "fork_tip")
        iv.append((t, t + d))
        t += d + 0.03
    times = np.arange(3.0, T, 0.1)
    return _fix(iv, lab), times, np.array([concern_on(x) for x in times])


def test_learned_concern_separates_and_round_trips(tmp_path):
    rng = np.random.default_rng(0)
    train = [_concern_trial(rng, 0.5) for _ in range(4)]
    m = LearnedConcern(window_s=2.0, soft=False).fit(train)
    fx, times, truth = _concern_trial(rng, 0.5)
    p = m.predict_proba(fx, times)
    assert p[truth].mean() > p[~truth].mean() + 0.3
    m.save(tmp_path / "c.json")
    m2 = LearnedConcern.load(tmp_path / "c.json")
    np.testing.assert_array_equal(m2.predict(fx, times), m.predict(fx, times))


def test_distance_concern_values():
    r = DistanceConcern(reference_m=0.1).predict(np.array([0.0, 0.05, 0.1, 0.2, 1.0]))
    assert r == pytest.approx([1.0, 0.5, 0.0, -1.0, -1.0])


def test_window_longer_than_trial_is_an_error():
    fx = _fix([(0, 1)], ["obstacle"])
    with pytest.raises(GazeassistError, match="longer than the trial"):
        WindowShareConcern(window_s=10.0).predict(fx, np.array([0.5, 1.0, 2.0]))


def test_bad_baseline_and_unfitted_model_are_errors(tmp_path):
    with pytest.raises(GazeassistError, match="baseline_share"):
        WindowShareConcern(baseline_share=1.5)
    with pytest.raises(GazeassistError, match="not fitted"):
        LearnedConcern().stream()
    WindowShareConcern().save(tmp_path / "w.json")
    with pytest.raises(GazeassistError, match="not a 'learned'"):
        LearnedConcern.load(tmp_path / "w.json")


def test_absence_of_evidence_is_not_less_than_usual():
    # tool fixations only: with baseline 0.05 the usual user puts 0.05 * fixation time on the
    # obstacle; below min_expected_s (0.25 s) of that, seeing none is no evidence (r = 0)
    fx = _fix([(0, 2), (2, 4), (4, 8), (8, 9), (9, 10)], ["fork_tip", "fork_tip", "fork_tip", "obstacle", "fork_tip"])
    m = WindowShareConcern(window_s=6.0, baseline_share=0.05, soft=False, min_expected_s=0.25)
    r = m.predict(fx, np.array([2.0, 4.0, 8.0, 9.0, 10.0]))
    # t=2: 2 s of fixation, 0.1 s expected < 0.25 -> 0; t=4: 4 s, 0.2 s expected -> 0
    # t=8: window [2, 8] holds 6 s of tool, 0.3 s expected >= 0.25 -> share 0 counts: -1
    # t=9: window [3, 9]: 1 s obstacle of 6 s -> (1/6)/0.05 - 1 = 7/3
    # t=10: window [4, 10]: 1 s of 6 s -> the same positive score
    assert r == pytest.approx([0.0, 0.0, -1.0, 7 / 3, 7 / 3])
    # the plain rule (min_expected_s = 0) calls the empty start "less than usual"
    r0 = WindowShareConcern(window_s=6.0, baseline_share=0.05, soft=False, min_expected_s=0.0).predict(fx, np.array([2.0, 4.0, 8.0]))
    assert r0 == pytest.approx([-1.0, -1.0, -1.0])


def test_a_glance_counts_before_the_window_is_full():
    # 0.4 s of fixation, half on the obstacle: above the baseline at once (positive evidence
    # needs no minimum), while the same short window without a glance gives 0
    m = WindowShareConcern(window_s=3.0, baseline_share=0.1, soft=False, r_max=10.0)
    fx = _fix([(0.0, 0.2), (0.2, 0.4), (0.4, 3.2)], ["fork_tip", "obstacle", "fork_tip"])
    r = m.predict(fx, np.array([0.2, 0.4, 3.2]))
    assert r[0] == 0.0
    assert r[1] == pytest.approx(0.5 / 0.1 - 1.0)
    assert r[2] == pytest.approx((0.2 / 3.0) / 0.1 - 1.0)  # 3 s window, 0.3 s expected: a low share counts


def test_min_expected_must_be_non_negative():
    with pytest.raises(GazeassistError, match="min_expected_s"):
        WindowShareConcern(min_expected_s=-1.0)


def test_max_concern_takes_the_larger_score_batch_equals_streaming():
    from gazeassist.intent.concern import MaxConcern

    fx = _fix([(0, 1), (1, 2), (2, 4)], ["fork_tip", "obstacle", "fork_tip"])
    gaze = WindowShareConcern(window_s=2.0, baseline_share=0.25, soft=False)
    dist = DistanceConcern(reference_m=0.1)
    times = np.array([2.0, 3.0, 4.0])
    d_m = np.array([0.30, 0.30, 0.02])
    rg, rd = gaze.predict(fx, times), dist.predict(d_m)  # [1, 3, -1] and [-1, -1, 0.8]
    s = MaxConcern(gaze, dist).stream()
    out = []
    pushed = 0
    for t, d in zip(times, d_m):
        while pushed < len(fx) and fx.end_s[pushed] <= t:
            s.push_fixation(fx.start_s[pushed], fx.end_s[pushed], fx.extra["label"][pushed])
            pushed += 1
        out.append(s.score(t, d))
    assert out == pytest.approx([1.0, 3.0, 0.8])
    assert out == pytest.approx(np.maximum(rg, rd))


# ---------------------------------------------------------------------- the open fixation (issue 19)
def _open_run(model, fx_closed, times, open_fix):
    """Stream the closed fixations as they end and, while ``open_fix = (start, end, label)`` lasts
    (end not yet reached), give it as the open fixation up to the current time."""
    st = model.stream()
    order = np.argsort(fx_closed.end_s)
    j, out = 0, []
    s0, e0, lab0 = open_fix
    for t in times:
        while j < len(order) and fx_closed.end_s[order[j]] <= t:
            k = order[j]
            st.push_fixation(fx_closed.start_s[k], fx_closed.end_s[k], fx_closed.extra["label"][k])
            j += 1
        st.set_open(s0, min(t, e0), lab0) if s0 <= t < e0 else st.set_open()
        out.append(st.score(t))
    return np.array(out)


def test_concern_rises_during_a_long_look_and_equals_batch_once_it_closes():
    """A 1.2 s look at the obstacle from 3.0 s: with the open fixation, r rises while it lasts
    (the closed-only batch score cannot see it before 4.2 s); once closed, the two agree."""
    fx = _fix([(0.0, 0.5), (0.55, 1.2), (1.25, 2.0), (2.05, 2.95), (3.0, 4.2), (4.25, 5.0), (5.05, 6.0)],
              ["fork_tip", "end_effector", "fork_tip", "end_effector", "obstacle", "fork_tip", "end_effector"])
    m = WindowShareConcern(window_s=3.0, baseline_share=0.05, soft=False)
    times = np.arange(3.0, 6.0, 0.05)
    batch = m.predict(fx, times)
    stream = _open_run(m, fx, times, (3.0, 4.2, "obstacle"))
    during = (times > 3.2) & (times < 4.2)
    after = times >= 4.2
    assert np.all(stream[during] > 0) and np.all(batch[during] <= 0)
    assert stream[during][0] < stream[during][-1]  # rises with the dwell so far
    np.testing.assert_array_equal(stream[after], batch[after])


def test_an_open_look_elsewhere_is_not_obstacle_evidence_and_never_double_counts():
    fx = _fix([(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)], ["fork_tip", "obstacle", "fork_tip"])
    m = WindowShareConcern(window_s=2.0, baseline_share=0.25, soft=False)
    st = m.stream()
    for k in range(3):
        st.push_fixation(fx.start_s[k], fx.end_s[k], fx.extra["label"][k])
    closed_only = st.score(3.5)
    st.set_open(3.0, 3.5, "fork_tip")  # a look at the tool: more fixation time, no obstacle time
    assert st.score(3.5) < closed_only
    # an "open" fixation reaching back into closed time counts only its new part
    st.set_open(1.5, 3.5, "obstacle")
    w = st.window.features(3.5, st.open_fix)
    assert w[4] == pytest.approx(2.0)  # fixation time in [1.5, 3.5]: 1.5-2 obstacle, 2-3 tool, 3-3.5 open
    assert w[0] == pytest.approx(1.0 / 2.0)
    # a closed fixation that reaches it replaces it
    st.push_fixation(3.0, 3.6, "obstacle")
    assert st.open_fix is None


def test_learned_and_max_concern_streams_take_the_open_fixation():
    from gazeassist.intent.concern import MaxConcern

    fx = _fix([(0.0, 1.0), (1.0, 2.0)], ["fork_tip", "fork_tip"])
    m = MaxConcern(WindowShareConcern(window_s=2.0, baseline_share=0.05, soft=False), DistanceConcern(reference_m=0.15))
    st = m.stream()
    for k in range(2):
        st.push_fixation(fx.start_s[k], fx.end_s[k], "fork_tip")
    before = st.score(2.6, 1.0)
    st.set_open(2.05, 2.6, "obstacle")
    assert st.score(2.6, 1.0) > before


# ---------------------------------------------------------------------------- mutation round 2
def test_window_features_by_hand():
    from gazeassist.intent.concern import ObstacleWindow

    w = ObstacleWindow(4.0)
    w.push(0.0, 1.0, 1.0)  # on the obstacle, in the older half of the window at t = 4
    w.push(1.0, 3.0, 0.0)
    w.push(3.0, 4.0, 0.25)  # a quarter on it (soft), in the recent half
    share, recent, n, since, tot = w.features(4.0)
    assert share == pytest.approx((1.0 + 0.25) / 4.0)
    assert recent == pytest.approx(0.25 / 2.0)  # the last w / 2 = 2 s: [2, 4]
    assert n == pytest.approx(1.25) and tot == pytest.approx(4.0)
    assert since == pytest.approx(3.0)  # the last fixation mostly on it ended at 1 s


def test_window_share_round_trips_its_parameters(tmp_path):
    m = WindowShareConcern(obstacle="cup", window_s=2.5, baseline_share=0.1, soft=False, min_expected_s=0.3)
    m.save(tmp_path / "w.json")
    back = WindowShareConcern.load(tmp_path / "w.json")
    assert back.get_params() == m.get_params()
    assert (back.obstacle, back.window_s, back.baseline_share, back.soft, back.min_expected_s) == ("cup", 2.5, 0.1, False, 0.3)


def test_learned_concern_scores_in_minus_one_to_one_and_weighs_classes():
    rng = np.random.default_rng(1)
    train = [_concern_trial(rng, 0.5) for _ in range(3)]
    assert LearnedConcern().class_weight == "balanced"
    m = LearnedConcern(window_s=2.0, soft=False).fit(train)
    fx, times, _ = _concern_trial(rng, 0.5)
    r, p = m.predict(fx, times), m.predict_proba(fx, times)
    assert r.min() >= -1.0 and r.max() <= 1.0 and r.min() < 0 < r.max()
    np.testing.assert_allclose(r, 2.0 * p - 1.0, atol=1e-12)
    # concern is rare in these trials: without balancing the classes the model predicts less of it
    plain = LearnedConcern(window_s=2.0, soft=False, class_weight=None).fit(train)
    assert plain.class_weight is None
    assert plain.predict_proba(fx, times).mean() < p.mean()


def test_a_learned_model_fitted_on_other_features_is_refused_by_name(tmp_path):
    import json

    rng = np.random.default_rng(3)
    m = LearnedConcern(window_s=2.0, soft=False).fit([_concern_trial(rng, 0.5) for _ in range(3)])
    path = tmp_path / "c.json"
    m.save(path)
    d = json.loads(path.read_text())
    assert _set_features(d, ["share", "count"])
    path.write_text(json.dumps(d))
    with pytest.raises(GazeassistError, match=": the model was fitted on other features$") as e:
        LearnedConcern.load(path)
    assert e.value.column == "features" and str(path) in str(e.value)


def _set_features(d, value) -> bool:
    """Replace every ``features`` entry of a saved model's JSON; whether there was one."""
    found = False
    if isinstance(d, dict):
        if "features" in d:
            d["features"] = value
            found = True
        for v in d.values():
            found = _set_features(v, value) or found
    return found


def test_distance_concern_is_one_in_contact_or_penetration():
    s = DistanceConcern(reference_m=0.1).stream()
    assert s.score(0.0, 0.0) == 1.0
    assert s.score(0.0, -0.05) == 1.0  # inside the obstacle: still the maximum
    assert s.score(0.0, 0.05) == pytest.approx(0.5)
    assert s.score(0.0, 1.0) == -1.0
    np.testing.assert_array_equal(DistanceConcern(reference_m=0.1).predict(np.array([-0.05, 0.0, 1.0])), [1.0, 1.0, -1.0])


def test_a_concern_score_needs_labeled_fixations():
    fx = Fixations(np.array([0.0]), np.array([0.5]), np.zeros(1), np.zeros(1))
    m = WindowShareConcern(window_s=2.0)
    with pytest.raises(GazeassistError, match="fixations need a 'label' column \\(labeled fixations\\) for a concern score$") as e:
        m.predict(fx, np.array([1.0, 5.0]))
    assert e.value.column == "label"


def test_the_trial_span_starts_at_the_first_time_or_fixation_not_at_zero():
    """Times and fixations 100 s into a recording: a 3 s window over 2 s of data is refused."""
    fx = Fixations(np.array([100.0]), np.array([100.5]), np.zeros(1), np.zeros(1), {"label": np.array(["obstacle"])})
    m = WindowShareConcern(window_s=3.0)
    with pytest.raises(GazeassistError, match="longer than the trial") as e:
        m.predict(fx, np.array([100.2, 101.0, 102.0]))
    assert e.value.column == "window_s"
    assert len(m.predict(fx, np.array([100.2, 102.0, 103.5]))) == 3


def test_an_open_fixation_ending_before_it_starts_is_no_open_fixation():
    m = WindowShareConcern(window_s=2.0, baseline_share=0.05)
    a, b = m.stream(), m.stream()
    a.push_fixation(0.0, 0.5, "fork_tip")
    b.push_fixation(0.0, 0.5, "fork_tip")
    a.set_open(1.5, 1.0, "obstacle")  # end before start: ignored
    assert a.open_fix is None
    assert a.score(2.0) == b.score(2.0)


def test_an_unreadable_concern_model_is_named(tmp_path):
    p = tmp_path / "missing.json"
    with pytest.raises(GazeassistError, match="cannot read concern model: ") as e:
        WindowShareConcern.load(p)
    assert str(p) in str(e.value)


def test_concern_defaults_and_checks():
    assert DistanceConcern().reference_m == 0.15
    assert DistanceConcern().predict(np.array([0.075]))[0] == pytest.approx(0.5)
    with pytest.raises(GazeassistError, match="reference_m must be positive, got 0$") as e:
        DistanceConcern(reference_m=0)
    assert e.value.column == "reference_m"
    assert LearnedConcern().window_s == 3.0


def test_a_nan_obstacle_probability_counts_as_no_look():
    """p_obstacle NaN (the labeler had no position) is zero evidence, like a 0."""
    nan = Fixations(np.array([0.0, 1.0]), np.array([0.8, 1.8]), np.zeros(2), np.zeros(2),
                    {"label": np.array(["obstacle", "obstacle"]), "p_obstacle": np.array([np.nan, 0.0])})
    zero = Fixations(nan.start_s, nan.end_s, nan.x_px, nan.y_px,
                     {"label": nan.extra["label"], "p_obstacle": np.array([0.0, 0.0])})
    m = WindowShareConcern(window_s=2.0)
    t = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(m.predict(nan, t), m.predict(zero, t))
