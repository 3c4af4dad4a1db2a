"""Obstacle study settings swept and compared at matched cost (issue 19).

A single hand-picked setting (a 4 cm fixed margin, a 15 cm distance reference, γ 1.05)
decides a ranking of conditions by construction. Here each condition runs over a grid of
its own settings (:data:`DEFAULT_GRID`: the fixed margin, the distance reference, γ), on
*design* seeds first (:func:`choose_on_design_seeds`: the setting per condition with the
fewest precarious knock-overs among those whose safe-obstacle completion time is within a
budget of no assistance), and every (condition, setting) becomes a point of cost (mean
completion time on the safe obstacle, s: what caution costs when it is not needed)
against harm (precarious knock-over rate). Conditions are compared by their Pareto fronts
(:func:`pareto_front`) and at matched cost (:func:`knockovers_at_cost`: the best
knock-over rate each condition reaches within a time budget), not at one setting.

:func:`run_obstacle_sweep` (``gazeassist obstacle sweep``) does all of it in one batch of
trials: design seeds choose, fresh report seeds report. Its tables: ``trials.csv`` (the
study's trial columns plus ``seed_set`` design/report, ``master_seed`` and ``setting``);
``points.csv`` (one row per seed set, seed — ``-1`` pooled over the set's seeds —,
condition and setting: ``safe_time_s``, ``knockover_rate``, ``n_precarious``,
``n_safe_ok``, ``setting_values`` as JSON); ``pareto.csv`` (the pooled points on each
condition's front, per seed set); ``matched_cost.csv`` (per condition and budget on the
report seeds: ``budget_s``, ``budget_ratio`` to the reference, the lowest
``knockover_rate`` within it). The obstacle scene is the study's: one box per trial, made
safe or precarious on the same seed (paired), its place and hidden margin drawn per user
and trial (:func:`~gazeassist.study.obstacle_study.hidden_draws`); or, with
``config.scene = "pair"``, a safe and a precarious box both beside the fork's path in every
trial: there the cost (``safe_time_s``) is the pair trials' completion time and the harm the
precarious box's knock-over rate.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from gazeassist.study.obstacle_policies import ObstacleAssistParams

#: Trial kinds whose completion time is the cost: the safe box (single scene) and every pair-scene
#: trial (a safe and a precarious box: caution around the safe one costs time there).
COST_KINDS = ("safe", "pair")
#: Trial kinds whose knock-overs are the harm: the precarious box (single scene) and every pair-scene trial.
HARM_KINDS = ("precarious", "pair")

#: condition -> list of parameter overrides swept (the other settings stay the defaults).
DEFAULT_GRID: dict[str, list[dict]] = {
    "fixed": [{"margin_m": m} for m in (0.02, 0.04, 0.06, 0.08)],
    "distance": [{"distance_reference_m": d} for d in (0.06, 0.10, 0.15)],
    "gaze": [{"gamma": g} for g in (1.02, 1.05, 1.1)],
}


def sweep_points(run: Callable[[str, ObstacleAssistParams], pd.DataFrame], grid: dict[str, list[dict]] | None = None,
                 *, base: ObstacleAssistParams | None = None) -> pd.DataFrame:
    """Run every (condition, setting) with ``run(condition, params) -> trials table`` and
    return one point per setting: ``condition, setting, safe_time_s, knockover_rate, n_precarious``."""
    base = base or ObstacleAssistParams()
    rows = []
    for cond, settings in (grid or DEFAULT_GRID).items():
        for over in settings:
            t = run(cond, dataclasses.replace(base, **over))
            rows.append({"condition": cond, "setting": dict(over), **cost_and_harm(t, cond)})
    return pd.DataFrame(rows)


def cost_and_harm(table: pd.DataFrame, condition: str) -> dict:
    """(mean completion time over successful safe-obstacle trials, s; precarious knock-over rate) of a condition.

    In the pair scene every trial has both boxes: the cost is its completion time, the harm
    the precarious box's knock-over (:data:`COST_KINDS`, :data:`HARM_KINDS`)."""
    t = table[table["condition"] == condition]
    safe = t[t["kind"].isin(COST_KINDS) & t["success"].astype(bool)]
    prec = t[t["kind"].isin(HARM_KINDS)]
    return {"safe_time_s": float(safe["completion_time_s"].mean()) if len(safe) else float("nan"),
            "knockover_rate": float(prec["knockover"].mean()) if len(prec) else float("nan"),
            "n_precarious": int(len(prec))}


def pareto_front(points: pd.DataFrame) -> pd.DataFrame:
    """The non-dominated points per condition (lower time and lower knock-over rate are better), by time."""
    out = []
    for cond, g in points.groupby("condition", sort=False):
        g = g.dropna(subset=["safe_time_s", "knockover_rate"]).sort_values(["safe_time_s", "knockover_rate"])
        best = np.inf
        for _, r in g.iterrows():
            if r["knockover_rate"] < best:
                out.append(r)
                best = r["knockover_rate"]
    return pd.DataFrame(out).reset_index(drop=True)


def knockovers_at_cost(points: pd.DataFrame, budgets_s: Sequence[float]) -> pd.DataFrame:
    """Per condition and time budget: the lowest knock-over rate among settings within the budget (NaN: none)."""
    rows = []
    for cond, g in points.groupby("condition", sort=False):
        for b in budgets_s:
            ok = g[g["safe_time_s"] <= b]
            rows.append({"condition": cond, "budget_s": float(b),
                         "knockover_rate": float(ok["knockover_rate"].min()) if len(ok) else float("nan")})
    return pd.DataFrame(rows)


def choose_on_design_seeds(points: pd.DataFrame, *, reference_time_s: float, slack: float = 1.2) -> dict[str, dict]:
    """Per condition, the setting chosen on design seeds: fewest knock-overs among the settings
    whose safe time is within ``slack`` times the reference (no assistance's), else the fastest."""
    out = {}
    for cond, g in points.groupby("condition", sort=False):
        ok = g[g["safe_time_s"] <= slack * reference_time_s]
        pick = (ok.sort_values(["knockover_rate", "safe_time_s"]) if len(ok) else g.sort_values("safe_time_s")).iloc[0]
        out[str(cond)] = dict(pick["setting"])
    return out


def obstacle_sweep(config, grid: dict[str, list[dict]] | None = None, *, workers: int = 1,
                   dask_address: str | None = None) -> pd.DataFrame:
    """:func:`sweep_points` over :func:`~gazeassist.study.obstacle_study.run_obstacle_study`, one
    condition and setting at a time, on ``config``'s users and seeds (use design seeds to choose,
    fresh seeds to report, and ``gaze_link="unrelated"`` for the honesty control)."""
    from gazeassist.study.obstacle_study import run_obstacle_study

    def run(cond: str, params: ObstacleAssistParams) -> pd.DataFrame:
        cfg = dataclasses.replace(config, conditions=(cond,), params=params)
        return run_obstacle_study(cfg, workers=workers, dask_address=dask_address, keep_pair=False).table

    return sweep_points(run, grid, base=config.params)


# ---------------------------------------------------------------------- the sweep as one run (design + report seeds)
def setting_name(over: dict) -> str:
    """A setting's short name for trial ids and tables, e.g. ``margin_m=0.04`` (``default`` for none)."""
    return ",".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}" for k, v in sorted(over.items())) or "default"


def sweep_arms(grid: dict[str, list[dict]] | None, base: ObstacleAssistParams) -> list[tuple[str, str, ObstacleAssistParams]]:
    """(condition, setting name, params) for ``none`` (the time reference) and every grid setting."""
    arms = [("none", "default", base)]
    for cond, settings in (grid or DEFAULT_GRID).items():
        for over in settings:
            arms.append((cond, setting_name(over), dataclasses.replace(base, **over)))
    return arms


def common_safe_successes(trials: pd.DataFrame) -> pd.Series:
    """Per trial row: True for a safe trial whose (seed, user, trial) succeeded in *every* arm of its seed set.

    The cost of a setting is the mean safe-obstacle time over these only: a mean over each
    arm's own successes compares different users (a setting whose slowest user gave up
    would look fast). Failures are reported beside it (``safe_success_rate``).
    """
    key = ["seed_set", "master_seed", "user_id", "trial_index"]
    safe = trials[trials["kind"].isin(COST_KINDS)]
    n_arms = trials.groupby("seed_set")[["condition", "setting"]].apply(lambda g: len(g.drop_duplicates()))
    ok = safe[safe["success"].astype(bool)].groupby(key).size()
    full = {k for k, n in ok.items() if n == n_arms[k[0]]}
    return pd.Series([(tuple(r) in full) for r in trials[key].itertuples(index=False, name=None)], index=trials.index) \
        & trials["kind"].isin(COST_KINDS)


def _point(g: pd.DataFrame, cond: str) -> dict:
    """Cost (safe time over the common successes), harm and counts of one (condition, setting) group."""
    # cost over the common successes only; harm over every trial (in the pair scene the same
    # trials carry both, and a trial some arm did not finish still counts its knock-over)
    ch = cost_and_harm(g[g["_common"]], cond)
    harm = cost_and_harm(g, cond)
    ch["knockover_rate"], ch["n_precarious"] = harm["knockover_rate"], harm["n_precarious"]
    safe = g[g["kind"].isin(COST_KINDS)]
    ch["n_safe_common"] = int(g["_common"].sum())
    ch["safe_success_rate"] = float(safe["success"].astype(bool).mean()) if len(safe) else float("nan")
    return ch


def points_table(trials: pd.DataFrame, grid: dict[str, list[dict]] | None = None) -> pd.DataFrame:
    """One point per (seed set, seed, condition, setting) and per (seed set, condition, setting) pooled over
    its seeds (``seed`` = -1): ``safe_time_s`` (over :func:`common_safe_successes`),
    ``knockover_rate``, ``n_precarious``, ``n_safe_common``, ``safe_success_rate``.

    ``trials`` needs ``seed_set, master_seed, condition, setting`` beside the study's trial columns.
    """
    overs = {("none", "default"): {}}
    for cond, settings in (grid or DEFAULT_GRID).items():
        for over in settings:
            overs[(cond, setting_name(over))] = dict(over)
    trials = trials.assign(_common=common_safe_successes(trials))
    rows = []
    for (sset, cond, setting), g in trials.groupby(["seed_set", "condition", "setting"], sort=False):
        head = {"seed_set": sset, "condition": cond, "setting": setting, "setting_values": overs.get((cond, setting), {})}
        rows.append({**head, "seed": -1, **_point(g, cond)})
        for seed, gs in g.groupby("master_seed", sort=True):
            rows.append({**head, "seed": int(seed), **_point(gs, cond)})
    cols = ["seed_set", "seed", "condition", "setting", "setting_values"]
    return pd.DataFrame(rows)[cols + [c for c in rows[0] if c not in cols]] if rows else pd.DataFrame(columns=cols)


def run_obstacle_sweep(config, design_seeds: Sequence[int], report_seeds: Sequence[int], *,
                       grid: dict[str, list[dict]] | None = None, slack: float = 1.2,
                       budgets: Sequence[float] = (1.0, 1.1, 1.2, 1.35, 1.5), workers: int = 1,
                       dask_address: str | None = None, on_done: Callable[[int, int, str], None] | None = None) -> dict:
    """The obstacle sweep (issue 19): every grid setting on design and report seeds, settings chosen on design seeds.

    1. Held-out training users of every seed (teleoperation) fit each seed's gaze baseline share.
    2. Every (condition, setting) of ``grid`` and ``none`` (the time reference) runs on every
       seed's users, trials and both kinds: one batch of tasks (local processes or Dask).
    3. On the design seeds (pooled), :func:`choose_on_design_seeds` picks each condition's
       setting: fewest precarious knock-overs among those whose safe-obstacle time is within
       ``slack`` times the reference, the fastest assisted setting's (no assistance is far
       slower than any assisted condition: as the reference it would let any caution pass).
    4. On the report seeds: the Pareto front per condition (:func:`pareto_front`),
       knock-overs at matched cost (:func:`knockovers_at_cost`, budgets = ``budgets`` times
       the reference there), and the chosen settings' held-out results with
       paired tests across users (:func:`~gazeassist.study.obstacle_study.paired_tests`).

    Parameters
    ----------
    config: an :class:`~gazeassist.study.obstacle_study.ObstacleStudyConfig` (users, trials,
        kinds, gaze link, scenario, base params); its ``seed`` and ``conditions`` are replaced.
    design_seeds, report_seeds: master seeds; they must not overlap.
    on_done: progress ``(done, total, description)`` over training and study trials together.

    Returns
    -------
    dict: ``trials`` (DataFrame: every trial, with ``seed_set, master_seed, setting``),
    ``points``, ``pareto`` (DataFrames), ``matched_cost`` (DataFrame), ``chosen``
    ({condition: setting values}), ``metrics`` (JSON-ready summary).
    """
    from gazeassist.base.errors import GazeassistError
    from gazeassist.study.obstacle_study import _execute, fit_from_training, study_tasks, training_tasks

    design, report = [int(s) for s in design_seeds], [int(s) for s in report_seeds]
    if not design or not report:
        raise GazeassistError("the sweep needs at least one design seed and one report seed", column="seeds")
    if set(design) & set(report):
        raise GazeassistError(f"design and report seeds overlap: {sorted(set(design) & set(report))}", column="seeds")
    grid = grid or DEFAULT_GRID
    seeds = [("design", s) for s in design] + [("report", s) for s in report]
    cfgs = {s: dataclasses.replace(config, seed=s, conditions=tuple(grid)) for _, s in seeds}
    needs_gaze = any(c in ("gaze", "gaze+distance", "learned") for c in grid)
    train = {s: training_tasks(cfgs[s]) for _, s in seeds} if needs_gaze else {}
    train_all = [t for s in train for t in train[s]]
    # trial ids are unique across seeds: the master seed leads
    for s, ts in train.items():
        for t in ts:
            t["trial_id"] = f"seed{s}_{t['trial_id']}"
    n_train = len(train_all)
    n_study = len(seeds) * config.n_users * config.n_trials * len(config.kinds) * len(sweep_arms(grid, config.params))
    total = n_train + n_study
    done = [0]

    def progress(k: int, n: int, desc: str) -> None:
        done[0] += 1
        if on_done is not None:
            on_done(done[0], total, desc)

    t0 = time.perf_counter()
    notes: dict = {"baseline_share": {}}
    base = {s: config.params for _, s in seeds}
    if train_all:
        outs = _execute(train_all, workers, dask_address, progress)
        k = 0
        for _, s in seeds:
            n = len(train[s])
            b, _, _ = fit_from_training(cfgs[s], train[s], outs[k:k + n])
            k += n
            base[s] = dataclasses.replace(config.params, baseline_share=b)
            notes["baseline_share"][str(s)] = b
    tasks = []
    for sset, s in seeds:
        for t in study_tasks(cfgs[s], sweep_arms(grid, base[s]), id_prefix=f"seed{s}_"):
            t["seed_set"], t["master_seed"] = sset, s
            tasks.append(t)
    outs = _execute(tasks, workers, dask_address, progress)
    rows = []
    for t, o in zip(tasks, outs):
        rows.append({"seed_set": t["seed_set"], "master_seed": t["master_seed"], "setting": t["setting"], **o["row"]})
    trials = pd.DataFrame(rows)
    wall = time.perf_counter() - t0
    return summarize_sweep(trials, grid, slack=slack, budgets=budgets, seed=design[0], notes=notes, wall_time_s=wall)


def summarize_sweep(trials: pd.DataFrame, grid, *, slack: float, budgets: Sequence[float], seed: int, notes: dict,
                    wall_time_s: float) -> dict:
    """Points, fronts, the design-seed choice and its held-out results from the sweep's trials (see :func:`run_obstacle_sweep`)."""
    from gazeassist.study.obstacle_study import paired_tests, summarize_obstacle as summarize

    pts = points_table(trials, grid)
    pooled = pts[pts["seed"] == -1]
    d_pts, r_pts = pooled[pooled["seed_set"] == "design"], pooled[pooled["seed_set"] == "report"]
    # the time reference: the fastest assisted setting (goal assistance makes every assisted
    # condition far faster than no assistance, so no assistance's time would let any caution pass)
    ref_design = float(d_pts.loc[d_pts["condition"] != "none", "safe_time_s"].min())
    ref_report = float(r_pts.loc[r_pts["condition"] != "none", "safe_time_s"].min())
    d_assisted = d_pts[d_pts["condition"] != "none"].drop(columns="setting").rename(columns={"setting_values": "setting"})
    chosen_values = choose_on_design_seeds(d_assisted, reference_time_s=ref_design, slack=slack)
    chosen = {c: setting_name(v) for c, v in chosen_values.items()}
    fronts = []
    for sset, p in (("design", d_pts), ("report", r_pts)):
        f = pareto_front(p)
        if len(f):
            fronts.append(f.assign(seed_set=sset))
    pareto = pd.concat(fronts, ignore_index=True) if fronts else pd.DataFrame()
    abs_budgets = [ref_report * b for b in budgets]
    matched = knockovers_at_cost(r_pts[r_pts["condition"] != "none"], abs_budgets)
    matched["budget_ratio"] = [b / ref_report for b in matched["budget_s"]]
    # the chosen settings on the report seeds: a plain study table, paired across users
    rep = trials[trials["seed_set"] == "report"]
    pick = rep[(rep["condition"] == "none") | rep.apply(lambda r: chosen.get(r["condition"]) == r["setting"], axis=1)]
    pick = pick.assign(user_id=pick["master_seed"].astype(str) + ":" + pick["user_id"].astype(str))
    conds = ["none"] + list(chosen)
    held_out = {"summary": summarize(pick), "tests": paired_tests(pick, conds, seed=seed)}
    per_seed = {}
    for s, g in pick.groupby("master_seed"):
        per_seed[str(int(s))] = {c: {"knockover_rate": float(g[(g["condition"] == c) & g["kind"].isin(HARM_KINDS)]["knockover"].mean()),
                                     "safe_time_s": float(g[(g["condition"] == c) & g["kind"].isin(COST_KINDS) & g["success"].astype(bool)]["completion_time_s"].mean())}
                                 for c in conds}
    held_out["per_seed"] = per_seed
    metrics = {"design": "obstacle_sweep", "reference_safe_time_s": {"design": ref_design, "report": ref_report},
               "slack": slack, "chosen": chosen_values, "chosen_names": chosen, "held_out": held_out,
               "matched_cost": matched.to_dict(orient="records"),
               "pareto": pareto.drop(columns=["setting_values"], errors="ignore").to_dict(orient="records"),
               "n_trials": int(len(trials)), "notes": notes, "wall_time_s": wall_time_s}
    return {"trials": trials, "points": pts, "pareto": pareto, "matched_cost": matched, "chosen": chosen_values,
            "metrics": metrics}
