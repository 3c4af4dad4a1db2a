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
