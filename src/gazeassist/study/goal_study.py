"""The simulated goal-assistance study (seed Sec. 5.3.3): conditions x users x trials -> H1/H2.

Design
------
- *Within subject*: every simulated user does every condition; trial ``k`` of a user has
  the same seed (morsels, goal, head sway, gaze and tracker randomness) in every
  condition, so differences come from the policy. Condition order is counterbalanced by
  a rotation (user ``i`` starts at condition ``i mod C``; blocks of trials per
  condition); the simulated users do not learn, so order changes nothing, but it is
  recorded (``order_index``) as a real study would.
- *Gaze informativeness* (:attr:`~gazeassist.sim.gaze_model.GazeParams.goal_informativeness`)
  is set for every user: 1 = the thesis level, 0 = goal glances as likely as glances at
  any other morsel (the control that must show no gain).
- *Held-out gaze model*: the gaze goal model is fitted on teleoperation trials of other
  simulated users (drawn from ``seed + TRAIN_SEED_OFFSET``) at the same informativeness,
  labeled by the same streaming pipeline; the evaluated users never train it.
- *Beliefs for the metrics* come from :func:`~gazeassist.study.goal_beliefs.replay_trial` (the one loop, :class:`~gazeassist.loop.AssistLoop`)
  on each trial's logs: the same tracker the policies run, so teleoperation trials are
  scored too. Each trial row carries all three beliefs' metrics (``joystick_*``,
  ``gaze_*``, ``fused_*``) and, unprefixed, those of the belief its condition acts on
  (:data:`~gazeassist.study.goal_policies.OWN_BELIEF`).

Execution: trials are independent tasks, run serially, on local processes
(``workers``) or on a Dask cluster (``dask_address``); each task is a pure function of
its seed, so all three give identical tables.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from gazeassist.base.atomic_files import write_text_atomic
from gazeassist.base.jsonable import json_default
from gazeassist.base.errors import GazeassistError
from gazeassist.study.execution import run_tasks
from gazeassist.study.goal_beliefs import BELIEF_NAMES, TrackerLog, as_gaze_goal_trial, control_steps, replay_trial, user_twist
from gazeassist.study.goal_metrics import PROGRESS_GRID, prediction_metrics, task_metrics, wanted_goal
from gazeassist.study.goal_policies import GOAL_CONDITIONS, OWN_BELIEF, goal_policy_factory
from gazeassist.sim.gaze_generators import DEFAULT_GAZE_GENERATOR, check_gaze_generator
from gazeassist.study.agnostic_policy import AGNOSTIC_CONDITION
from gazeassist.study.stats import hypotheses, sources_as_conditions

#: Conditions of the goal study, in the default order.
GOAL_STUDY_CONDITIONS = ("teleoperation", "joystick", "gaze", "joystick+gaze", "policy-blend")
#: The training users of the gaze model are drawn from this offset of the master seed.
TRAIN_SEED_OFFSET = 10_000
#: Each evaluated user's calibration trials (trust in gaze) are seeded from (seed, user, this).
CALIBRATION_SEED_KEY = 0xCA1
#: Trust in gaze: ``checked`` (the calibrated weight and the online joystick check of
#: :mod:`gazeassist.intent.fusion`), ``calibrated`` (the fusion weight of gaze fitted per
#: user on their calibration trials, :mod:`gazeassist.intent.gaze_trust`) or ``none`` (weight 1).
TRUST_MODES = ("checked", "calibrated", "none")
#: Starting weight π of the gaze-informed model in the joystick check (``trust = checked``).
#: Chosen on design data only (seeds 777 and 778 taskstate, 777 glance; 8 users x 4
#: teleoperation trials each at informativeness 0, 0.25, 0.5 and 1, the model trained at 1,
#: the weight calibrated on 2 trials and scored on the other 2; :mod:`gazeassist.study.trust_design`)
#: by the rule fixed before
#: looking: the largest prior whose worst mean harm (fused − joystick log-loss integral)
#: stays within half the no-harm bound. Worst harm per prior 0.1/0.2/0.3/0.4/0.5: +0.009,
#: +0.019, +0.030, +0.042, +0.054 nats; the gain at informativeness 1 grows with it (0.2:
#: −0.07 to −0.12 nats). A prior fitted per user on the 2 calibration trials overfitted
#: (harm up to +0.084).
JOYSTICK_CHECK_PRIOR = 0.2
#: The mismatch control's promise: fused is never worse than the joystick alone by more
#: than this, in nats of log-loss integral (mean over users, teleoperation trials).
NO_HARM_NATS = 0.05
#: Gaze goal models by name.
GAZE_MODELS = ("constant", "hmm", "duration")
#: Metrics tested by H1/H2 (both progress measures).
HYPOTHESIS_METRICS = ("log_loss_integral_time", "log_loss_integral_distance")


@dataclass(frozen=True)
class GoalStudyConfig:
    """A goal-assistance study.

    Attributes
    ----------
    n_users: simulated participants evaluated.
    n_trials: trials per user and condition.
    conditions: condition names (teleoperation and :data:`GOAL_CONDITIONS`).
    gaze_informativeness: every user's ``goal_informativeness`` (1 thesis level, 0 uninformative).
    scenario: shipped scenario name or TOML path.
    seed: master seed (users, sessions, trial seeds).
    gaze_model: ``constant``, ``hmm`` or ``duration``; fitted on held-out users.
    n_train_users, n_train_trials: the gaze model's training population (teleoperation).
    trial_files: write each trial's canonical files and belief tables (needs an output folder).
    gaze_generator: the simulated gaze generator of every user (training and evaluated;
        :mod:`gazeassist.sim.gaze_generators`); recorded as ``config.gaze_generator``.
    trust: ``checked`` (default: the calibrated weight below, and the fused belief checked
        online against the joystick's next evidence, :class:`~gazeassist.intent.fusion.JoystickCheck`
        starting at :data:`JOYSTICK_CHECK_PRIOR`), ``calibrated`` (each evaluated user's gaze
        fusion weight is fitted on ``n_calibration_trials`` teleoperation trials of their own,
        seeded apart from the study's) or ``none`` (the exact rule, weight 1). The fused belief
        with weight 1 is reported beside it either way (``fused_uncal_*``), and with
        ``checked`` the calibrated weight without the check too (``fused_nocheck_*``).
    mismatch: informativeness levels of the mismatch control: the gaze model trained at
        ``gaze_informativeness`` is tested on users at each level (``mismatch.<level>``
        of metrics.json).
    mismatch_conditions: the conditions the mismatch control runs (empty: ``conditions``).
    """

    n_users: int = 4
    n_trials: int = 2
    conditions: tuple[str, ...] = GOAL_STUDY_CONDITIONS
    gaze_informativeness: float = 1.0
    scenario: str = "default"
    seed: int = 0
    gaze_model: str = "constant"
    n_train_users: int = 4
    n_train_trials: int = 2
    trial_files: bool = False
    gaze_generator: str = DEFAULT_GAZE_GENERATOR
    trust: str = "checked"
    n_calibration_trials: int = 2
    mismatch: tuple[float, ...] = ()
    mismatch_conditions: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.n_users < 1 or self.n_trials < 1:
            raise GazeassistError(f"need at least one user and one trial, got {self.n_users} x {self.n_trials}", column="users")
        if not self.conditions:
            raise GazeassistError("need at least one condition", column="conditions")
        known = ("teleoperation", *GOAL_CONDITIONS, AGNOSTIC_CONDITION)
        bad = [c for c in self.conditions if c not in known]
        if bad:
            raise GazeassistError(f"unknown condition(s) {bad} (known: {', '.join(known)})", column="conditions")
        if len(set(self.conditions)) != len(self.conditions):
            raise GazeassistError(f"conditions repeat: {list(self.conditions)}", column="conditions")
        if not 0.0 <= float(self.gaze_informativeness) <= 1.0:
            raise GazeassistError(f"gaze informativeness must be in [0, 1], got {self.gaze_informativeness}",
                                  column="gaze-informativeness")
        if self.gaze_model not in GAZE_MODELS:
            raise GazeassistError(f"unknown gaze model '{self.gaze_model}' (choose {', '.join(GAZE_MODELS)})",
                                  column="gaze-model")
        if self.n_train_users < 1 or self.n_train_trials < 1:
            raise GazeassistError("the gaze model needs at least one training user and trial", column="train-users")
        check_gaze_generator(self.gaze_generator)
        if self.trust not in TRUST_MODES:
            raise GazeassistError(f"unknown trust '{self.trust}' (choose {', '.join(TRUST_MODES)})", column="trust")
        if self.trust != "none" and self.n_calibration_trials < 1:
            raise GazeassistError("calibrated trust needs at least one calibration trial", column="calibration-trials")
        if any(not 0.0 <= float(x) <= 1.0 for x in self.mismatch):
            raise GazeassistError(f"mismatch levels must be in [0, 1], got {list(self.mismatch)}", column="mismatch")


@dataclass(frozen=True)
class GoalTrialTask:
    """One trial to run: everything a worker needs (picklable)."""

    index: int
    user: object
    tracker: object
    seed: int
    scenario: str
    condition: str
    trial_id: str
    user_index: int
    trial_index: int
    order_index: int
    gaze_model: object = None
    out_dir: str | None = None
    keep_fixations: bool = False
    fusion_params: dict | None = None  # the fused belief's FusedGoalBelief keywords (None: the exact rule)
    keep_beliefs: bool = False  # return the per-step beliefs (calibration trials)


@dataclass
class GoalTrialOutcome:
    """What a worker returns for one trial."""

    index: int
    row: dict
    curves: dict  # belief name -> curve name -> (len(PROGRESS_GRID),)
    path_xy_m: np.ndarray  # (k, 2) fork-tip path, subsampled
    goals_xy_m: dict
    gaze_trial: object = None  # GazeGoalTrial (training tasks only)
    trust_sample: object = None  # TrustSample (calibration tasks only)


def _with_informativeness(user, lam: float, generator: str = DEFAULT_GAZE_GENERATOR):
    return replace(user, gaze=replace(user.gaze, goal_informativeness=float(lam)), gaze_generator=generator)


def counterbalanced(conditions: Sequence[str], user_index: int) -> list[str]:
    """Condition order of one user: the list rotated by the user's index (a cyclic Latin square)."""
    c = list(conditions)
    k = user_index % len(c)
    return c[k:] + c[:k]


def goal_study_plan(config: GoalStudyConfig, *, gaze_model=None, out_dir: str | Path | None = None,
                    fusion_params: dict[int, dict] | None = None) -> list[GoalTrialTask]:
    """Every trial of the study, in the order a real study would run them (``fusion_params``:
    user index -> the fused belief's keywords, i.e. the user's trust in gaze)."""
    from gazeassist.study.runner import StudyConfig, study_plan

    base = study_plan(StudyConfig(n_users=config.n_users, n_trials=config.n_trials, conditions=("teleoperation",),
                                  scenario=config.scenario, seed=config.seed, analyse=False))
    tasks = []
    by_user: dict[int, list] = {}
    for ui, user, tracker, ti, seed, _ in base:
        by_user.setdefault(ui, []).append((user, tracker, ti, seed))
    for ui in sorted(by_user):
        for oi, cond in enumerate(counterbalanced(config.conditions, ui)):
            for user, tracker, ti, seed in by_user[ui]:
                tasks.append(GoalTrialTask(
                    index=len(tasks), user=_with_informativeness(user, config.gaze_informativeness, config.gaze_generator),
                    tracker=tracker,
                    seed=int(seed), scenario=config.scenario, condition=cond,
                    trial_id=f"{user.user_id}_trial{ti}_{cond}", user_index=ui, trial_index=ti, order_index=oi,
                    gaze_model=gaze_model, out_dir=str(out_dir) if out_dir is not None and config.trial_files else None,
                    fusion_params=None if fusion_params is None else dict(fusion_params[ui])))
    return tasks


def calibration_plan(config: GoalStudyConfig, *, gaze_model) -> list[GoalTrialTask]:
    """Each evaluated user's calibration trials (teleoperation, goal known), seeded apart from the study's."""
    from gazeassist.study.runner import StudyConfig, study_plan

    base = study_plan(StudyConfig(n_users=config.n_users, n_trials=1, conditions=("teleoperation",),
                                  scenario=config.scenario, seed=config.seed, analyse=False))
    tasks = []
    for ui, user, tracker, _ti, _seed, _ in base:
        seeds = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(ui), CALIBRATION_SEED_KEY])) \
            .integers(0, 2**31 - 1, size=config.n_calibration_trials)
        for ci, cs in enumerate(seeds):
            tasks.append(GoalTrialTask(
                index=len(tasks), user=_with_informativeness(user, config.gaze_informativeness, config.gaze_generator),
                tracker=tracker, seed=int(cs), scenario=config.scenario, condition="teleoperation",
                trial_id=f"calib_{user.user_id}_trial{ci}", user_index=ui, trial_index=ci, order_index=-1,
                gaze_model=gaze_model, keep_beliefs=True))
    return tasks


def training_plan(config: GoalStudyConfig) -> list[GoalTrialTask]:
    """Teleoperation trials of the gaze model's training users (other people than the evaluated ones)."""
    from gazeassist.study.runner import StudyConfig, study_plan

    base = study_plan(StudyConfig(n_users=config.n_train_users, n_trials=config.n_train_trials,
                                  conditions=("teleoperation",), scenario=config.scenario,
                                  seed=config.seed + TRAIN_SEED_OFFSET, analyse=False))
    return [GoalTrialTask(index=k, user=replace(_with_informativeness(user, config.gaze_informativeness, config.gaze_generator),
                                                user_id=f"train_{user.user_id}"),
                          tracker=tracker, seed=int(seed), scenario=config.scenario, condition="teleoperation",
                          trial_id=f"train_{user.user_id}_trial{ti}", user_index=ui, trial_index=ti, order_index=0,
                          keep_fixations=True)
            for k, (ui, user, tracker, ti, seed, _) in enumerate(base)]


# ---------------------------------------------------------------------------- one trial
def _policy(condition: str, gaze_model, fusion_params=None):
    from gazeassist.sim.trial import TeleopPolicy

    if condition == "teleoperation":
        return TeleopPolicy()
    if condition == AGNOSTIC_CONDITION:
        from gazeassist.study.agnostic_policy import GoalAgnosticPolicy

        return GoalAgnosticPolicy()
    params = {} if fusion_params is None else {"fusion_params": dict(fusion_params)}
    return goal_policy_factory(condition, gaze_model=gaze_model, **params)()


def _gaze_last_s(log: TrackerLog) -> np.ndarray:
    """(T,) end of the latest fixation the tracker had pushed by each step (NaN: none yet).

    A fixation is pushed once a later sample closes it and that sample is older than the
    tracker's latency; its end time plus the latency is the earliest step that can have it
    (an approximation by at most a sample and a step, used only for the weight-1 fused
    belief reported beside the calibrated one and for calibration).
    """
    from gazeassist.study.goal_beliefs import GAZE_LATENCY_S

    t = np.asarray(log.times_s, dtype=float)
    ends = np.sort(np.array([f["end_s"] for f in log.fixations], dtype=float))
    k = np.searchsorted(ends + GAZE_LATENCY_S, t, side="right")
    out = np.full(len(t), np.nan)
    has = k > 0
    out[has] = ends[k[has] - 1]
    return out


def _goal_glance_share(result) -> float:
    """Share of the trial's true morsel fixations that were on the wanted goal (NaN: none)."""
    f = getattr(result, "fixations_truth", None)
    if f is None or not len(f) or "target" not in f:
        return float("nan")
    m = f[f["target"].astype(str).str.startswith("morsel_")]
    return float((m["target"] == result.info["goal"]).mean()) if len(m) else float("nan")


def trial_outcome(result, condition: str, *, gaze_model=None, online: TrackerLog | None = None,
                  keep_fixations: bool = False, fusion_params=None) -> tuple[dict, dict, TrackerLog]:
    """Metrics row and progress curves of one trial, from beliefs replayed on its logs.

    ``fusion_params`` are the fused belief's :class:`~gazeassist.intent.fusion.FusedGoalBelief`
    keywords (the study's trust: ``weights``, ``joystick_check``); the weight-1 fused belief
    is scored beside it as ``fused_uncal_*``, and with a joystick check the same weights
    without it as ``fused_nocheck_*``.
    """
    info = result.info
    from gazeassist.loop import LoopConfig

    config = LoopConfig() if fusion_params is None else LoopConfig(fusion_params=dict(fusion_params))
    log = replay_trial(result, sources=("joystick", "gaze"), gaze_model=gaze_model, config=config)
    rows = control_steps(result.joystick, result.robot)
    goals = result.goals
    t = np.asarray(log.times_s, dtype=float)
    wanted = wanted_goal(t, info["goal"], info.get("goal_changes", []))
    pos = result.robot.ee_pos_m[rows]
    final_m = goals.by_name(info["final_goal"]).positions_m[0]
    js = result.joystick
    u = np.array([user_twist((js.axis_0[k], js.axis_1[k]), int(js.mode[k]), result.robot.ee_quat_xyzw[k]) for k in rows]) \
        if len(rows) else np.zeros((0, 6))
    row = {
        "trial_id": info["trial_id"], "user_id": info["user"]["user_id"], "condition": condition, "seed": info["seed"],
        "goal": info["goal"], "final_goal": info["final_goal"], "goal_changed": info["goal"] != info["final_goal"],
        "gaze_informativeness": info["user"]["gaze"].get("goal_informativeness", 1.0),
        "success": bool(info["success"]), "gave_up": bool(info["gave_up"]),
        "completion_time_s": info["completion_time_s"], "n_mode_switches": info["n_mode_switches"],
        "collision_steps": info["collision_steps"], "n_steps": int(len(rows)),
        "n_fixations_streamed": len(log.fixations),
        # simulator truth, for reporting only (the sweep's x axis): the wanted goal's share
        # of the planned fixations on morsels
        "goal_glance_share": _goal_glance_share(result),
    }
    row.update(task_metrics(js, result.robot, u, len(rows)))
    curves: dict = {}
    for name in BELIEF_NAMES:
        p = np.asarray(log.beliefs[name], dtype=float).reshape(-1, len(goals))
        if not len(p):
            continue
        scal, cur = prediction_metrics(t, p, goals.names, wanted, pos, final_m)
        row.update({f"{name}_{k}": v for k, v in scal.items()})
        curves[name] = cur
    if len(t):
        from gazeassist.intent.fusion import FusedGoalBelief

        pg = np.asarray(log.beliefs["gaze"], dtype=float).reshape(-1, len(goals))
        pj = np.asarray(log.beliefs["joystick"], dtype=float).reshape(-1, len(goals))
        beside = {"fused_uncal": {}}
        if fusion_params and fusion_params.get("joystick_check") is not None:
            beside["fused_nocheck"] = {k: v for k, v in fusion_params.items() if k != "joystick_check"}
        for prefix, params in beside.items():
            p_b = FusedGoalBelief(len(goals), **params).run(t, pg, _gaze_last_s(log), pj)
            scal, _ = prediction_metrics(t, p_b, goals.names, wanted, pos, final_m)
            row.update({f"{prefix}_{k}": v for k, v in scal.items()})
    params = fusion_params or {}
    row["gaze_weight"] = float(params.get("weights", (1.0, 1.0))[0])
    row["trust_check_prior"] = params.get("joystick_check")
    own = OWN_BELIEF.get(condition, "joystick")
    row["belief"] = own
    for k in list(row):
        if k.startswith(own + "_"):
            row[k[len(own) + 1:]] = row[k]
    if online is not None:
        diffs = [float(np.max(np.abs(np.asarray(online.beliefs[n]) - np.asarray(log.beliefs[n]))))
                 for n in BELIEF_NAMES if len(online.beliefs[n]) == len(log.beliefs[n]) and len(log.beliefs[n])]
        same_len = all(len(online.beliefs[n]) == len(log.beliefs[n]) for n in BELIEF_NAMES)
        row["online_offline_max_diff"] = max(diffs) if diffs and same_len else float("inf")
    return row, curves, log


def run_goal_trial(task: GoalTrialTask) -> GoalTrialOutcome:
    """Run one trial, replay its beliefs and compute its metrics (a worker's whole job)."""
    import warnings

    from gazeassist.base.errors import DataWarning
    from gazeassist.sim.trial import TrialConfig, run_trial

    policy = _policy(task.condition, task.gaze_model, task.fusion_params)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        result = run_trial(TrialConfig(user=task.user, tracker=task.tracker, seed=task.seed, scenario=task.scenario,
                                       trial_id=task.trial_id), policy=policy)
        online = policy.belief_log if hasattr(policy, "belief_log") else None
        row, curves, log = trial_outcome(result, task.condition, gaze_model=task.gaze_model, online=online,
                                         fusion_params=task.fusion_params)
    row.update({"user_index": task.user_index, "trial_index": task.trial_index, "order_index": task.order_index})
    if task.out_dir is not None:
        folder = result.save(Path(task.out_dir) / "trials" / task.trial_id)
        for name in BELIEF_NAMES:
            log.frame(name).to_csv(folder / f"belief_{name}.csv", index=False)
    path = result.robot.ee_pos_m[:, :2][:: max(1, len(result.robot.timestamp_s) // 300)]
    goals_xy = {g.name: g.positions_m[0, :2].tolist() for g in result.goals}
    gaze_trial = None
    if task.keep_fixations:
        names = list(result.info.get("keypoint_names") or [])
        from gazeassist.study.goal_beliefs import _keypoint_names

        gaze_trial = as_gaze_goal_trial(result, log, names or _keypoint_names(result), user_id=task.user.user_id)
    trust_sample = None
    if task.keep_beliefs and len(log.times_s):
        from gazeassist.intent.gaze_trust import TrustSample

        t = np.asarray(log.times_s, dtype=float)
        names = list(result.goals.names)
        wanted = wanted_goal(t, result.info["goal"], result.info.get("goal_changes", []))
        trust_sample = TrustSample(t, np.asarray(log.beliefs["gaze"], dtype=float).reshape(len(t), -1), _gaze_last_s(log),
                                   np.asarray(log.beliefs["joystick"], dtype=float).reshape(len(t), -1),
                                   np.array([names.index(w) for w in wanted]))
    return GoalTrialOutcome(task.index, row, curves, np.asarray(path), goals_xy, gaze_trial, trust_sample)


def fit_gaze_model(kind: str, trials: list):
    """Fit a gaze goal model of ``kind`` on GazeGoalTrials (the training users')."""
    from gazeassist.intent.gaze_constant import ConstantGazeGoalModel

    if kind == "constant":
        return ConstantGazeGoalModel().fit(trials)
    if kind == "hmm":
        from gazeassist.intent.gaze_hmm import HMMGazeGoalModel

        return HMMGazeGoalModel().fit(trials)
    from gazeassist.intent.gaze_duration import DurationGazeGoalModel

    return DurationGazeGoalModel().fit(trials)


@dataclass
class GoalStudyResult:
    """Everything a goal study produced."""

    config: GoalStudyConfig
    table: pd.DataFrame
    curves: list[dict]
    paths: list[np.ndarray]
    goals_xy: list[dict]
    summary: dict
    hypotheses: dict
    gaze_model_info: dict
    notes: list[str] = field(default_factory=list)
    wall_time_s: float = float("nan")
    sweep: pd.DataFrame | None = None
    control: "GoalStudyResult | None" = None
    mismatch: dict = field(default_factory=dict)  # level -> GoalStudyResult (model trained at the study's level)
    trust_info: dict = field(default_factory=dict)
    preregistration: dict | None = None

    def metrics(self) -> dict:
        """The ``metrics.json`` content (with the uninformative control's, when it ran)."""
        d = {"design": "goal", "config": {**asdict(self.config), "conditions": list(self.config.conditions)},
             "conditions": self.summary, "hypotheses": self.hypotheses, "gaze_model": self.gaze_model_info,
             "notes": self.notes, "wall_time_s": self.wall_time_s,
             "sweep": None if self.sweep is None else self.sweep.to_dict(orient="records"),
             "trust": self.trust_info, "no_harm": no_harm(self.table)}
        if self.preregistration is not None:
            d["preregistration"] = self.preregistration
        if self.mismatch:
            d["mismatch"] = {f"{lvl:g}": {"gaze_informativeness": float(lvl), "trained_at": self.config.gaze_informativeness,
                                          "conditions": m.summary, "hypotheses": m.hypotheses, "trust": m.trust_info,
                                          "no_harm": no_harm(m.table), "notes": m.notes}
                             for lvl, m in self.mismatch.items()}
        if self.control is not None:
            c = self.control
            d["control"] = {"gaze_informativeness": c.config.gaze_informativeness, "conditions": c.summary,
                            "hypotheses": c.hypotheses, "gaze_model": c.gaze_model_info, "notes": c.notes,
                            "gaze_brings_no_gain": no_gain(c.hypotheses)}
        return d

    def save(self, out: str | Path) -> Path:
        """Write ``metrics.json`` and ``trials.csv`` (the report is :func:`gazeassist.report.html.write_goal_report`)."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.table.to_csv(out / "trials.csv", index=False)
        if self.control is not None:
            self.control.table.to_csv(out / "trials_control.csv", index=False)
        for lvl, m in self.mismatch.items():
            m.table.to_csv(out / f"trials_mismatch_{lvl:g}.csv", index=False)
        write_text_atomic(out / "metrics.json", json.dumps(self.metrics(), indent=2, default=json_default))
        if self.sweep is not None:
            self.sweep.to_csv(out / "sweep.csv", index=False)
        return out


def no_harm(table: pd.DataFrame, *, metric: str = "log_loss_integral_time") -> dict:
    """The do-no-harm check on teleoperation trials (offline beliefs, same trials for all):
    mean over users of fused − joystick log-loss integral against :data:`NO_HARM_NATS`, for
    the study's trust (``trusted``: the ``fused_`` belief), the calibrated weight without the
    joystick check (``weight_only``, trust = checked) and the exact rule (``uncalibrated``)."""
    t = table[table["condition"] == "teleoperation"] if "condition" in table else table
    out: dict = {"threshold_nats": NO_HARM_NATS, "metric": metric}
    if not len(t) or f"joystick_{metric}" not in t:
        return out
    per_user = t.groupby("user_id")
    for name, col in (("trusted", f"fused_{metric}"), ("weight_only", f"fused_nocheck_{metric}"),
                      ("uncalibrated", f"fused_uncal_{metric}")):
        if col not in t:
            continue
        d = (per_user[col].mean() - per_user[f"joystick_{metric}"].mean()).to_numpy(dtype=float)
        out[name] = {"fused_minus_joystick": float(np.mean(d)), "worst_user": float(np.max(d)), "n_users": int(len(d)),
                     "holds": bool(np.mean(d) <= NO_HARM_NATS)}
    return out


def no_gain(hyps: dict) -> bool:
    """True when no gaze-based belief is significantly better than the joystick's (H1 and H2 and fused < joystick all fail)."""
    for k, v in hyps.items():
        if k.startswith("H1") and v["holds"]:
            return False
        if k.startswith("H2") and (v["holds"] or v["vs_joystick"]["holds"]):
            return False
    return True


def summarize_goal_study(table: pd.DataFrame) -> dict:
    """Per condition: means of the metrics (completion time over successful trials)."""
    out = {}
    for cond, g in table.groupby("condition", sort=False):
        ok = g[g["success"]]
        d = {"n_trials": int(len(g)), "n_users": int(g["user_id"].nunique()), "belief": str(g["belief"].iloc[0]),
             "success_rate": float(g["success"].mean()),
             "completion_time_s_mean": float(ok["completion_time_s"].mean()) if len(ok) else float("nan"),
             "completion_time_s_median": float(ok["completion_time_s"].median()) if len(ok) else float("nan")}
        for col in ("log_loss_integral_time", "log_loss_integral_distance", "input_time_s", "n_mode_switches",
                    "path_length_m", "disagreement", "true_goal_leads_s", "top_accuracy_10_time",
                    "top_accuracy_25_time", "top_accuracy_50_time", "top_accuracy_75_time",
                    "top_accuracy_25_distance", "top_accuracy_50_distance"):
            if col in g:
                d[col] = float(pd.to_numeric(g[col], errors="coerce").mean())
        if "gaze_weight" in g:
            d["gaze_weight_mean"] = float(g["gaze_weight"].mean())
        for b in (*BELIEF_NAMES, "fused_nocheck", "fused_uncal"):
            for m in HYPOTHESIS_METRICS:
                if f"{b}_{m}" in g:
                    d[f"{b}_{m}"] = float(g[f"{b}_{m}"].mean())
        out[str(cond)] = d
    return out


def study_hypotheses(table: pd.DataFrame, *, seed: int = 0) -> dict:
    """H1/H2 across conditions (each acting on its own belief) and on teleoperation trials (offline beliefs)."""
    out: dict = {}
    for m in HYPOTHESIS_METRICS:
        h = hypotheses(table, metric=m, seed=seed)
        for k, v in h.items():
            out[k if m == HYPOTHESIS_METRICS[0] else f"{k}_distance"] = {**v, "comparison": "across conditions", "metric": m}
        if "teleoperation" in set(table["condition"]):
            long = sources_as_conditions(table, "teleoperation", {"joystick": "joystick_", "gaze": "gaze_", "joystick+gaze": "fused_"}, m)
            h = hypotheses(long, metric=m, seed=seed)
            suffix = "" if m == HYPOTHESIS_METRICS[0] else "_distance"
            for k, v in h.items():
                out[f"{k}_teleoperation{suffix}"] = {**v, "comparison": "beliefs on teleoperation trials", "metric": m}
    conds = set(table["condition"])
    if AGNOSTIC_CONDITION in conds:
        from gazeassist.study.stats import paired_comparison, per_user

        ok = table[table["success"].astype(bool)]
        for c in ("joystick+gaze", "joystick", "gaze"):
            if c in conds:
                r = paired_comparison(per_user(ok, "completion_time_s", c), per_user(ok, "completion_time_s", AGNOSTIC_CONDITION),
                                      seed=seed)
                out[f"H3_{c}_vs_goal-agnostic"] = {**r, "comparison": f"{c} vs goal-agnostic assistance (goal inference's own gain)",
                                                    "metric": "completion_time_s", "vs_joystick": r}
    return out


def goal_study_trial_count(config: GoalStudyConfig, *, trained: bool = True) -> int:
    """How many simulated trials :func:`run_goal_study` runs for ``config`` (progress totals).

    ``trained``: the gaze model is fitted here on the training users (False when one is given,
    as the mismatch levels are). Counts training, calibration (calibrated trust), the study's
    trials and every mismatch level's calibration and trials.
    """
    def one(cfg: GoalStudyConfig, conditions: Sequence[str]) -> int:
        cal = cfg.n_users * cfg.n_calibration_trials if cfg.trust != "none" else 0
        return cal + cfg.n_users * cfg.n_trials * len(conditions)

    n = (config.n_train_users * config.n_train_trials if trained else 0) + one(config, config.conditions)
    return n + len(config.mismatch) * one(config, tuple(config.mismatch_conditions) or config.conditions)


def run_goal_study(config: GoalStudyConfig, *, out: str | Path | None = None, workers: int = 1,
                   dask_address: str | None = None, gaze_model=None,
                   on_trial: Callable[[int, int, str], None] | None = None) -> GoalStudyResult:
    """Train the gaze model on held-out users, run every trial, compute metrics and H1/H2.

    Parameters
    ----------
    config: the study.
    out: output folder for per-trial files (with ``config.trial_files``).
    workers: local processes (1 = serial).
    dask_address: a Dask scheduler address (``tcp://host:8786``); overrides ``workers``.
    gaze_model: a fitted gaze goal model to use instead of training one.
    on_trial: progress ``(done, total, description)``.
    """
    t_start = time.perf_counter()
    notes: list[str] = []
    train_tasks = [] if gaze_model is not None else training_plan(config)
    eval_tasks_n = config.n_users * config.n_trials * len(config.conditions)
    total = len(train_tasks) + eval_tasks_n + (config.n_users * config.n_calibration_trials if config.trust != "none" else 0)
    done = [0]

    def tick(desc: str) -> Callable:
        def f(k, n, res):
            done[0] += 1
            if on_trial is not None:
                r = res.row
                on_trial(done[0], total, f"{desc}: {r['trial_id']} {'ok' if r['success'] else 'fail'}"
                                           f" in {r['completion_time_s'] or float('nan'):.1f} s")
        return f

    if gaze_model is None:
        train = run_tasks(run_goal_trial, train_tasks, workers=workers, dask_address=dask_address, on_done=tick("training"))
        trials = [o.gaze_trial for o in train if o.gaze_trial is not None and len(o.gaze_trial.fixations)]
        gaze_model = fit_gaze_model(config.gaze_model, trials)
        info = {"kind": config.gaze_model, "trained_on": f"{len(trials)} teleoperation trials of {config.n_train_users} "
                f"users drawn from seed {config.seed + TRAIN_SEED_OFFSET} (not the evaluated users)",
                "params": gaze_model.get_params()}
        if config.gaze_model == "constant":
            info["alpha"] = float(gaze_model.alpha_)
        else:
            info["n_states"] = int(gaze_model.n_states_)
            info["evidence_weight"] = float(gaze_model.evidence_weight_)
    else:
        info = {"kind": type(gaze_model).__name__, "trained_on": "given", "params": gaze_model.get_params()}
    fusion_params = None
    trust_info: dict = {"mode": config.trust}
    if config.trust != "none":
        from gazeassist.intent.gaze_trust import fit_gaze_weight

        cal = run_tasks(run_goal_trial, calibration_plan(config, gaze_model=gaze_model), workers=workers,
                        dask_address=dask_address, on_done=tick("calibration"))
        by_user: dict[int, list] = {}
        for task_out, task in zip(cal, calibration_plan(config, gaze_model=None)):
            if task_out.trust_sample is not None:
                by_user.setdefault(task.user_index, []).append(task_out.trust_sample)
        weights = {}
        tables = {}
        for ui in range(config.n_users):
            w, tab = fit_gaze_weight(by_user.get(ui, [])) if by_user.get(ui) else (1.0, {})
            weights[ui], tables[ui] = w, tab
        trust_info.update({"n_calibration_trials": config.n_calibration_trials,
                           "gaze_weight_per_user": [weights[u] for u in range(config.n_users)],
                           "gaze_weight_mean": float(np.mean(list(weights.values())))})
        check = {"joystick_check": JOYSTICK_CHECK_PRIOR} if config.trust == "checked" else {}
        if check:
            trust_info["joystick_check_prior"] = JOYSTICK_CHECK_PRIOR
        fusion_params = {ui: {"weights": (float(w), 1.0), **check} for ui, w in weights.items()}
    tasks = goal_study_plan(config, gaze_model=gaze_model, out_dir=out, fusion_params=fusion_params)
    res = run_tasks(run_goal_trial, tasks, workers=workers, dask_address=dask_address, on_done=tick("study"))
    table = pd.DataFrame([o.row for o in res])
    diffs = table.get("online_offline_max_diff")
    if diffs is not None and diffs.notna().any():
        worst = float(diffs.max())
        if worst > 1e-9:
            notes.append(f"online and replayed beliefs differ by up to {worst:.3g} (should be identical)")
    summary = summarize_goal_study(table)
    hyp = study_hypotheses(table, seed=config.seed)
    result = GoalStudyResult(config, table, [o.curves for o in res], [o.path_xy_m for o in res], [o.goals_xy_m for o in res],
                             summary, hyp, info, notes, time.perf_counter() - t_start, trust_info=trust_info)
    for lvl in config.mismatch:
        # the model trained at the study's level, tested on users at this level (calibration at theirs)
        m = run_goal_study(replace(config, gaze_informativeness=float(lvl), mismatch=(), trial_files=False,
                                   conditions=tuple(config.mismatch_conditions) or config.conditions),
                           workers=workers, dask_address=dask_address, gaze_model=gaze_model, on_trial=on_trial)
        m.gaze_model_info = {**info, "tested_at": float(lvl)}
        result.mismatch[float(lvl)] = m
    result.wall_time_s = time.perf_counter() - t_start
    return result


def informativeness_sweep(config: GoalStudyConfig, levels: Sequence[float], *, workers: int = 1,
                          dask_address: str | None = None,
                          on_trial: Callable[[int, int, str], None] | None = None) -> pd.DataFrame:
    """Log-loss integrals of each belief vs gaze informativeness, on teleoperation trials.

    At each level the gaze model is re-fitted on the training users at that level; the
    evaluated users are the study's. One row per (level, belief, metric) with the mean over
    users of the per-user mean integral, its percentile-bootstrap 95 % interval
    (``ci95_low``, ``ci95_high``), the s.d. over users and n.
    """
    from scipy import stats
    rows = []
    for lam in levels:
        cfg = replace(config, gaze_informativeness=float(lam), conditions=("teleoperation",), trial_files=False)
        r = run_goal_study(cfg, workers=workers, dask_address=dask_address, on_trial=on_trial)
        t = r.table
        for b in (*BELIEF_NAMES, "fused_uncal"):
            for m in HYPOTHESIS_METRICS:
                per_user = t.groupby("user_id")[f"{b}_{m}"].mean()
                v = per_user.to_numpy(dtype=float)
                lo = hi = float(v.mean())
                if len(v) >= 3 and np.ptp(v) > 0:
                    try:
                        ci = stats.bootstrap((v,), np.mean, n_resamples=2000, method="percentile",
                                             rng=np.random.default_rng(config.seed)).confidence_interval
                    except TypeError:  # scipy < 1.15
                        ci = stats.bootstrap((v,), np.mean, n_resamples=2000, method="percentile",
                                             random_state=np.random.default_rng(config.seed)).confidence_interval
                    lo, hi = float(ci.low), float(ci.high)
                rows.append({"gaze_informativeness": float(lam), "belief": b, "metric": m,
                             "gaze_generator": config.gaze_generator,
                             "goal_glance_share": float(pd.to_numeric(t["goal_glance_share"], errors="coerce").mean()),
                             "mean": float(v.mean()), "ci95_low": lo, "ci95_high": hi,
                             "sd": float(per_user.std(ddof=1)) if len(per_user) > 1 else 0.0,
                             "n_users": int(len(per_user)), "n_trials": int(len(t)),
                             "alpha": r.gaze_model_info.get("alpha")})
    return pd.DataFrame(rows)


def default_workers() -> int:
    """Local worker processes by default: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)
