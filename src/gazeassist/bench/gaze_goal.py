"""``gazeassist bench gaze-goal``: the gaze goal models on held-out simulated users.

Protocol (DESIGN.md "How we measure"):

1. Simulate teleoperation trials of ``n_train_users`` users drawn from ``seed_train``
   and of ``n_test_users`` *other* users drawn from ``seed_test``; detection and labeling
   run on every trial (:func:`~gazeassist.study.gaze_training.simulate_gaze_goal_trials`).
2. Fit every model on the training users only (the HMMs choose their hidden-state count
   by cross-validation over those users), score it on the held-out users; in-sample
   scores are reported beside.
3. Scores per trial, on 0, 5, ..., 100 % of the trial's time: goal log loss −ln b_t(g*)
   (g* = the goal in force at t, goal changes included) and its integral over the
   fraction (trapezoid; uniform = ln n_goals), top-goal accuracy at 25/50/75 %
   (ties share the credit). Per-user means, then the mean over users with a 95 %
   bootstrap interval over users; differences to the uniform prior and to the HMM are
   paired per user (bootstrap interval, Wilcoxon signed-rank p).
4. Two controls with the informative signal removed; every model must then fall to the
   uniform baseline (no gain):
   - ``uninformative gaze``: the same users and trial seeds simulated with
     ``GazeParams.goal_informativeness = 0`` (every morsel glance, the planning glance's
     included, goes to each morsel alike; how often morsels are looked at is unchanged);
   - ``goal-blind``: the informative trials with each trial's goal names permuted at
     random (train and test), so gaze and goal are independent by construction.

Measured (2026-12-15, teleoperation, scenario ``default``, 4 trials per user; log-loss
integral on held-out users, mean [95 % bootstrap CI over users]; uniform = ln 3 = 1.099):

=================  ======================  ======================  ======================
model              8 users (101 → 202)     12 users (303 → 404)    12 users (505 → 606)
=================  ======================  ======================  ======================
constant N=1       0.529 [0.357, 0.716]    0.574 [0.466, 0.694]    0.561 [0.331, 0.829]
hmm (cv)           0.716 [0.399, 1.097]    0.525 [0.428, 0.635]    0.541 [0.377, 0.706]
hmm (cv, κ=1)      0.845 [0.383, 1.410]    0.524 [0.336, 0.761]    0.623 [0.395, 0.870]
duration (cv)      0.490 [0.358, 0.621]    0.558 [0.463, 0.670]    0.590 [0.356, 0.862]
duration − hmm     −0.226 [−0.550, +0.005] +0.034 [−0.005, +0.073] +0.049 [−0.061, +0.176]
=================  ======================  ======================  ======================

Every model gains ≈ 0.5 nats over the uniform prior (Wilcoxon p ≤ 0.01 for the CV'd
models); the duration model does not beat the HMM in every population, so the HMM stays
the default (:data:`~gazeassist.intent.gaze_features.DEFAULT_MODEL_KIND`). Without the
evidence weight (κ = 1) the HMM is worse than uniform in the goal-blind control (+0.114
[−0.089, +0.353], 8 users); with it every model stays within ±0.04 of uniform in both
controls (no significant gain).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from gazeassist.intent.gaze_constant import ConstantGazeGoalModel
from gazeassist.intent.gaze_duration import DurationGazeGoalModel
from gazeassist.intent.gaze_features import (
    DEFAULT_FRACTIONS,
    goal_log_loss,
    progress_times,
    top_goal_hit,
)
from gazeassist.intent.gaze_hmm import DEFAULT_N_STATES_GRID, HMMGazeGoalModel
from gazeassist.study.gaze_training import permute_goals, simulate_gaze_goal_trials

#: Progress fractions at which top-goal accuracy is reported.
ACCURACY_AT = (0.25, 0.5, 0.75)


@dataclass
class GazeGoalBenchConfig:
    """What the benchmark runs (defaults: a few minutes of one core)."""

    n_train_users: int = 8
    n_test_users: int = 8
    n_trials: int = 4
    seed_train: int = 101
    seed_test: int = 202
    seed_control: int = 7
    scenario: str = "default"
    n_states_grid: tuple[int, ...] = DEFAULT_N_STATES_GRID
    n_boot: int = 2000
    controls: tuple[str, ...] = ("informative", "uninformative gaze", "goal-blind")


@dataclass
class GazeGoalBenchResult:
    """Rows of the summary table and the log-loss curves."""

    config: GazeGoalBenchConfig
    rows: list[dict] = field(default_factory=list)
    curves: list[dict] = field(default_factory=list)
    cv: dict = field(default_factory=dict)
    timings_s: dict = field(default_factory=dict)


class UniformGoalModel:
    """The baseline: the prior (uniform) at every time, whatever gaze did."""

    def fit(self, trials) -> "UniformGoalModel":  # noqa: D102
        return self

    def predict_proba(self, fixations, goals, times_s, *, prior=None) -> np.ndarray:  # noqa: D102
        n = len(list(goals.names))
        return np.full((len(np.asarray(times_s)), n), 1.0 / n)


def make_models(n_states_grid=DEFAULT_N_STATES_GRID) -> dict[str, Callable[[], object]]:
    """Model name -> factory of an unfitted model (the table's rows)."""
    models: dict[str, Callable[[], object]] = {
        "uniform": UniformGoalModel,
        "constant N=1": lambda: ConstantGazeGoalModel(repeat="one"),
        "constant N=d/dtau": lambda: ConstantGazeGoalModel(repeat="per_dtau"),
        "hmm (cv)": lambda: HMMGazeGoalModel(n_states_grid=n_states_grid),
        "hmm (cv, κ=1)": lambda: HMMGazeGoalModel(n_states_grid=n_states_grid, evidence_weight=1.0),
    }
    for n in n_states_grid:
        models[f"hmm n={n}"] = (lambda n=n: HMMGazeGoalModel(n_states=n))
    models["duration (cv)"] = lambda: DurationGazeGoalModel(n_states_grid=n_states_grid)
    models["duration (cv, κ=1)"] = lambda: DurationGazeGoalModel(n_states_grid=n_states_grid, evidence_weight=1.0)
    return models


def score_trials(model, trials, fractions=DEFAULT_FRACTIONS) -> dict[str, np.ndarray]:
    """Per-trial scores: ``curve`` (n, F) log loss, ``integral`` (n,), ``acc@f`` (n,), ``user`` (n,)."""
    fr = np.asarray(fractions, dtype=float)
    curves, accs = [], {f: [] for f in ACCURACY_AT}
    for tr in trials:
        t = progress_times(tr, fr)
        p = model.predict_proba(tr.fixations, tr.goals, t)
        true = tr.goal_index_at(t)
        curves.append(goal_log_loss(p, true))
        ta = progress_times(tr, ACCURACY_AT)
        hit = top_goal_hit(model.predict_proba(tr.fixations, tr.goals, ta), tr.goal_index_at(ta))
        for f, h in zip(ACCURACY_AT, hit):
            accs[f].append(float(h))
    curve = np.array(curves)
    out = {"curve": curve, "integral": np.trapezoid(curve, fr, axis=1), "user": np.array([tr.user_id for tr in trials])}
    for f in ACCURACY_AT:
        out[f"acc@{int(round(f * 100))}"] = np.array(accs[f])
    return out


def per_user(values: np.ndarray, users: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(sorted user ids, per-user mean of ``values`` along axis 0)."""
    ids = np.array(sorted(set(users.tolist())))
    return ids, np.array([values[users == u].mean(axis=0) for u in ids])


def bootstrap_ci(x: np.ndarray, *, n_boot: int, seed: int = 0) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean of ``x`` (users resampled)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = x[rng.integers(0, len(x), (n_boot, len(x)))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(lo), float(hi)


def _wilcoxon_p(d: np.ndarray) -> float:
    from scipy.stats import wilcoxon

    d = np.asarray(d, dtype=float)
    if len(d) < 2 or np.allclose(d, 0):
        return float("nan")
    return float(wilcoxon(d).pvalue)


def run_gaze_goal_bench(config: GazeGoalBenchConfig | None = None, *,
                        on_progress: Callable[[str, int, int], None] | None = None,
                        trials: tuple[list, list] | None = None,
                        models: dict[str, Callable[[], object]] | None = None) -> GazeGoalBenchResult:
    """Run the protocol of this module; ``on_progress(what, done, total)`` reports progress.

    ``trials`` = (training, held-out) GazeGoalTrials replaces the simulation (their users
    must differ); ``models`` replaces :func:`make_models` (it must hold ``uniform`` and
    ``hmm (cv)``, the references of the paired differences).
    """
    cfg = config or GazeGoalBenchConfig()
    res = GazeGoalBenchResult(cfg)
    t0 = time.perf_counter()

    def tick(what):
        return (lambda done, total: on_progress(what, done, total)) if on_progress else None

    if trials is not None:
        train, test = trials
        shared = {t.user_id for t in train} & {t.user_id for t in test}
        if shared:
            raise ValueError(f"held-out users also in training: {sorted(shared)}")
    else:
        train = simulate_gaze_goal_trials(cfg.n_train_users, cfg.n_trials, seed=cfg.seed_train,
                                          scenario=cfg.scenario, on_trial=tick("simulating training users"))
        test = simulate_gaze_goal_trials(cfg.n_test_users, cfg.n_trials, seed=cfg.seed_test, scenario=cfg.scenario,
                                         on_trial=tick("simulating held-out users"))
    uninformative = None
    if "uninformative gaze" in cfg.controls:
        if trials is not None:
            raise ValueError("the 'uninformative gaze' control simulates its trials; leave it out with given trials")
        uninformative = (
            simulate_gaze_goal_trials(cfg.n_train_users, cfg.n_trials, seed=cfg.seed_train, scenario=cfg.scenario,
                                      goal_informativeness=0.0, on_trial=tick("simulating training users, uninformative gaze")),
            simulate_gaze_goal_trials(cfg.n_test_users, cfg.n_trials, seed=cfg.seed_test, scenario=cfg.scenario,
                                      goal_informativeness=0.0, on_trial=tick("simulating held-out users, uninformative gaze")))
    res.timings_s["simulate"] = time.perf_counter() - t0
    models = models or make_models(cfg.n_states_grid)
    total = len(models) * len(cfg.controls)
    k = 0
    for control in cfg.controls:
        if control == "informative":
            tr, te = train, test
        elif control == "uninformative gaze":
            tr, te = uninformative
        elif control == "goal-blind":
            tr = permute_goals(train, seed=cfg.seed_control)
            te = permute_goals(test, seed=cfg.seed_control + 1)
        else:
            raise ValueError(f"unknown control '{control}'")
        scores = {}
        for name, make in models.items():
            t1 = time.perf_counter()
            model = make().fit(tr)
            res.timings_s[f"fit {control} {name}"] = time.perf_counter() - t1
            if hasattr(model, "cv_scores_") and model.cv_scores_:
                res.cv[f"{control} {name}"] = {"chosen_n_states": model.n_states_,
                                               "evidence_weight": model.evidence_weight_,
                                               "cv_log_loss": {str(n): v for n, v in model.cv_scores_.items()}}
            if getattr(model, "alpha_", None) is not None:
                res.cv[f"{control} {name}"] = {"alpha": model.alpha_}
            scores[name] = {"held-out": score_trials(model, te), "in-sample": score_trials(model, tr)}
            k += 1
            if on_progress:
                on_progress(f"fitting and scoring ({control})", k, total)
        _summarise(res, control, scores, cfg)
    res.timings_s["total"] = time.perf_counter() - t0
    return res


def _summarise(res: GazeGoalBenchResult, control: str, scores: dict, cfg: GazeGoalBenchConfig) -> None:
    base = scores["uniform"]["held-out"]
    users, base_int = per_user(base["integral"], base["user"])
    hmm_key = "hmm (cv)"
    _, hmm_int = per_user(scores[hmm_key]["held-out"]["integral"], scores[hmm_key]["held-out"]["user"])
    for name, s in scores.items():
        ho = s["held-out"]
        _, u_int = per_user(ho["integral"], ho["user"])
        _, u_ins = per_user(s["in-sample"]["integral"], s["in-sample"]["user"])
        row = {"control": control, "model": name, "n_users": len(users), "n_trials": len(ho["integral"]),
               "log_loss_integral": float(u_int.mean()),
               "log_loss_integral_ci": bootstrap_ci(u_int, n_boot=cfg.n_boot),
               "in_sample_integral": float(u_ins.mean()),
               "per_user_integral": dict(zip(users.tolist(), u_int.tolist()))}
        d = u_int - base_int
        row["vs_uniform"] = float(d.mean())
        row["vs_uniform_ci"] = bootstrap_ci(d, n_boot=cfg.n_boot, seed=1)
        row["vs_uniform_wilcoxon_p"] = _wilcoxon_p(d)
        d = u_int - hmm_int
        row["vs_hmm"] = float(d.mean())
        row["vs_hmm_ci"] = bootstrap_ci(d, n_boot=cfg.n_boot, seed=2)
        row["vs_hmm_wilcoxon_p"] = _wilcoxon_p(d)
        for f in ACCURACY_AT:
            key = f"acc@{int(round(f * 100))}"
            _, u_acc = per_user(ho[key], ho["user"])
            row[key] = float(u_acc.mean())
            row[key + "_ci"] = bootstrap_ci(u_acc, n_boot=cfg.n_boot, seed=3)
        res.rows.append(row)
        _, u_curve = per_user(ho["curve"], ho["user"])
        for j, f in enumerate(DEFAULT_FRACTIONS):
            lo, hi = bootstrap_ci(u_curve[:, j], n_boot=max(cfg.n_boot // 4, 200), seed=4)
            res.curves.append({"control": control, "model": name, "fraction": float(f),
                               "log_loss": float(u_curve[:, j].mean()), "ci_low": lo, "ci_high": hi})
