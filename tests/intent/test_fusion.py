"""Fusion of gaze and joystick beliefs: Bayes with a non-uniform prior, weights, stale-gaze decay,
streaming == batch."""

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.fusion import FusedGoalBelief, fuse, stale_weight


def joint_tables(seed=0, n_goals=3, n_f=4, n_u=5):
    """p(g), p(f | g), p(u | g): a joint where f and u are independent given g."""
    rng = np.random.default_rng(seed)
    prior = np.array([0.6, 0.3, 0.1])[:n_goals]
    pf = rng.dirichlet(np.ones(n_f), size=n_goals)  # (g, f)
    pu = rng.dirichlet(np.ones(n_u), size=n_goals)  # (g, u)
    return prior, pf, pu


def test_fusion_with_a_non_uniform_prior_is_bayes_on_the_joint():
    prior, pf, pu = joint_tables()
    joint = prior[:, None, None] * pf[:, :, None] * pu[:, None, :]  # (g, f, u)
    for f in range(pf.shape[1]):
        for u in range(pu.shape[1]):
            truth = joint[:, f, u] / joint[:, f, u].sum()
            p_g_f = joint[:, f, :].sum(axis=1) / joint[:, f, :].sum()
            p_g_u = joint[:, :, u].sum(axis=1) / joint[:, :, u].sum()
            np.testing.assert_allclose(fuse(p_g_f, p_g_u, prior), truth, rtol=1e-12)
    # the seed's rule (multiply by the prior) is not Bayes here: the test can tell them apart
    p_g_f = joint[:, 0, :].sum(axis=1) / joint[:, 0, :].sum()
    p_g_u = joint[:, :, 0].sum(axis=1) / joint[:, :, 0].sum()
    seed_rule = p_g_f * p_g_u * prior
    assert not np.allclose(seed_rule / seed_rule.sum(), fuse(p_g_f, p_g_u, prior), atol=1e-3)


def test_weights_temper_each_source():
    pg, pu, prior = np.array([0.7, 0.2, 0.1]), np.array([0.2, 0.5, 0.3]), np.array([0.5, 0.25, 0.25])
    np.testing.assert_allclose(fuse(pg, pu, prior, weights=(0.0, 1.0)), pu)
    np.testing.assert_allclose(fuse(pg, pu, prior, weights=(1.0, 0.0)), pg)
    w = (0.5, 2.0)
    expected = pg**0.5 * pu**2.0 / prior**1.5
    np.testing.assert_allclose(fuse(pg, pu, prior, weights=w), expected / expected.sum())


def test_fuse_works_row_wise_and_rejects_bad_input():
    pg = np.array([[0.5, 0.5], [0.9, 0.1]])
    pu = np.array([[0.5, 0.5], [0.5, 0.5]])
    np.testing.assert_allclose(fuse(pg, pu), pg)
    with pytest.raises(GazeassistError, match="p_joystick"):
        fuse(pg, np.ones((2, 3)) / 3)
    with pytest.raises(GazeassistError, match="weights"):
        fuse(pg, pu, weights=(-1.0, 1.0))
    with pytest.raises(GazeassistError, match="p_gaze"):
        fuse(np.array([np.nan, 1.0]), pu[0])


def test_stale_gaze_decays_to_the_prior_with_the_time_constant():
    prior = np.array([0.5, 0.3, 0.2])
    fb = FusedGoalBelief(3, prior=prior, stale_after_s=1.5, decay_tau_s=2.0)
    pg = np.array([0.9, 0.05, 0.05])
    pu = np.array([0.3, 0.4, 0.3])
    fb.push_gaze(10.0, pg)
    fresh = fb.update(11.5, pu)  # exactly stale_after_s later: still the full gaze term
    np.testing.assert_allclose(fresh, fuse(pg, pu, prior))
    # one time constant into the decay: gaze term = pg^(1/e) prior^(1 - 1/e), normalised
    lam = np.exp(-1.0)
    g = pg**lam * prior ** (1 - lam)
    g /= g.sum()
    np.testing.assert_allclose(fb.gaze_term(13.5), g)
    np.testing.assert_allclose(fb.update(13.5, pu), fuse(g, pu, prior))
    # long after: gaze says nothing, the fused belief is the joystick's
    np.testing.assert_allclose(fb.update(60.0, pu), pu, atol=1e-9)
    # and the top-goal probability falls steadily rather than freezing
    p0 = [fb.update(t, pu)[0] for t in (11.5, 12.5, 13.5, 15.5, 20.0)]
    assert all(a > b for a, b in zip(p0, p0[1:]))
    # a new fixation restores the gaze term
    fb.push_gaze(61.0, pg)
    np.testing.assert_allclose(fb.update(61.2, pu), fuse(pg, pu, prior))


def test_before_any_gaze_the_fused_belief_is_the_joystick_belief():
    prior = np.array([0.2, 0.8])
    fb = FusedGoalBelief(2, prior=prior)
    np.testing.assert_allclose(fb.belief, prior)
    np.testing.assert_allclose(fb.update(0.5, [0.4, 0.6]), [0.4, 0.6])


def test_stale_weight_is_one_without_evidence_and_while_fresh():
    np.testing.assert_allclose(stale_weight([0.0, 1.0, 3.0], [np.nan, 0.5, 0.0], stale_after_s=1.0, decay_tau_s=1.0),
                               [1.0, 1.0, np.exp(-2.0)])


def test_streaming_equals_batch():
    rng = np.random.default_rng(4)
    T, n = 400, 3
    t = np.arange(T) * 0.01 * 3  # 12 s at ~33 Hz
    pu = rng.dirichlet(np.ones(n), size=T)
    # gaze updates at irregular fixation ends, with a 4 s tracker loss in the middle
    ends = np.sort(np.concatenate([rng.uniform(0, 4, 8), rng.uniform(8, 12, 6)]))
    pg_at_end = rng.dirichlet(np.ones(n), size=len(ends))
    prior = np.array([0.5, 0.3, 0.2])
    fb = FusedGoalBelief(n, prior=prior, weights=(0.8, 1.2), stale_after_s=1.0, decay_tau_s=1.5)
    stream, j = [], 0
    for i in range(T):
        while j < len(ends) and ends[j] <= t[i]:
            fb.push_gaze(ends[j], pg_at_end[j])
            j += 1
        stream.append(fb.update(t[i], pu[i]))
    k = np.searchsorted(ends, t, side="right") - 1
    pg = np.where((k >= 0)[:, None], pg_at_end[np.maximum(k, 0)], prior)
    last = np.where(k >= 0, ends[np.maximum(k, 0)], np.nan)
    batch = FusedGoalBelief(n, prior=prior, weights=(0.8, 1.2), stale_after_s=1.0, decay_tau_s=1.5).run(t, pg, last, pu)
    np.testing.assert_array_equal(np.array(stream), batch)


# ---------------------------------------------------------------- written from the mutation run
# (mutation-report/README.md): every input check by name, an almost-certain prior (the
# normalisation in log space), the defaults, the decay's boundaries.

def _err(fn, *a, **kw):
    with pytest.raises(GazeassistError) as e:
        fn(*a, **kw)
    return e.value


SHAPE = "must be (n_goals,) or (T, n_goals), got shape"
FINITE = "must hold finite probabilities >= 0"


def test_fuse_names_each_bad_input():
    pg, pu = np.array([0.5, 0.5]), np.array([0.3, 0.7])
    e = _err(fuse, np.ones((1, 1, 2)), pu)
    assert (e.column, e.reason) == ("p_gaze", f"p_gaze {SHAPE} (1, 1, 2)")
    e = _err(fuse, pg, np.ones(3) / 3)
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {SHAPE} (3,)")
    e = _err(fuse, [-0.1, 1.1], pu)
    assert (e.column, e.reason) == ("p_gaze", f"p_gaze {FINITE}")
    e = _err(fuse, pg, [np.inf, 0.0])
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {FINITE}")
    e = _err(fuse, pg, pu, [0.2, 0.3, 0.5])
    assert (e.column, e.reason) == ("prior", f"prior {SHAPE} (3,)")
    for bad in ([0.0, 1.0], [[0.5, 0.5], [0.5, 0.5]]):  # a zero, or not one row
        e = _err(fuse, pg, pu, bad)
        assert (e.column, e.reason) == ("prior", "prior must be (n_goals,) positive probabilities")
    e = _err(fuse, pg, pu, weights=(1.0, -0.5))
    assert (e.column, e.reason) == ("weights", "weights must be >= 0, got (1.0, -0.5)")


def test_zero_probabilities_are_allowed_and_stay_impossible():
    out = fuse([0.0, 0.4, 0.6], [0.5, 0.0, 0.5])
    np.testing.assert_allclose(out, [0.0, 0.0, 1.0], atol=1e-250)


def test_an_unnormalised_prior_is_normalised_first():
    pg, pu = np.array([0.7, 0.2, 0.1]), np.array([0.2, 0.5, 0.3])
    np.testing.assert_allclose(fuse(pg, pu, [2.0, 1.0, 1.0]), fuse(pg, pu, [0.5, 0.25, 0.25]), rtol=1e-12)
    np.testing.assert_allclose(fuse(pg, pu, [2.0, 1.0, 1.0], weights=(2.0, 1.0)),
                               fuse(pg, pu, [0.5, 0.25, 0.25], weights=(2.0, 1.0)), rtol=1e-12)
    fb = FusedGoalBelief(3, prior=[2.0, 1.0, 1.0])
    np.testing.assert_allclose(fb.prior, [0.5, 0.25, 0.25])
    np.testing.assert_allclose(fb.belief, [0.5, 0.25, 0.25])


def test_an_almost_certain_prior_the_sources_did_not_move_is_strong_evidence():
    """Both posteriors at 1/2 from a prior of 1e-200 on goal 0: the likelihood ratio is 1e200
    for goal 0 each, so the fused belief is goal 0 (Bayes: pg pu / prior). The log-space
    normalisation must keep this finite (the numbers are e^±460)."""
    prior = np.array([1e-200, 1.0])
    half = np.array([0.5, 0.5])
    np.testing.assert_allclose(fuse(half, half, prior), [1.0, 1e-200], rtol=1e-9)
    fb = FusedGoalBelief(2, prior=prior)
    fb.push_gaze(0.0, half)
    np.testing.assert_allclose(fb.update(0.1, half), [1.0, 1e-200], rtol=1e-9)
    np.testing.assert_allclose(fb.run([0.1], half[None], [0.0], half[None]), [[1.0, 1e-200]], rtol=1e-9)


def test_fuse_normalises_each_row_on_its_own():
    prior = np.array([1e-200, 1.0])
    pg = np.array([[0.5, 0.5], [0.0, 1.0]])
    pu = np.array([[0.5, 0.5], [1.0, 0.0]])
    rows = fuse(pg, pu, prior, weights=(2.0, 2.0))
    assert np.isfinite(rows).all()
    for i in range(2):
        np.testing.assert_allclose(rows[i], fuse(pg[i], pu[i], prior, weights=(2.0, 2.0)), rtol=1e-12)
    np.testing.assert_allclose(rows[1], [1.0, 0.0], atol=1e-12)  # 1e-600 / 1e-600 against 1e-600


def test_stale_weight_boundaries_and_time_constant():
    lam = stale_weight([1.4, 1.5, 2.0, 3.5], 0.0, stale_after_s=1.5, decay_tau_s=2.0)
    np.testing.assert_allclose(lam, [1.0, 1.0, np.exp(-0.25), np.exp(-1.0)], rtol=1e-12)


def test_belief_defaults_uniform_prior_and_decay_after_1_5_s_with_tau_2_s():
    fb = FusedGoalBelief(3)
    np.testing.assert_allclose(fb.prior, [1 / 3] * 3)
    np.testing.assert_allclose(fb.gaze_term(5.0), [1 / 3] * 3)  # no fixation yet: the prior
    pg = np.array([0.9, 0.05, 0.05])
    fb.push_gaze(10.0, pg)
    np.testing.assert_allclose(fb.gaze_term(11.5), pg)
    g = pg ** np.exp(-1.0)
    np.testing.assert_allclose(fb.gaze_term(13.5), g / g.sum())
    np.testing.assert_allclose(fb.update(13.5, [0.2, 0.3, 0.5]), fuse(g / g.sum(), [0.2, 0.3, 0.5]))


def test_belief_weights_are_gaze_then_joystick():
    pg, pu, prior = np.array([0.7, 0.2, 0.1]), np.array([0.2, 0.5, 0.3]), np.array([0.5, 0.25, 0.25])
    fb = FusedGoalBelief(3, prior=prior, weights=(0.5, 2.0))
    fb.push_gaze(0.0, pg)
    np.testing.assert_allclose(fb.update(0.1, pu), fuse(pg, pu, prior, weights=(0.5, 2.0)), rtol=1e-12)


def test_belief_parameters_are_checked_by_name():
    one = FusedGoalBelief(1)  # a single goal is allowed: it is certain
    np.testing.assert_allclose(one.update(0.0, [1.0]), [1.0])
    e = _err(FusedGoalBelief, 0)
    assert (e.column, e.reason) == ("n_goals", "need at least one goal")
    for kw in (dict(stale_after_s=-0.1), dict(decay_tau_s=0.0), dict(stale_after_s=-1.0, decay_tau_s=1.0)):
        e = _err(FusedGoalBelief, 2, **kw)
        assert (e.column, e.reason) == ("stale_after_s", "need stale_after_s >= 0 and decay_tau_s > 0")
    FusedGoalBelief(2, stale_after_s=0.0, decay_tau_s=0.5)  # the boundaries themselves are fine
    FusedGoalBelief(2, stale_after_s=0.5, decay_tau_s=0.5)
    e = _err(FusedGoalBelief, 3, prior=[0.5, 0.5])
    assert (e.column, e.reason) == ("prior", f"prior {SHAPE} (2,)")


def test_belief_inputs_are_checked_by_name():
    fb = FusedGoalBelief(3)
    e = _err(fb.push_gaze, 0.0, [0.5, 0.5])
    assert (e.column, e.reason) == ("p_gaze", f"p_gaze {SHAPE} (2,)")
    e = _err(fb.update, 0.0, [0.5, 0.5])
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {SHAPE} (2,)")
    e = _err(fb.update, 0.0, [0.5, 0.6, -0.1])  # negative, finite sum
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {FINITE}")
    e = _err(fb.update, 0.0, [0.5, np.nan, 0.5])
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {FINITE}")
    e = _err(fb.update, 0.0, np.full((2, 3), 1 / 3))  # valid numbers, but not one step's
    assert (e.column, e.reason) == ("p_joystick", "p_joystick must be (3,), got shape (2, 3)")
    np.testing.assert_allclose(fb.update(0.0, [0.0, 0.5, 0.5]), [0.0, 0.5, 0.5], atol=1e-250)  # a zero is fine
    t, ok = np.array([0.0, 0.1]), np.full((2, 3), 1 / 3)
    e = _err(fb.run, t, np.full((2, 2), 0.5), [0.0, 0.0], ok)
    assert (e.column, e.reason) == ("p_gaze", f"p_gaze {SHAPE} (2, 2)")
    e = _err(fb.run, t, ok, [0.0, 0.0], np.full((2, 2), 0.5))
    assert (e.column, e.reason) == ("p_joystick", f"p_joystick {SHAPE} (2, 2)")


def test_a_single_row_prior_or_gaze_belief_is_read_as_a_vector():
    fb = FusedGoalBelief(2, prior=[[0.2, 0.8]])
    np.testing.assert_allclose(fb.prior, [0.2, 0.8])
    fb.push_gaze(0.0, [[0.6, 0.4]])
    np.testing.assert_allclose(fb.gaze_term(0.1), [0.6, 0.4])
    np.testing.assert_allclose(fuse([0.6, 0.4], [0.5, 0.5], [[0.2, 0.8]]), fuse([0.6, 0.4], [0.5, 0.5], [0.2, 0.8]))


def _joystick_stream(likelihoods, prior):
    """Joystick posteriors from per-step likelihoods (T, n): a Bayesian filter without forgetting."""
    p, out = np.asarray(prior, float), []
    for lk in likelihoods:
        p = p * lk
        p = p / p.sum()
        out.append(p)
    return np.array(out)


def test_joystick_check_weight_is_the_posterior_of_the_two_models_by_brute_force():
    """π_T = π₀ Π s₁ / (π₀ Π s₁ + (1 − π₀) Π s₀): each model's predictive probability of every
    joystick step, from the joystick's likelihoods themselves (no clamp reached here)."""
    rng = np.random.default_rng(3)
    n, T, pi0 = 3, 25, 0.4
    prior = np.full(n, 1 / n)
    lk = rng.uniform(0.5, 1.5, size=(T, n))
    pj = _joystick_stream(lk, prior)
    pg = np.tile([0.2, 0.5, 0.3], (T, 1))
    fb = FusedGoalBelief(n, joystick_check=pi0)
    plain = FusedGoalBelief(n)
    log1 = log0 = 0.0
    prev_f, prev_u = prior, prior
    for t in range(T):
        fb.push_gaze(0.1 * t, pg[t])
        plain.push_gaze(0.1 * t, pg[t])
        out = fb.update(0.1 * t, pj[t])
        pf = plain.update(0.1 * t, pj[t])
        log1 += np.log(prev_f @ lk[t])  # M1's predictive probability of step t's input (up to a shared constant)
        log0 += np.log(prev_u @ lk[t])
        prev_f, prev_u = pf, pj[t]
        pi = pi0 * np.exp(log1) / (pi0 * np.exp(log1) + (1 - pi0) * np.exp(log0))
        assert fb.gaze_trust == pytest.approx(pi, rel=1e-9)
        np.testing.assert_allclose(out, pi * pf + (1 - pi) * pj[t], rtol=1e-9)


def test_joystick_check_drops_gaze_that_points_away_and_keeps_gaze_that_anticipates():
    n, T = 3, 120
    prior = np.full(n, 1 / n)
    lk = np.tile([1.06, 0.97, 0.97], (T, 1))  # the user steers, slowly, toward goal 0
    pj = _joystick_stream(lk, prior)
    t = 0.05 * np.arange(T)
    last = t.copy()
    for pg_row, should_rise in (([0.05, 0.9, 0.05], False), ([0.9, 0.05, 0.05], True)):
        pg = np.tile(pg_row, (T, 1))
        fb = FusedGoalBelief(n, joystick_check=0.5)
        p = fb.run(t, pg, last, pj)
        plain = FusedGoalBelief(n).run(t, pg, last, pj)
        trust_end = FusedGoalBelief(n, joystick_check=0.5)
        for k in range(T):
            trust_end.push_gaze(t[k], pg[k])
            trust_end.update(t[k], pj[k])
        np.testing.assert_array_equal(p[-1], trust_end.belief)  # batch == stream, exactly
        if should_rise:
            assert trust_end.gaze_trust > 0.65  # from 0.5 (it rises while the joystick is still unsure)
            assert p[-1, 0] > pj[-1, 0]  # anticipating gaze still helps
        else:
            assert trust_end.gaze_trust < 0.2  # (once both models agree on goal 0 the weight stops moving)
            # the harm bound: −log p_out ≤ −log p_u − log(1 − π₀) at every step, and over the trial
            # the check's harm against the joystick alone is under a third of the product rule's
            assert np.all(-np.log(p[:, 0]) <= -np.log(pj[:, 0]) - np.log(0.5) + 1e-12)
            harm = np.mean(np.log(pj[:, 0]) - np.log(p[:, 0]))
            harm_plain = np.mean(np.log(pj[:, 0]) - np.log(plain[:, 0]))
            assert 0 < harm < harm_plain / 3


def test_joystick_check_resets_per_trial_and_refuses_a_weight_outside_the_open_interval():
    fb = FusedGoalBelief(3, joystick_check=0.3)
    fb.push_gaze(0.0, [0.8, 0.1, 0.1])
    fb.update(0.0, [0.2, 0.4, 0.4])
    fb.update(0.1, [0.1, 0.45, 0.45])
    assert fb.gaze_trust != 0.3
    fb.reset()
    assert fb.gaze_trust == 0.3
    assert FusedGoalBelief(3).gaze_trust == 1.0
    for bad in (0.0, 1.0, -0.2, 1.5):
        with pytest.raises(GazeassistError, match="joystick_check"):
            FusedGoalBelief(3, joystick_check=bad)
