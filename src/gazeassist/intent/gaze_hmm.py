"""One HMM per goal over goal-relative labels (seed Sec. 5.3.1, model (b)).

For goal g, the labeled fixations become a sequence over the roles
(this goal, another goal, tool, body, none; :mod:`gazeassist.intent.gaze_features`),
each label repeated ``N(d) = ⌊d/Δτ⌋`` times (1..cap). An HMM λ_g (hmmlearn
``CategoricalHMM``) models that sequence *when g is the wanted goal*. The belief is

    b_t(g) ∝ p(g) · p(x_{≤t} | g),   p(x | g) = HMM forward likelihood of x relative to g,

computed causally by the forward recursion in log space. Two details make the per-goal
likelihoods comparable:

- "another goal" is one role but several keypoints: a fixation on one specific other
  goal has probability B[s, other] / (n_goals − 1) (uniform among them), so looking at
  morsel 1 is not "cheaper" evidence for morsel 0 than for morsel 2. The factor is
  applied once per *fixation*, not per repeated symbol: the N(d) repeats are the same
  look, at the same morsel;
- soft labels: the labeler's keypoint probabilities q enter as soft evidence, a mixture
  over which keypoint the fixation was on, Σ_k q(k)/size(k) p(run of role(k, g) | λ_g)
  (the labeler's own prior over keypoints is flat).

Training uses the argmax role of each fixation (hmmlearn takes symbols, not
distributions). ``tie_goals=True`` (default) shares one λ across goals: the simulated
morsels are re-drawn per seed, so a goal's name carries nothing a model could learn, and
tying triples the data. ``tie_goals=False`` fits one λ per goal name; predicting over a
goal set with other names is then an error naming the model file.

Repeating a label per Δτ treats the slices of one dwell as independent looks, and the
looks of one trial are not independent either, so the raw likelihood ratios are far too
sure of themselves (on held-out simulated users the untempered model scores worse than
the uniform prior once gaze is made goal-blind). The belief therefore uses a tempered
likelihood, b_t(g) ∝ p(g) p(x_{≤t} | g)^κ, with the evidence weight κ chosen together
with the hidden-state count by grouped cross-validation over users (the held-out users'
mean goal log loss), unless fixed. The choice follows the one-standard-error rule: of the
(κ, states) pairs whose cross-validated loss is within one standard error (over held-out
users) of the best, the smallest κ, then the fewest states. Taking the plain minimum
over the 4 x 18 grid on a few training users picked noise: with goal-blind gaze (the
study's control) it chose κ ≈ 0.7 with 3 states on 4 users and the held-out gaze belief
scored 1.28 nats against the uniform prior's 1.10; the rule chooses κ = 0 there (the
prior, no harm) and loses nothing measurable where gaze is informative.
"""

from __future__ import annotations

import logging
import warnings

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_features import (
    ROLES,
    GazeGoalModel,
    GoalRoles,
    _goal_keypoints,
    keypoint_probabilities,
    mean_log_loss,
    repeat_count,
    repeat_counts,
    role_probabilities,
    role_sizes,
)

def logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """log Σ exp(a) along ``axis`` (plain numpy: scipy's costs ~50 µs a call on these tiny arrays)."""
    m = np.max(a, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        return np.squeeze(m, axis=axis) + np.log(np.sum(np.exp(a - m), axis=axis))


#: Hidden-state counts tried by cross-validation.
DEFAULT_N_STATES_GRID = (1, 2, 3, 4)
#: Evidence weights κ tried by cross-validation (the belief is ∝ p(g) p(x | g)^κ); κ = 0 is
#: "gaze ignored" (the prior), which the one-standard-error rule falls back to when no
#: weight beats it by more than the cross-validation's own noise.
EVIDENCE_WEIGHT_GRID = (0.0,) + tuple(float(w) for w in np.round(np.geomspace(0.02, 1.5, 17), 4))


def _weighted_log_losses(model, trials, weights) -> list[list[float]]:
    """Per trial, the progress-averaged goal log loss at each evidence weight (model at κ = 1)."""
    from gazeassist.intent.gaze_features import (
        DEFAULT_FRACTIONS,
        _prior,
        _softmax_rows,
        goal_log_loss,
        progress_times,
    )

    out = []
    for tr in trials:
        end_s, ll = model._trajectory(tr.fixations, tr.goals)
        t = progress_times(tr, DEFAULT_FRACTIONS)
        k = np.searchsorted(end_s, t, side="right") - 1
        ll_t = np.where((k >= 0)[:, None], ll[np.maximum(k, 0)] if len(ll) else 0.0, 0.0)
        log_p0 = np.log(_prior(None, ll_t.shape[1]))
        true = tr.goal_index_at(t)
        out.append([float(goal_log_loss(_softmax_rows(w * ll_t + log_p0), true).mean()) for w in weights])
    return out


def _group_folds(groups: list[str], n_splits: int) -> list[np.ndarray]:
    """Indices of each held-out fold, users assigned round-robin in sorted order (deterministic)."""
    users = sorted(set(groups))
    fold_of = {u: i % n_splits for i, u in enumerate(users)}
    g = np.array([fold_of[u] for u in groups])
    return [np.flatnonzero(g == k) for k in range(n_splits)]


class HMMGazeGoalModel(GazeGoalModel):
    """Goal belief from per-goal HMMs over goal-relative labels.

    Parameters
    ----------
    n_states: hidden states; ``None`` = choose from ``n_states_grid`` by cross-validation
        over held-out users in :meth:`fit`.
    n_states_grid: candidates for the cross-validation.
    evidence_weight: κ, exponent of the per-goal likelihoods in the belief; ``None`` =
        chosen by the cross-validation from :data:`EVIDENCE_WEIGHT_GRID`.
    repeat, dtau_s, cap: label repetition N(d) (see :func:`~gazeassist.intent.gaze_features.repeat_counts`).
    tie_goals: one HMM shared by all goals (default) or one per goal name.
    n_iter: EM iterations per fit.
    n_restarts: EM restarts from different random initialisations; the best likelihood is kept.
    emission_pseudocount: Dirichlet pseudo-count added to every emission (no symbol is impossible).
    cv_folds: user folds of the cross-validation (at most the number of users).
    random_state: seed of the EM initialisations.
    roles: which keypoints are the tool and the body.
    """

    kind = "hmm"

    def __init__(self, n_states: int | None = None, *, n_states_grid=DEFAULT_N_STATES_GRID,
                 evidence_weight: float | None = None, repeat: str = "per_dtau",
                 dtau_s: float = 0.2, cap: int = 5, tie_goals: bool = True, n_iter: int = 60, n_restarts: int = 2,
                 emission_pseudocount: float = 0.5, cv_folds: int = 3, random_state: int = 0,
                 roles: GoalRoles | None = None) -> None:
        super().__init__(roles=roles)
        if n_states is not None and int(n_states) < 1:
            raise GazeassistError(f"n_states must be >= 1, got {n_states}", column="n_states")
        if not float(dtau_s) > 0 or int(cap) < 1:
            raise GazeassistError("need dtau_s > 0 and cap >= 1", column="dtau_s")
        if evidence_weight is not None and not 0 <= float(evidence_weight) <= 10:
            raise GazeassistError(f"evidence_weight must be in [0, 10], got {evidence_weight}", column="evidence_weight")
        repeat_counts(np.zeros(1), mode=repeat, dtau_s=dtau_s, cap=cap)
        self.n_states = None if n_states is None else int(n_states)
        self.evidence_weight = None if evidence_weight is None else float(evidence_weight)
        self.n_states_grid = tuple(int(n) for n in n_states_grid)
        self.repeat = repeat
        self.dtau_s = float(dtau_s)
        self.cap = int(cap)
        self.tie_goals = bool(tie_goals)
        self.n_iter = int(n_iter)
        self.n_restarts = int(n_restarts)
        self.emission_pseudocount = float(emission_pseudocount)
        self.cv_folds = int(cv_folds)
        self.random_state = int(random_state)
        self.params_: dict[str, dict] | None = None  # "*" (tied) or goal name -> {startprob, transmat, emissionprob}
        self.n_states_: int | None = None
        self.evidence_weight_: float = 1.0 if evidence_weight is None else float(evidence_weight)
        self.cv_scores_: dict[int, float] = {}
        self.cv_table_: dict[int, dict[float, float]] = {}
        self.cv_se_: dict[int, dict[float, float]] = {}

    def get_params(self) -> dict:
        """Constructor arguments (scikit-learn habit)."""
        return {"n_states": self.n_states, "n_states_grid": list(self.n_states_grid),
                "evidence_weight": self.evidence_weight, "repeat": self.repeat,
                "dtau_s": self.dtau_s, "cap": self.cap, "tie_goals": self.tie_goals, "n_iter": self.n_iter,
                "n_restarts": self.n_restarts, "emission_pseudocount": self.emission_pseudocount,
                "cv_folds": self.cv_folds, "random_state": self.random_state}

    # ------------------------------------------------------------ symbols
    @property
    def n_symbols(self) -> int:
        """Size of the emission alphabet."""
        return len(ROLES)

    def _prepare(self, trials) -> None:
        """Learn anything the symbol coding needs from the training trials (nothing here)."""

    def _repeats(self, duration_s: float) -> int:
        return repeat_count(duration_s, mode=self.repeat, dtau_s=self.dtau_s, cap=self.cap)

    def _symbol_weights(self, q: np.ndarray, duration_s: float, sizes: np.ndarray) -> np.ndarray:
        """(n_goals, n_symbols) soft-evidence weights of one fixation: q(role) / keypoints behind the role."""
        return q / sizes

    def _hard_symbol(self, q_true: np.ndarray, duration_s: float) -> int:
        """The training symbol of one fixation relative to its true goal (the argmax role)."""
        return int(np.argmax(q_true))

    def _training_sequences(self, trials) -> dict[str, list[np.ndarray]]:
        """Symbol sequences relative to the goal in force, per HMM key ("*" when tied)."""
        seqs: dict[str, list[np.ndarray]] = {}
        for tr in trials:
            names, P = keypoint_probabilities(tr.fixations)
            Q = role_probabilities(names, P, _goal_keypoints(tr.goals), self.roles)
            true = tr.goal_index_at(tr.fixations.end_s)
            d = np.asarray(tr.fixations.duration_s, dtype=float)
            goal_names = list(tr.goals.names)
            by_key: dict[str, list[int]] = {}
            prev_key = None
            for i in range(len(d)):
                key = "*" if self.tie_goals else goal_names[true[i]]
                if key != prev_key and prev_key is not None:
                    # a goal change starts a new sequence of the new goal's HMM
                    seqs.setdefault(prev_key, []).append(np.array(by_key.pop(prev_key), dtype=np.int64))
                prev_key = key
                sym = self._hard_symbol(Q[i, true[i]], float(d[i]))
                by_key.setdefault(key, []).extend([sym] * self._repeats(float(d[i])))
            for key, s in by_key.items():
                seqs.setdefault(key, []).append(np.array(s, dtype=np.int64))
        return seqs

    # ------------------------------------------------------------ fitting
    def _fit_hmm(self, seqs: list[np.ndarray], n_states: int) -> dict:
        from hmmlearn.hmm import CategoricalHMM

        X = np.concatenate(seqs).reshape(-1, 1)
        lengths = [len(s) for s in seqs]
        best, best_ll = None, -np.inf
        for r in range(max(self.n_restarts, 1) if n_states > 1 else 1):
            hmm = CategoricalHMM(n_components=n_states, n_features=self.n_symbols, n_iter=self.n_iter, tol=1e-4,
                                 random_state=self.random_state + 1000 * r,
                                 emissionprob_prior=1.0 + self.emission_pseudocount,
                                 startprob_prior=1.5, transmat_prior=1.5, implementation="scaling")
            log = logging.getLogger("hmmlearn")
            level = log.level
            try:
                # hmmlearn warns (and logs) when EM stops at n_iter or the MAP objective
                # wiggles by < tol; the restarts keep the best fit, so silence both here
                log.setLevel(logging.ERROR)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    hmm.fit(X, lengths)
                    ll = hmm.score(X, lengths)
            finally:
                log.setLevel(level)
            if ll > best_ll:
                best, best_ll = hmm, ll
        return {"startprob": best.startprob_.tolist(), "transmat": best.transmat_.tolist(),
                "emissionprob": best.emissionprob_.tolist()}

    def _fit_states(self, trials, n_states: int) -> None:
        self._prepare(trials)
        seqs = self._training_sequences(trials)
        if not seqs or not any(len(s) for v in seqs.values() for s in v):
            raise GazeassistError("no fixations in the training trials", column="trials")
        self.params_ = {k: self._fit_hmm([s for s in v if len(s)], n_states) for k, v in seqs.items()}
        self.n_states_ = n_states

    def fit(self, trials) -> "HMMGazeGoalModel":
        """Fit the HMM(s).

        Unless both are fixed, the hidden-state count (from ``n_states_grid``) and the
        evidence weight κ (from :data:`EVIDENCE_WEIGHT_GRID`) are chosen together by
        cross-validation over users: each fold's HMMs are fitted on the other users and
        scored (mean goal log loss) on the fold's users; the pair is picked by the
        one-standard-error rule (smallest κ, then fewest states, within one standard error
        over users of the best; ``cv_table_`` and ``cv_se_`` hold the losses). The HMMs
        are then refitted on all trials with the chosen count.
        """
        trials = list(trials)
        if not trials:
            raise GazeassistError("no training trials", column="trials")
        candidates = (self.n_states,) if self.n_states is not None else self.n_states_grid
        weights = (self.evidence_weight,) if self.evidence_weight is not None else EVIDENCE_WEIGHT_GRID
        if len(candidates) == 1 and len(weights) == 1:
            self._fit_states(trials, candidates[0])
            self.evidence_weight_ = weights[0]
            return self
        groups = [tr.user_id for tr in trials]
        n_splits = min(self.cv_folds, len(set(groups)))
        if n_splits < 2:
            raise GazeassistError("cross-validation (of n_states or the evidence weight) needs trials of at least "
                                  "two users; give n_states and evidence_weight", column="n_states")
        folds = _group_folds(groups, n_splits)
        users = sorted(set(groups))
        g_arr = np.array(groups)
        table: dict[int, dict[float, float]] = {}
        se: dict[int, dict[float, float]] = {}
        for n in candidates:
            per_trial = np.zeros((len(trials), len(weights)))
            for held in folds:
                keep = np.setdiff1d(np.arange(len(trials)), held)
                self._fit_states([trials[i] for i in keep], n)
                self.evidence_weight_ = 1.0
                per_trial[held] = _weighted_log_losses(self, [trials[i] for i in held], weights)
            # users are the unit: a user's trials share their gaze habits
            per_user = np.array([per_trial[g_arr == u].mean(axis=0) for u in users])
            table[n] = dict(zip(weights, per_user.mean(axis=0).tolist()))
            se[n] = dict(zip(weights, (per_user.std(axis=0, ddof=1) / np.sqrt(len(users))).tolist()))
        self.cv_table_ = table
        self.cv_se_ = se
        self.cv_scores_ = {n: min(v.values()) for n, v in table.items()}
        best_n = min(self.cv_scores_, key=self.cv_scores_.get)
        best_w = min(table[best_n], key=table[best_n].get)
        threshold = table[best_n][best_w] + se[best_n][best_w]
        # one-standard-error rule: the least evidence (then the fewest states) within noise of the best
        w_sel, n_sel = min((w, n) for n in candidates for w in weights if table[n][w] <= threshold)
        self._fit_states(trials, n_sel)
        self.evidence_weight_ = float(w_sel)
        return self

    def _check_fitted(self) -> None:
        if self.params_ is None:
            raise GazeassistError(f"{type(self).__name__} is not fitted", file=self.source_)

    def check_goals(self, goals) -> None:
        super().check_goals(goals)
        if self.params_ is not None and "*" not in self.params_:
            missing = [g for g in goals.names if g not in self.params_]
            if missing:
                raise GazeassistError(f"model has per-goal HMMs for {sorted(self.params_)}, not for goal(s) {missing}"
                                      f" of this goal set", file=self.source_, column="goals")

    # ------------------------------------------------------------ forward recursion
    def _init_state(self, goals) -> dict:
        keys = ["*"] * len(list(goals.names)) if "*" in self.params_ else list(goals.names)
        with np.errstate(divide="ignore"):
            log_pi = np.log(np.array([self.params_[k]["startprob"] for k in keys]))
            log_A = np.log(np.array([self.params_[k]["transmat"] for k in keys]))
        B = np.array([self.params_[k]["emissionprob"] for k in keys])  # (n_goals, S, n_symbols)
        return {"log_pi": log_pi, "log_A": log_A, "B": B, "sizes": role_sizes(goals, self.roles),
                "log_alpha": None}

    def _update(self, state: dict, q: np.ndarray, duration_s: float) -> dict:
        # The N(d) repeats of one fixation are looks at ONE keypoint: the labeler's soft
        # label is a mixture over which keypoint that was, so the mixture (and the
        # 1/(n_goals - 1) "which other goal" factor inside w) is applied once per fixation,
        # around the forward pass over the whole run. Mixing per repeat instead multiplied
        # in 1/(n_goals - 1) N(d) times, so a long dwell on any morsel read as evidence
        # for it by (n_goals - 1)^(N(d) - 1) even when gaze carries no goal information.
        w = self._symbol_weights(q, duration_s, state["sizes"])  # (n_goals, n_symbols)
        log_Bt = state.get("log_Bt")
        if log_Bt is None:
            with np.errstate(divide="ignore"):
                log_Bt = np.log(np.swapaxes(state["B"], 1, 2))  # (n_goals, n_symbols, S)
        with np.errstate(divide="ignore"):
            log_w = np.log(w)
        la = state["log_alpha"]
        n = self._repeats(duration_s)
        # a run of n copies of each symbol k, per goal: (n_goals, n_symbols, S)
        if la is None:
            run = state["log_pi"][:, None, :] + log_Bt
        else:
            run = logsumexp(la[:, :, None] + state["log_A"], axis=1)[:, None, :] + log_Bt
        log_A = state["log_A"][:, None, :, :]
        for _ in range(n - 1):
            run = logsumexp(run[:, :, :, None] + log_A, axis=2) + log_Bt
        la = logsumexp(log_w[:, :, None] + run, axis=1)
        return {**state, "log_alpha": la, "log_Bt": log_Bt}

    def _loglik(self, state: dict) -> np.ndarray:
        la = state["log_alpha"]
        if la is None or self.evidence_weight_ == 0:
            return np.zeros(state["log_pi"].shape[0])
        ll = self.evidence_weight_ * logsumexp(la, axis=1)
        if not np.any(np.isfinite(ll)):
            # every goal impossible (cannot happen with pseudo-counts > 0): no evidence, not NaN
            return np.zeros_like(ll)
        return np.where(np.isfinite(ll), ll, -1e300)

    # ------------------------------------------------------------ persistence
    def _fitted_to_json(self) -> dict:
        return {"n_states": self.n_states_, "evidence_weight": self.evidence_weight_,
                "cv_scores": {str(k): v for k, v in self.cv_scores_.items()},
                "hmms": self.params_}

    def _fitted_from_json(self, d: dict) -> None:
        hmms = d["hmms"]
        S = int(d["n_states"])
        for key, p in hmms.items():
            pi, A, B = (np.asarray(p[k], dtype=float) for k in ("startprob", "transmat", "emissionprob"))
            if pi.shape != (S,) or A.shape != (S, S) or B.shape != (S, self.n_symbols):
                raise GazeassistError(f"HMM '{key}' has shapes {pi.shape}/{A.shape}/{B.shape}, expected "
                                      f"({S},)/({S}, {S})/({S}, {self.n_symbols})", column="hmms")
            for name, m in (("startprob", pi), ("transmat", A), ("emissionprob", B)):
                if not np.all(np.isfinite(m)) or np.any(m < 0) or not np.allclose(m.sum(axis=-1), 1.0, atol=1e-6):
                    raise GazeassistError(f"HMM '{key}' {name} rows are not probability distributions", column="hmms")
        self.params_ = hmms
        self.n_states_ = S
        self.cv_scores_ = {int(k): float(v) for k, v in d.get("cv_scores", {}).items()}
        # files written before the evidence weight existed used the plain likelihood
        w = float(d.get("evidence_weight", 1.0))
        if not 0 <= w <= 10:
            raise GazeassistError(f"evidence_weight must be in [0, 10], got {w}", column="evidence_weight")
        self.evidence_weight_ = w
