"""Fusing the gaze and joystick goal beliefs (seed Sec. 5.3.2, with DESIGN.md pitfall 3 fixed).

With gaze f and joystick input u conditionally independent given the goal,

    p(g | f, u) = p(f | g) p(u | g) p(g) / Z = p(g | f) p(g | u) / p(g) / Z',

so the product of the two posteriors is *divided* by the prior (each posterior already
holds it once). The seed text multiplies by p(g), which agrees only under a uniform
prior. Optional exponents w₁, w₂ temper each source:

    p(g | f, u) ∝ p(g | f)^w₁ p(g | u)^w₂ / p(g)^(w₁ + w₂ − 1)

(w = (1, 1) is the exact rule; w₁ = 0 ignores gaze and returns p(g | u)).

:class:`FusedGoalBelief` is the streaming form: a belief exists at every control step.
When the gaze stream goes stale (tracker lost: no fixation for longer than
``stale_after_s``) its term decays geometrically toward the prior,

    log p̃(g | f) = λ log p(g | f) + (1 − λ) log p(g),   λ = exp(−(t − t_last − stale_after_s) / decay_tau_s),

so the fused belief slides to the joystick's own belief with time constant
``decay_tau_s`` instead of freezing on what gaze said before the loss. A fresh fixation
restores the gaze term (the gaze model's belief is the evidence of all fixations so far).
"""

from __future__ import annotations

import math

import numpy as np

from gazeassist.base.errors import GazeassistError

#: Probabilities are floored here before the logarithm (a zero stays "practically impossible").
_FLOOR = 1e-300


def _check_prob(p, name: str, n: int | None = None) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.ndim not in (1, 2) or (n is not None and a.shape[-1] != n):
        raise GazeassistError(f"{name} must be (n_goals,) or (T, n_goals), got shape {a.shape}", column=name)
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise GazeassistError(f"{name} must hold finite probabilities >= 0", column=name)
    return a


def fuse(p_gaze, p_joystick, prior=None, *, weights=(1.0, 1.0)) -> np.ndarray:
    """Fused goal belief ∝ p_gaze^w₁ p_joystick^w₂ / prior^(w₁ + w₂ − 1).

    Parameters
    ----------
    p_gaze, p_joystick: (n_goals,) or (T, n_goals) posteriors of each source.
    prior: (n_goals,) the prior both posteriors started from; uniform when ``None``.
    weights: (w₁, w₂) >= 0, exponents of the gaze and joystick terms.

    Returns
    -------
    The normalised fused belief, shaped like the broadcast of the inputs.
    """
    pg = _check_prob(p_gaze, "p_gaze")
    pu = _check_prob(p_joystick, "p_joystick", pg.shape[-1])
    n = pg.shape[-1]
    p0 = np.full(n, 1.0 / n) if prior is None else _check_prob(prior, "prior", n).reshape(-1)
    if p0.shape != (n,) or np.any(p0 <= 0):
        raise GazeassistError("prior must be (n_goals,) positive probabilities", column="prior")
    w1, w2 = (float(w) for w in weights)
    if not (w1 >= 0 and w2 >= 0):
        raise GazeassistError(f"weights must be >= 0, got {weights}", column="weights")
    p0 = p0 / p0.sum()
    log_f = (w1 * np.log(np.maximum(pg, _FLOOR)) + w2 * np.log(np.maximum(pu, _FLOOR))
             - (w1 + w2 - 1.0) * np.log(p0))
    log_f = log_f - log_f.max(axis=-1, keepdims=True)
    e = np.exp(log_f)
    return e / e.sum(axis=-1, keepdims=True)


def stale_weight(t_s, last_evidence_s, *, stale_after_s: float, decay_tau_s: float) -> np.ndarray:
    """λ in [0, 1]: 1 while gaze is fresh, then exp(−(t − t_last − stale_after_s) / τ).

    ``last_evidence_s`` NaN (no fixation yet) gives 1: the gaze belief is the prior then
    anyway, so nothing needs to decay.
    """
    t = np.asarray(t_s, dtype=float)
    last = np.asarray(last_evidence_s, dtype=float)
    late = t - last - float(stale_after_s)
    lam = np.where(late > 0, np.exp(-np.where(late > 0, late, 0.0) / float(decay_tau_s)), 1.0)
    return np.where(np.isfinite(last), lam, 1.0)


class FusedGoalBelief:
    """Streaming fusion of a gaze and a joystick goal belief, one belief per control step.

    Parameters
    ----------
    n_goals: number of goals (the columns of both beliefs).
    prior: (n_goals,) prior over goals (uniform when ``None``); both sources must have
        started from it.
    weights: (w₁, w₂) exponents of the gaze and joystick terms.
    stale_after_s: gaze counts as stale after this long without a fixation, seconds. The
        default 1.5 s is longer than the longest fixation plus a saccade (1.2 s + ~0.1 s),
        so a normal dwell never triggers it.
    decay_tau_s: time constant of the decay of a stale gaze term to the prior, seconds.

    Use :meth:`push_gaze` whenever the gaze model's belief changes (a fixation closed),
    :meth:`update` every control step with the joystick belief.
    """

    def __init__(self, n_goals: int, *, prior=None, weights=(1.0, 1.0), stale_after_s: float = 1.5,
                 decay_tau_s: float = 2.0) -> None:
        if int(n_goals) < 1:
            raise GazeassistError("need at least one goal", column="n_goals")
        if not float(stale_after_s) >= 0 or not float(decay_tau_s) > 0:
            raise GazeassistError("need stale_after_s >= 0 and decay_tau_s > 0", column="stale_after_s")
        self.n_goals = int(n_goals)
        self.prior = np.full(self.n_goals, 1.0 / self.n_goals) if prior is None else \
            _check_prob(prior, "prior", self.n_goals).reshape(-1) / float(np.sum(prior))
        self.weights = (float(weights[0]), float(weights[1]))
        self.stale_after_s = float(stale_after_s)
        self.decay_tau_s = float(decay_tau_s)
        self.reset()

    def reset(self) -> None:
        """Start of a trial: no gaze evidence, the belief is the prior."""
        self._p_gaze = self.prior.copy()
        self._last_gaze_s = np.nan
        self._log_prior = np.log(self.prior)
        self._log_gaze = self._log_prior.copy()
        self.belief = self.prior.copy()

    def push_gaze(self, t_s: float, p_gaze) -> None:
        """The gaze belief after a fixation that ended at ``t_s`` (seconds)."""
        self._p_gaze = _check_prob(p_gaze, "p_gaze", self.n_goals).reshape(-1).copy()
        self._log_gaze = np.log(np.maximum(self._p_gaze, _FLOOR))
        self._last_gaze_s = float(t_s)

    def _lambda(self, t_s: float) -> float:
        """:func:`stale_weight` for one time, in plain floats (the control loop's hot path)."""
        return _stale_lambda(float(t_s), self._last_gaze_s, self.stale_after_s, self.decay_tau_s)

    def gaze_term(self, t_s: float) -> np.ndarray:
        """The (possibly decayed) gaze belief in force at ``t_s``."""
        return _decayed(self._p_gaze[None], self.prior, np.array([self._lambda(t_s)]))[0]

    def update(self, t_s: float, p_joystick) -> np.ndarray:
        """(n_goals,) fused belief at control step ``t_s`` given the joystick's belief.

        Equals :func:`fuse` of :meth:`gaze_term` (to rounding; tested) and :meth:`run` exactly:
        both go through :func:`_fuse_logs`. The input check is two reductions, the full
        check runs only to word the error.
        """
        pu = np.asarray(p_joystick, dtype=float)
        if pu.shape != (self.n_goals,) or not (pu.min() >= 0 and math.isfinite(pu.sum())):
            _check_prob(pu, "p_joystick", self.n_goals)
            raise GazeassistError(f"p_joystick must be ({self.n_goals},), got shape {pu.shape}", column="p_joystick")
        self.belief = _fuse_logs(self._log_gaze, pu, self._log_prior, self._lambda(t_s), self.weights)
        return self.belief.copy()

    def run(self, timestamp_s, p_gaze, gaze_last_s, p_joystick) -> np.ndarray:
        """Batch form: (T, n_goals) fused beliefs, identical to :meth:`update` step by step.

        Parameters
        ----------
        timestamp_s: (T,) control-step times, seconds.
        p_gaze: (T, n_goals) gaze belief in force at each step.
        gaze_last_s: (T,) end of the latest fixation by each step, seconds (NaN: none yet).
        p_joystick: (T, n_goals) joystick belief at each step.
        """
        t = np.asarray(timestamp_s, dtype=float)
        pg = _check_prob(p_gaze, "p_gaze", self.n_goals).reshape(len(t), -1)
        pu = _check_prob(p_joystick, "p_joystick", self.n_goals).reshape(len(t), -1)
        last = np.broadcast_to(np.asarray(gaze_last_s, dtype=float), t.shape)
        # the same scalar λ as the stream (math.exp, not numpy's vectorised exp, whose last
        # bit can differ), then the same row arithmetic broadcast over the rows
        lam = np.array([_stale_lambda(ti, li, self.stale_after_s, self.decay_tau_s) for ti, li in zip(t.tolist(), last.tolist())])
        return _fuse_logs(np.log(np.maximum(pg, _FLOOR)), pu, self._log_prior, lam[:, None], self.weights)


def _stale_lambda(t_s: float, last_s: float, stale_after_s: float, decay_tau_s: float) -> float:
    """λ of :func:`stale_weight` for one time (NaN ``last_s``: no fixation yet, λ = 1)."""
    late = t_s - last_s - stale_after_s
    return math.exp(-late / decay_tau_s) if late > 0 else 1.0  # NaN compares False -> 1


def _fuse_logs(log_gaze: np.ndarray, p_joystick: np.ndarray, log_prior: np.ndarray, lam, weights) -> np.ndarray:
    """Fused belief from log gaze belief(s), joystick belief(s) and λ, row-wise (last axis).

    The stale gaze term is λ log p_g + (1 − λ) log p(g) (its normalisation is a constant per
    row, which the final normalisation removes); λ = 1 leaves it exactly as it is.
    """
    w1, w2 = weights
    log_g = lam * log_gaze + (1.0 - lam) * log_prior
    log_f = w1 * log_g + w2 * np.log(np.maximum(p_joystick, _FLOOR)) - (w1 + w2 - 1.0) * log_prior
    e = np.exp(log_f - log_f.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


def _decayed(p_gaze: np.ndarray, prior: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """(T, n) geometric interpolation p_gaze^λ prior^(1−λ), normalised, row by row."""
    log_p = lam[:, None] * np.log(np.maximum(p_gaze, _FLOOR)) + (1.0 - lam[:, None]) * np.log(prior)[None]
    log_p = log_p - log_p.max(axis=1, keepdims=True)
    e = np.exp(log_p)
    return e / e.sum(axis=1, keepdims=True)
