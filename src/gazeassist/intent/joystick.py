r"""Goal belief from joystick input: maximum-entropy IRL over goals (Javdani et al. 2015/2018, seed Sec. 5.2.2).

The user is noisy-rational in the cost-to-go of :mod:`gazeassist.intent.costs`: an input
*u* is likelier for goal *g* the less it costs, :math:`p(u \mid x, g) \propto
\exp(-\beta\,Q_g(x, u))`. After each control step the log belief moves by

.. math::

    \log b(g) \mathrel{-}= \beta \left(Q_g(x, u) - N_g(x)\right), \qquad
    N_g(x) = \begin{cases} Q_g(x, 0) & \text{seed (default)} \\ V_g(x) & \text{Javdani} \end{cases}

then is normalised (log-sum-exp). :math:`Q_g(x, u) = C_g(x, u) + V_g(x')` with
:math:`x' = x + D(u)\,T`. The seed's normalisation compares the input with standing
still, so a step without input (u = 0) leaves the belief exactly as it was; Javdani's
(ada_assistance_policy ``GoalPredictor``) compares it with the optimal input, and a
resting stick then pulls every goal's belief by the one-step cost :math:`C_g` (DESIGN.md
pitfall 5).

Clipping (as ``GoalPredictor.clip_prob``): when the top goal exceeds ``clip_max`` (0.99) it
is set to ``clip_max`` and the excess is shared equally among the other goals, in
probability space; the clipped belief is the state the next update starts from, so the
belief can always recover when the user changes their mind.

The apply time *T* is fixed (0.1 s, the original's), not the control period: the belief
moves as much per update at 100 Hz as at 10 Hz; ``rationality`` (β) rescales it. The
original's loop ran at 40 Hz (``AdaHandler.CONTROL_HZ``): to let the belief move as fast
per second as it did there, use β = 40 / control rate (0.4 at 100 Hz).
"""

from __future__ import annotations

import math

import numpy as np

from gazeassist.base.goals import GoalSet
from gazeassist.intent.costs import ACTION_APPLY_TIME_S, GoalCosts, PoseCost

NORMALISATIONS = ("seed", "javdani")


def _log_normalise(log_b: np.ndarray) -> np.ndarray:
    """log b - log sum exp(log b).

    The belief was normalised before this step's increment, so the sum is in range unless
    an increment is huge; only then is the max shift (two more array passes) needed.
    """
    z = float(np.exp(log_b).sum())
    if 1e-300 < z < 1e300:
        return log_b - math.log(z)
    m = float(log_b.max())
    return log_b - (m + math.log(float(np.exp(log_b - m).sum())))


def clip_top(log_b: np.ndarray, clip_max: float | None) -> np.ndarray:
    """Clip the top goal's probability at ``clip_max``; the excess goes evenly to the others.

    :math:`b_i \\leftarrow b_i + (b_{top} - c)/(n - 1)` for :math:`i \\ne top`,
    :math:`b_{top} \\leftarrow c`, done in log space (normalised input, normalised output).
    """
    n = len(log_b)
    if clip_max is None or n <= 1:
        return log_b
    top = int(log_b.argmax())
    log_c = math.log(clip_max)
    if log_b[top] <= log_c:
        return log_b
    share = (math.exp(log_b[top]) - clip_max) / (n - 1)
    # rounding can put log b above log c with nothing to share
    out = np.logaddexp(log_b, math.log(share)) if share > 0 else log_b.copy()
    out[top] = log_c
    return out


def _check_prior(prior, n: int) -> np.ndarray:
    if prior is None:
        return np.full(n, 1.0 / n)
    p = np.asarray(prior, dtype=np.float64).reshape(-1)
    if p.shape != (n,) or not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise ValueError(f"prior must be {n} positive numbers, got {prior!r}")
    return p / p.sum()


class JoystickGoalBelief:
    """Streaming (and batch) MaxEnt-IRL belief over goals from user twists.

    Parameters
    ----------
    goals: the candidate goals.
    cost: ``"huber"`` (Javdani) or ``"seed"`` (thesis Eq. 5.2), or a :class:`PoseCost`.
    normalisation: ``"seed"`` (against Q(x, 0), default) or ``"javdani"`` (against V(x)).
    rationality: β, scales every update (1 = the original).
    clip_max: cap of the top goal's probability (0.99, the original's); ``None`` = no cap.
    apply_time_s: T, how long an input is assumed held, s.
    prior: (n,) prior over goals (normalised here); uniform by default.
    pose_temperature: soft-min temperature over a goal's poses (:class:`GoalCosts`).
    """

    def __init__(self, goals: GoalSet, *, cost: str | PoseCost = "huber", normalisation: str = "seed",
                 rationality: float = 1.0, clip_max: float | None = 0.99, apply_time_s: float = ACTION_APPLY_TIME_S,
                 prior=None, pose_temperature: float = 1.0) -> None:
        if normalisation not in NORMALISATIONS:
            raise ValueError(f"normalisation must be one of {NORMALISATIONS}, got {normalisation!r}")
        if not rationality > 0:
            raise ValueError(f"rationality must be positive, got {rationality}")
        if clip_max is not None and len(goals) > 1 and not 1.0 / len(goals) < clip_max <= 1.0:
            raise ValueError(f"clip_max must be in (1/n_goals, 1], got {clip_max}")
        self.goals = goals
        self.costs = GoalCosts(goals, cost, apply_time_s=apply_time_s, pose_temperature=pose_temperature)
        self.normalisation = normalisation
        self.rationality = float(rationality)
        self.clip_max = clip_max
        self._javdani = normalisation == "javdani"
        self._prior = _check_prior(prior, len(goals))
        self.reset()

    def reset(self, prior=None) -> None:
        """Back to the prior (the one given here, else the constructor's)."""
        if prior is not None:
            self._prior = _check_prior(prior, len(self.goals))
        self._log_b = clip_top(np.log(self._prior), self.clip_max)
        self.last_t_s: float | None = None

    @property
    def belief(self) -> np.ndarray:
        """(n,) current belief over goals (a copy), in goal order."""
        return np.exp(self._log_b)

    @property
    def log_belief(self) -> np.ndarray:
        """(n,) current log belief (a copy)."""
        return self._log_b.copy()

    def increment(self, position_m, rotation_xyzw, user_twist) -> np.ndarray:
        """(n,) the log-belief change of one step before normalisation: :math:`-\\beta (Q_g(x,u) - N_g(x))`."""
        return -self.rationality * self.costs.q_difference(position_m, rotation_xyzw, user_twist,
                                                            reference="value" if self._javdani else "zero")

    def update(self, t_s: float, position_m, rotation_xyzw, user_twist) -> np.ndarray:
        """One control step; returns the new belief (n,).

        Parameters
        ----------
        t_s: time of the step, s (recorded as :attr:`last_t_s`; T, not the clock, sets the step size).
        position_m: (3,) fork-tip position, base frame, m.
        rotation_xyzw: (4,) tool orientation.
        user_twist: (6,) D(u), the user's twist, m/s and rad/s.
        """
        u = np.asarray(user_twist, dtype=np.float64)
        self.last_t_s = float(t_s)
        if not self._javdani and not u.any():
            return self.belief  # Q(x,0) - Q(x,0) = 0: nothing to learn from a resting stick
        self._log_b = clip_top(_log_normalise(self._log_b + self.increment(position_m, rotation_xyzw, u)), self.clip_max)
        return self.belief

    def run(self, timestamp_s, position_m, rotation_xyzw, user_twist) -> np.ndarray:
        """Batch form: (T, n) belief after each step, from the current state; same as T :meth:`update` calls.

        Parameters
        ----------
        timestamp_s: (T,). position_m: (T, 3). rotation_xyzw: (T, 4). user_twist: (T, 6).
        """
        t = np.asarray(timestamp_s, dtype=np.float64).reshape(-1)
        p = np.asarray(position_m, dtype=np.float64).reshape(-1, 3)
        q = np.asarray(rotation_xyzw, dtype=np.float64).reshape(-1, 4)
        u = np.asarray(user_twist, dtype=np.float64).reshape(-1, 6)
        if not len(t) == len(p) == len(q) == len(u):
            raise ValueError(f"run needs equal lengths, got {len(t)}, {len(p)}, {len(q)}, {len(u)}")
        out = np.empty((len(t), len(self.goals)))
        for i in range(len(t)):
            out[i] = self.update(t[i], p[i], q[i], u[i])
        return out
