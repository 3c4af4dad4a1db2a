"""The joystick check's prior chosen offline: harm grows with the prior when gaze misleads, and gain when it helps."""

import numpy as np

from gazeassist.intent.gaze_trust import TrustSample
from gazeassist.study.trust_design import harm_by_prior


def _sample(gaze_goal: int, T: int = 60) -> TrustSample:
    t = 0.05 * np.arange(T)
    pj = np.empty((T, 3))
    p = np.full(3, 1 / 3)
    for k in range(T):  # the user steers slowly toward goal 0
        p = p * np.array([1.05, 0.98, 0.97])
        pj[k] = p / p.sum()
    pg = np.full((T, 3), 0.05)
    pg[:, gaze_goal] = 0.9
    return TrustSample(t, pg, t.copy(), pj, np.zeros(T, dtype=int))


def test_harm_grows_with_the_prior_under_misleading_gaze_and_gain_under_helpful_gaze():
    samples = {0.0: [(u, k, _sample(1)) for u in range(2) for k in range(3)],
               0.5: [(u, k, _sample(0 if k < 2 else 1)) for u in range(2) for k in range(3)],
               1.0: [(u, k, _sample(0)) for u in range(2) for k in range(3)]}
    h = harm_by_prior(samples, priors=(0.1, 0.3, 0.5))
    # misleading gaze throughout: the calibrated weight is 0 on the first two trials, so nothing is lost
    assert all(abs(v) < 1e-12 for v in h[0.0].values())
    # calibrated on helpful gaze, tested on misleading gaze: the harm grows with the prior
    assert 0 < h[0.5][0.1] < h[0.5][0.3] < h[0.5][0.5]
    # helpful gaze: the weight stays, the gain grows with the prior and is a gain
    assert h[1.0][0.5] < h[1.0][0.3] < h[1.0][0.1] < 0
