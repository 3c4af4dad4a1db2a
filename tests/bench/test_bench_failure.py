"""Episodes from the stuck flag and matching events to them (the failure-cue benchmark's scoring)."""

from __future__ import annotations

import numpy as np

from gazeassist.bench.failure import episodes, match
from gazeassist.intent.failure_cues import FailureEvent


def test_episodes_merge_short_gaps():
    t = np.arange(0, 10, 0.01)
    flag = ((t > 1) & (t < 1.5)) | ((t > 1.8) & (t < 2.2)) | ((t > 5) & (t < 5.4))
    eps = episodes(t, flag, merge_gap_s=1.0)
    assert len(eps) == 2
    np.testing.assert_allclose(eps[0], (1.01, 2.19), atol=1e-9)


def test_match_counts_hits_misses_false_alarms_and_delays():
    eps = [(1.0, 2.0), (5.0, 5.5), (8.0, 8.2)]
    events = [FailureEvent(1.4, 1.6, 1.0), FailureEvent(1.8, 1.9, 1.0), FailureEvent(6.5, 7.0, 1.0), FailureEvent(4.0, 4.1, 1.0)]
    m = match(events, eps, late_s=1.5)
    assert m["n_episodes_hit"] == 2 and m["n_hit_events"] == 3 and m["false_alarms"] == 1
    np.testing.assert_allclose(m["delays_s"], [0.4, 1.5])


def test_wilson_interval():
    from gazeassist.bench.failure import wilson_interval

    lo, hi = wilson_interval(13, 32)
    assert lo < 13 / 32 < hi and 0.24 < lo < 0.27 and 0.57 < hi < 0.60
    assert wilson_interval(0, 0) is None
