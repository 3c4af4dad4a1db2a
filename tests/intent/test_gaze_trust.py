"""Calibrated trust in gaze: the fusion weight fitted on calibration trials."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_trust import TIE_NATS, TrustSample, fit_gaze_weight, fused_log_loss


def _sample(gaze_right: bool, *, n_steps: int = 200, seed: int = 0) -> TrustSample:
    """Three goals, the wanted one 0. The joystick belief rises slowly toward it; the gaze
    belief is confident early, on goal 0 (``gaze_right``) or on goal 1 (misleading)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_steps) * 0.05
    s = np.linspace(0.0, 1.0, n_steps)
    pj = np.column_stack([1 / 3 + 0.5 * s, 1 / 3 - 0.25 * s, 1 / 3 - 0.25 * s])
    pj = pj + rng.uniform(0, 0.01, pj.shape)
    pj /= pj.sum(axis=1, keepdims=True)
    k = 0 if gaze_right else 1
    pg = np.full((n_steps, 3), 0.1)
    pg[:, k] = 0.8
    pg[: n_steps // 10] = 1 / 3  # no fixation yet
    last = np.where(np.arange(n_steps) < n_steps // 10, np.nan, t)
    return TrustSample(t, pg, last, pj, np.zeros(n_steps, dtype=int))


def test_misleading_gaze_gets_weight_zero_and_informative_gaze_full_weight():
    w_bad, table_bad = fit_gaze_weight([_sample(False, seed=s) for s in range(3)])
    w_good, table_good = fit_gaze_weight([_sample(True, seed=s) for s in range(3)])
    assert w_bad == 0.0 and w_good == 1.0
    # the chosen weight is never worse than the joystick alone (weight 0) on the calibration data
    assert table_bad[w_bad] <= table_bad[0.0] and table_good[w_good] < table_good[0.0] - 0.1
    # and the weight-1 rule would have been much worse than the joystick with misleading gaze
    assert table_bad[1.0] > table_bad[0.0] + 0.3


def test_weight_zero_is_the_joystick_alone():
    s = _sample(False)
    joy = float(np.mean(-np.log(s.p_joystick[:, 0])))
    assert fused_log_loss(s, 0.0) == pytest.approx(joy, abs=1e-9)


def test_ties_keep_the_more_cautious_weight():
    # gaze equal to the prior everywhere: every weight scores the same -> 0
    s = _sample(True)
    flat = TrustSample(s.timestamp_s, np.full_like(s.p_gaze, 1 / 3), s.gaze_last_s, s.p_joystick, s.wanted)
    w, table = fit_gaze_weight([flat])
    assert w == 0.0 and max(table.values()) - min(table.values()) < TIE_NATS


def test_needs_data():
    with pytest.raises(GazeassistError, match="at least one trial"):
        fit_gaze_weight([])


def test_the_loss_reads_how_stale_the_gaze_is():
    """The same gaze belief counts less once its last fixation is old: with the fixations
    ending early (and gaze wrong), a stale gaze hurts less than a fresh one would."""
    from gazeassist.intent.fusion import FusedGoalBelief

    s = _sample(False)
    stale_last = np.where(np.isnan(s.gaze_last_s), np.nan, s.timestamp_s[20])  # no fixation after step 20
    stale = TrustSample(s.timestamp_s, s.p_gaze, stale_last, s.p_joystick, s.wanted)
    fb = FusedGoalBelief(3, weights=(1.0, 1.0))
    p = fb.run(stale.timestamp_s, stale.p_gaze, stale.gaze_last_s, stale.p_joystick)
    want = float(np.mean(-np.log(np.maximum(p[:, 0], 1e-12))))
    assert fused_log_loss(stale, 1.0) == pytest.approx(want, rel=1e-12)
    assert fused_log_loss(stale, 1.0) < fused_log_loss(s, 1.0) - 0.1


def test_needs_data_names_the_calibration():
    empty = TrustSample(np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3)), np.zeros(0, dtype=int))
    with pytest.raises(GazeassistError, match="calibrating trust in gaze needs at least one trial with control steps$") as e:
        fit_gaze_weight([empty])
    assert e.value.column == "calibration"
