"""A duration-aware gaze goal model (model (c)): HMMs over role × duration-bin symbols.

The relative-label HMM (:mod:`gazeassist.intent.gaze_hmm`) turns duration into evidence
by repeating a label ⌊d/Δτ⌋ times, which says "a long look is several looks" and makes
every repetition equally strong evidence. Here each fixation emits *one* symbol, its role
relative to the goal crossed with its duration bin, so the HMM learns how long people
look at the goal they want as against other things (a goal check vs. a glance at a
distractor, a long dwell on the tool while driving). Bin edges are the training
fixations' duration quantiles (``n_bins`` equal-count bins), stored with the model.

Soft labels enter as in the HMM model: the role probabilities of a fixation spread over
the symbols of its duration bin.
"""

from __future__ import annotations

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.gaze_features import ROLES, GoalRoles
from gazeassist.intent.gaze_hmm import DEFAULT_N_STATES_GRID, HMMGazeGoalModel


class DurationGazeGoalModel(HMMGazeGoalModel):
    """Per-goal HMMs whose symbols are (goal-relative role, fixation-duration bin).

    Parameters
    ----------
    n_states: hidden states; ``None`` = cross-validated over held-out users.
    n_bins: duration bins (equal-count on the training fixations).
    Other parameters as :class:`~gazeassist.intent.gaze_hmm.HMMGazeGoalModel` (no label
    repetition: one symbol per fixation).
    """

    kind = "duration"

    def __init__(self, n_states: int | None = None, *, n_bins: int = 3, n_states_grid=DEFAULT_N_STATES_GRID,
                 evidence_weight: float | None = None, tie_goals: bool = True, n_iter: int = 60, n_restarts: int = 2, emission_pseudocount: float = 0.5,
                 cv_folds: int = 3, random_state: int = 0, roles: GoalRoles | None = None,
                 repeat: str = "one", dtau_s: float = 0.2, cap: int = 1) -> None:
        if repeat != "one":
            raise GazeassistError("the duration model emits one symbol per fixation (repeat='one')", column="repeat")
        if int(n_bins) < 1:
            raise GazeassistError(f"n_bins must be >= 1, got {n_bins}", column="n_bins")
        super().__init__(n_states, n_states_grid=n_states_grid, evidence_weight=evidence_weight, repeat="one", dtau_s=dtau_s, cap=cap,
                         tie_goals=tie_goals, n_iter=n_iter, n_restarts=n_restarts,
                         emission_pseudocount=emission_pseudocount, cv_folds=cv_folds, random_state=random_state,
                         roles=roles)
        self.n_bins = int(n_bins)
        self.bin_edges_s_: np.ndarray | None = None

    def get_params(self) -> dict:
        """Constructor arguments (scikit-learn habit)."""
        d = super().get_params()
        d["n_bins"] = self.n_bins
        return d

    @property
    def n_symbols(self) -> int:
        """Roles × duration bins."""
        return len(ROLES) * self.n_bins

    def _prepare(self, trials) -> None:
        d = np.concatenate([np.asarray(tr.fixations.duration_s, dtype=float) for tr in trials])
        d = d[np.isfinite(d)]
        if not len(d):
            raise GazeassistError("no fixations in the training trials", column="trials")
        self.bin_edges_s_ = np.quantile(d, np.linspace(0, 1, self.n_bins + 1)[1:-1])

    def _bin(self, duration_s: float) -> int:
        return int(np.searchsorted(self.bin_edges_s_, duration_s, side="right"))

    def _symbol_weights(self, q: np.ndarray, duration_s: float, sizes: np.ndarray) -> np.ndarray:
        b = self._bin(duration_s)
        w = np.zeros((q.shape[0], self.n_symbols))
        w[:, b * len(ROLES):(b + 1) * len(ROLES)] = q / sizes
        return w

    def _hard_symbol(self, q_true: np.ndarray, duration_s: float) -> int:
        return self._bin(duration_s) * len(ROLES) + int(np.argmax(q_true))

    def _fitted_to_json(self) -> dict:
        d = super()._fitted_to_json()
        d["bin_edges_s"] = np.asarray(self.bin_edges_s_).tolist()
        return d

    def _fitted_from_json(self, d: dict) -> None:
        edges = np.asarray(d["bin_edges_s"], dtype=float).reshape(-1)
        if edges.shape != (self.n_bins - 1,) or np.any(np.diff(edges) < 0):
            raise GazeassistError(f"bin_edges_s must be {self.n_bins - 1} increasing durations", column="bin_edges_s")
        self.bin_edges_s_ = edges
        super()._fitted_from_json(d)
