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

**The joystick check** (``joystick_check``, off by default). Conditional independence
trusts the gaze model as much as it trusted itself in training; when the person looks at
the goal less than the training users did, the product is confidently wrong (issue 19's
mismatch control). With the check the output is a Bayesian model average of two
explanations of what the joystick does next, the fused belief (gaze is informative, M₁)
and the joystick belief alone (M₀):

    p_out(g) = π p_fused(g) + (1 − π) p_u(g),

where π starts at ``joystick_check`` and is updated each control step by how well each
model *predicted the joystick's new evidence*, no goal label needed. The joystick
posterior's step ratio L_t(g) = p_u,t(g) / p_u,t−1(g) is that step's likelihood of the
input up to a constant, so

    π ← π s₁ / (π s₁ + (1 − π) s₀),   s₁ = Σ_g p_fused,t−1(g) L_t(g),   s₀ = Σ_g p_u,t−1(g) L_t(g).

Gaze that keeps pointing away from where the user then steers loses its weight; gaze that
anticipates the stick gains it. The mixture bounds the harm: −log p_out ≤ −log p_u − log(1 − π).
"""

from __future__ import annotations

import math

import numpy as np

from gazeassist.base.errors import GazeassistError

#: Probabilities are floored here before the logarithm (a zero stays "practically impossible").
_FLOOR = 1e-300
#: The joystick check keeps its weight π inside [_PI_MIN, 1 − _PI_MIN], so neither model is
#: ever ruled out for good (a user whose gaze turns informative later can win it back).
_PI_MIN = 1e-4
#: Step likelihood ratios of the joystick belief are floored here (a goal the joystick
#: belief had ruled out and revives gives a large but finite ratio).
_RATIO_FLOOR = 1e-12


class JoystickCheck:
    """The weight π of the gaze-informed model against the joystick alone (module docstring).

    Parameters
    ----------
    prior_weight: π at the start of a trial, in (0, 1): the prior probability that gaze is
        informative for this user.
    prior: (n_goals,) the goal prior both beliefs start from.
    """

    def __init__(self, prior_weight: float, prior: np.ndarray) -> None:
        if not 0.0 < float(prior_weight) < 1.0:
            raise GazeassistError(f"joystick_check must be in (0, 1), got {prior_weight}", column="joystick_check")
        self.prior_weight = float(prior_weight)
        self.prior = np.asarray(prior, dtype=float)
        self.reset()

    def reset(self) -> None:
        """Start of a trial: π = the prior weight, both models at the goal prior."""
        self.weight = self.prior_weight
        self._prev_fused = self.prior.copy()
        self._prev_joystick = self.prior.copy()

    def step(self, p_fused: np.ndarray, p_joystick: np.ndarray) -> np.ndarray:
        """Update π with this step's joystick evidence and return the mixture belief."""
        ratio = np.maximum(p_joystick, _RATIO_FLOOR) / np.maximum(self._prev_joystick, _RATIO_FLOOR)
        s1 = float(self._prev_fused @ ratio)
        s0 = float(self._prev_joystick @ ratio)
        a, b = self.weight * s1, (1.0 - self.weight) * s0
        if a + b > 0 and math.isfinite(a + b):
            self.weight = min(max(a / (a + b), _PI_MIN), 1.0 - _PI_MIN)
        self._prev_fused, self._prev_joystick = p_fused, p_joystick
        return self.weight * p_fused + (1.0 - self.weight) * p_joystick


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
    joystick_check: ``None`` (the product rule alone) or the starting weight π in (0, 1)
        of the gaze-informed model in the joystick check (module docstring); the weight in
        force is :attr:`gaze_trust`.

    Use :meth:`push_gaze` whenever the gaze model's belief changes (a fixation closed),
    :meth:`update` every control step with the joystick belief.
    """

    def __init__(self, n_goals: int, *, prior=None, weights=(1.0, 1.0), stale_after_s: float = 1.5,
                 decay_tau_s: float = 2.0, joystick_check: float | None = None) -> None:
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
        self.check = None if joystick_check is None else JoystickCheck(joystick_check, self.prior)
        self.reset()

    @property
    def gaze_trust(self) -> float:
        """The joystick check's weight π of the gaze-informed model now (1.0 without the check)."""
        return 1.0 if self.check is None else self.check.weight

    def reset(self) -> None:
        """Start of a trial: no gaze evidence, the belief is the prior."""
        if self.check is not None:
            self.check.reset()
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
        fused = _fuse_logs(self._log_gaze, pu, self._log_prior, self._lambda(t_s), self.weights)
        self.belief = fused if self.check is None else self.check.step(fused, pu.copy())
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
        fused = _fuse_logs(np.log(np.maximum(pg, _FLOOR)), pu, self._log_prior, lam[:, None], self.weights)
        if self.check is None:
            return fused
        check = JoystickCheck(self.check.prior_weight, self.prior)  # a trial of its own: the stream's state stays
        return np.array([check.step(f, u) for f, u in zip(fused, pu)]).reshape(fused.shape)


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
