"""The simulated obstacle study (seed Sec. 5.4.3): conditions x obstacle kinds x simulated users.

Design: within-subject and paired. Every user drives every condition on both obstacle
kinds; trial ``k`` of a user has the same seed (morsels, goal, head sway, gaze and tracker
randomness) in every condition and kind, so differences come from the policy and the kind.
The kinds share one scene: the precarious scenario's box, made ``safe`` or ``precarious``
(:func:`~gazeassist.sim.scenario.with_obstacle_kind`).

Population (:func:`sample_obstacle_user`): the goal study's users
(:func:`~gazeassist.sim.user.sample_user`) plus how they treat the obstacle: how carefully
and how widely they steer around it, and how they look at it. ``gaze_link`` sets the
simulated link between glances and precariousness: ``linked`` (only a precarious obstacle
draws worried glances when close, the seed's hypothesis) or ``unrelated`` (closeness alone
draws them, whatever the kind: the informative signal removed, so gaze-based updates must
bring no gain over distance-based ones). About one user in six never looks at the
obstacle at all. The simulator's glance rule (a choice weight among off-tool targets
while the arm's clearance is below the user's worry distance) is not the estimator's
windowed share.

Held out: the gaze score's baseline share and the learned score are fitted on *training*
users (other seeds, teleoperation trials on both kinds) and evaluated on the study's users.

Metrics per trial (:func:`obstacle_trial_metrics`): knock-over (precarious), collision steps,
obstacle contact, minimum arm-obstacle clearance, completion time, success, path length of
the fork tip, assistance-user disagreement. Paired statistics across users
(:mod:`gazeassist.study.stats`: one-sided Wilcoxon, bootstrap 95 % interval of the mean
per-user difference, rank-biserial effect).
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from gazeassist.base.atomic_files import write_text_atomic
from gazeassist.base.jsonable import json_default
from gazeassist.base.errors import GazeassistError
from gazeassist.intent.concern import LearnedConcern, WindowShareConcern
from gazeassist.sim.eyetracker import sample_tracker
from gazeassist.sim.scenario import OBSTACLE_KINDS, load_scenario, obstacle_name, with_obstacle_kind
from gazeassist.sim.trial import TrialConfig, run_trial
from gazeassist.sim.user import UserParams, sample_user
from gazeassist.study.execution import run_tasks
from gazeassist.study.obstacle_policies import GAZE_CONDITIONS, OBSTACLE_CONDITIONS, ObstacleAssistParams, ObstaclePolicy
from gazeassist.study.stats import paired_comparison

GAZE_LINKS = ("linked", "unrelated")
#: Scenes: ``single`` (one box per trial, made safe or precarious on paired seeds) or ``pair``
#: (a safe and a precarious box both near the fork's path in every trial; which is which drawn per trial).
SCENES = ("single", "pair")
#: The ``kind`` of every trial of the pair scene (both kinds in one trial).
PAIR_KIND = "pair"
#: Pair scene: a box's inner edge lies this far (U(low, high), m) to one side of the fork's
#: start (x = 0), one box on each side; the gap between them is the sum of the two.
PAIR_EDGE_RANGE_M = (0.0, 0.07)
#: Pair scene: each box's height, U(low, high) m (the shipped box: 0.14): a lower box lies
#: farther below the fork's start, so start clearances run from about 12 to 18 cm, some
#: outside the largest distance reference (15 cm).
PAIR_HEIGHT_RANGE_M = (0.08, 0.14)
#: Pair scene: the arm within this clearance of the *safe* box counts as time spent near it, m.
SAFE_NEAR_M = 0.08
#: Pair scene: the box on each side of the fork's start (:func:`pair_scenario` lists -x first).
PAIR_SIDE_BOX = {"-x": obstacle_name(0), "+x": obstacle_name(1)}
#: Conditions run by default (``learned`` is added when asked for).
DEFAULT_CONDITIONS = ("none", "fixed", "distance", "gaze")
#: Share of the population that never looks at the obstacle.
P_NEVER_LOOKS = 1.0 / 6.0


def sample_obstacle_user(rng: np.random.Generator, user_id: str, gaze_link: str) -> UserParams:
    """A participant of the obstacle study: a goal-study user plus obstacle steering and glances.

    The goal-study draws come first (so the same stream gives the same base user), then
    ``obstacle_care`` U(0.3, 1), ``obstacle_buffer_m`` U(0, 0.03), ``obstacle_lookahead_m``
    U(0.06, 0.14); gaze: worry weight U(0.8, 2.5) within a clearance U(0.10, 0.18) m, or no
    obstacle glances at all (probability :data:`P_NEVER_LOOKS`); ``obstacle_kind_link`` 1
    (``linked``) or 0 (``unrelated``).
    """
    if gaze_link not in GAZE_LINKS:
        raise GazeassistError(f"gaze_link must be one of {', '.join(GAZE_LINKS)}, got '{gaze_link}'", column="gaze_link")
    base = sample_user(rng, user_id)
    never = bool(rng.random() < P_NEVER_LOOKS)
    gaze = dataclasses.replace(
        base.gaze,
        obstacle_worry_weight=0.0 if never else float(rng.uniform(0.8, 2.5)),
        obstacle_weight=0.0 if never else base.gaze.obstacle_weight,
        obstacle_worry_clearance_m=float(rng.uniform(0.10, 0.18)),
        obstacle_kind_link=1.0 if gaze_link == "linked" else 0.0,
    )
    return dataclasses.replace(
        base, gaze=gaze,
        obstacle_care=float(rng.uniform(0.3, 1.0)),
        obstacle_buffer_m=float(rng.uniform(0.0, 0.03)),
        obstacle_lookahead_m=float(rng.uniform(0.06, 0.14)),
    )


@dataclass(frozen=True)
class ObstacleStudyConfig:
    """An obstacle study.

    Attributes
    ----------
    n_users, n_trials: simulated participants; trials per user, condition and kind.
    conditions: subset of :data:`~gazeassist.study.obstacle_policies.OBSTACLE_CONDITIONS`.
    kinds: obstacle kinds (``safe``, ``precarious``).
    gaze_link: ``linked`` or ``unrelated`` (see the module docstring).
    scenario: scene with an obstacle (shipped name or TOML path).
    seed: master seed (users, sessions and trial seeds derive from it).
    n_train_users, n_train_trials: held-out users that fit the gaze baseline and the learned score.
    params: the obstacle term's settings.
    hidden_margin_range_m: (low, high) the precarious obstacle's hidden knock-over margin,
        drawn per (user, trial) — the same in every condition and kind, so comparisons stay
        paired — around the fork's width (issue 19: a fixed 5 cm margin and a 4 cm fixed
        assistance margin set the ranking by construction; above ~6 cm the grown box
        reaches goals on the plate's near edge); ``None``: the scenario's own.
    obstacle_shift_range_m: (low, high) sideways (x) shift of the obstacle per (user,
        trial), m, so the start clearance varies (about 0.12 m at -0.08 to 0.2 m at +0.16:
        some starts lie outside the 15 cm distance reference) and so does the box's place
        relative to the fork's path; ``None``: none.
    scene: ``single`` (one box per trial, ``kinds`` on paired seeds) or ``pair`` (every
        trial has the scenario's box twice, one on each side of the fork's start, inner
        edges :data:`PAIR_EDGE_RANGE_M` from it, drawn per (user, trial) with which one is
        precarious; ``kinds`` is then ``("pair",)``): distance cannot tell which box matters.
    """

    n_users: int = 6
    n_trials: int = 1
    conditions: tuple[str, ...] = DEFAULT_CONDITIONS
    kinds: tuple[str, ...] = OBSTACLE_KINDS
    gaze_link: str = "linked"
    scenario: str = "precarious"
    seed: int = 0
    n_train_users: int = 3
    n_train_trials: int = 1
    params: ObstacleAssistParams = field(default_factory=ObstacleAssistParams)
    hidden_margin_range_m: tuple[float, float] | None = (0.015, 0.06)
    obstacle_shift_range_m: tuple[float, float] | None = (-0.08, 0.16)
    scene: str = "single"

    def __post_init__(self) -> None:
        if self.scene not in SCENES:
            raise GazeassistError(f"scene must be one of {', '.join(SCENES)}, got '{self.scene}'", column="scene")
        if self.scene == "pair":
            # every pair trial holds both kinds
            object.__setattr__(self, "kinds", (PAIR_KIND,))
        for name in ("hidden_margin_range_m", "obstacle_shift_range_m"):
            r = getattr(self, name)
            if r is not None and not (len(r) == 2 and float(r[0]) <= float(r[1])):
                raise GazeassistError(f"{name} must be (low, high) with low <= high, got {r}", column=name)
        if self.hidden_margin_range_m is not None and float(self.hidden_margin_range_m[0]) < 0:
            raise GazeassistError("hidden margins must be >= 0", column="hidden_margin_range_m")
        if self.n_users < 1 or self.n_trials < 1:
            raise GazeassistError("need at least one user and one trial", column="users")
        bad = [c for c in self.conditions if c not in OBSTACLE_CONDITIONS]
        if bad or not self.conditions:
            raise GazeassistError(f"unknown condition(s) {bad} (known: {', '.join(OBSTACLE_CONDITIONS)})", column="conditions")
        badk = [k for k in self.kinds if k not in (OBSTACLE_KINDS if self.scene == "single" else (PAIR_KIND,))]
        if badk or not self.kinds:
            raise GazeassistError(f"unknown obstacle kind(s) {badk} (known: {', '.join(OBSTACLE_KINDS)})", column="obstacle")
        if self.gaze_link not in GAZE_LINKS:
            raise GazeassistError(f"gaze_link must be one of {', '.join(GAZE_LINKS)}", column="gaze_link")


def _users(seed_seq: np.random.SeedSequence, n: int, n_trials: int, link: str, prefix: str):
    out = []
    for ui, seq in enumerate(seed_seq.spawn(n)):
        rng = np.random.default_rng(seq)
        user = sample_obstacle_user(rng, f"{prefix}{ui}", link)
        tracker = sample_tracker(rng)
        seeds = [int(s) for s in rng.integers(0, 2**31 - 1, size=n_trials)]
        out.append((user, tracker, seeds))
    return out


#: Key of the per-trial hidden draws' seed sequence (seed, user, trial, this).
HIDDEN_DRAW_KEY = 0x0B5


def hidden_draws(config: "ObstacleStudyConfig", user_index: int, trial_index: int) -> dict:
    """The trial's hidden knock-over margin (m) and obstacle shift (m): the same for every condition and kind.

    Pair scene (``config.scene == "pair"``), drawn after those (so the single scene's draws
    are unchanged): ``pair_edges_m`` (the inner edges' distances from x = 0 of the box on
    the -x and the +x side, m, :data:`PAIR_EDGE_RANGE_M`) and ``precarious_side``
    (``-x`` or ``+x``, a fair coin) and ``pair_heights_m`` (each box's height, m,
    :data:`PAIR_HEIGHT_RANGE_M`); the shift is not used there.
    """
    rng = np.random.default_rng(np.random.SeedSequence([int(config.seed), int(user_index), int(trial_index), HIDDEN_DRAW_KEY]))
    margin = None if config.hidden_margin_range_m is None else float(rng.uniform(*config.hidden_margin_range_m))
    shift = 0.0 if config.obstacle_shift_range_m is None else float(rng.uniform(*config.obstacle_shift_range_m))
    out = {"hidden_margin_m": margin, "obstacle_shift_m": shift}
    if config.scene == "pair":
        edges = rng.uniform(*PAIR_EDGE_RANGE_M, size=2)
        side = "-x" if rng.random() < 0.5 else "+x"
        heights = rng.uniform(*PAIR_HEIGHT_RANGE_M, size=2)
        out = {"hidden_margin_m": margin, "obstacle_shift_m": 0.0, "pair_edges_m": [float(edges[0]), float(edges[1])],
               "precarious_side": side, "pair_heights_m": [float(heights[0]), float(heights[1])]}
    return out


def trial_scenario(task: dict):
    """The scenario of one obstacle task: the kind, the drawn hidden margin and the shifted box
    (pair scene: :func:`pair_scenario`)."""
    sc = load_scenario(task["scenario"])
    if task["kind"] == PAIR_KIND:
        return pair_scenario(sc, task["pair_edges_m"], task["precarious_side"], task.get("hidden_margin_m"),
                             heights_m=task.get("pair_heights_m"))
    shift = float(task.get("obstacle_shift_m") or 0.0)
    if shift:
        sc = dataclasses.replace(sc, obstacle_center_m=np.asarray(sc.obstacle_center_m) + np.array([shift, 0.0, 0.0]))
    return with_obstacle_kind(sc, task["kind"], task.get("hidden_margin_m"))


def pair_scenario(sc, edges_m, precarious_side: str, hidden_margin_m: float | None, *, heights_m=None):
    """The two-box scene: the scenario's box twice, on the -x side (named ``obstacle``) and the +x
    side (``obstacle_2``) of the fork's start (x = 0), inner edges ``edges_m`` (m) from it, standing
    on the table with heights ``heights_m`` (m; ``None``: the scenario's); the box on
    ``precarious_side`` (``-x`` / ``+x``) is precarious with ``hidden_margin_m``, the other safe."""
    from gazeassist.sim.scenario import DEFAULT_HIDDEN_MARGIN_M, ObstacleBox, with_obstacles

    if not sc.has_obstacle:
        raise GazeassistError(f"scenario '{sc.name}' has no obstacle to make a pair of", file=sc.source, column="obstacle")
    if precarious_side not in PAIR_SIDE_BOX:
        raise GazeassistError(f"precarious_side must be -x or +x, got '{precarious_side}'", column="precarious_side")
    size = np.asarray(sc.obstacle_size_m, float)
    c = np.asarray(sc.obstacle_center_m, float)
    margin = float(hidden_margin_m if hidden_margin_m is not None else (sc.obstacle_hidden_margin_m or DEFAULT_HIDDEN_MARGIN_M))
    boxes = []
    heights = heights_m if heights_m is not None else (size[2], size[2])
    for side, edge, h in zip(PAIR_SIDE_BOX, edges_m, heights):  # -x first: named obstacle, then obstacle_2
        sign = -1.0 if side == "-x" else 1.0
        box_size = np.array([size[0], size[1], float(h)])
        # on the table (the scenario's box may float a little: its bottom stays where it is)
        bottom = c[2] - size[2] / 2
        centre = np.array([sign * (float(edge) + size[0] / 2), c[1], bottom + float(h) / 2])
        prec = side == precarious_side
        boxes.append(ObstacleBox("", centre, box_size, "precarious" if prec else "safe", margin if prec else 0.0))
    return with_obstacles(sc, boxes)


def _pair_boxes(sc) -> tuple[str, str]:
    """(precarious box name, safe box name) of a pair scene."""
    kinds = {b.name: b.kind for b in sc.obstacles}
    return next(n for n, k in kinds.items() if k == "precarious"), next(n for n, k in kinds.items() if k == "safe")


def pair_trial_metrics(result, log: pd.DataFrame, sc) -> dict:
    """The pair scene's own columns: the precarious box's knock-over and clearance, the safe box's
    clearance, time the arm spent within :data:`SAFE_NEAR_M` of it and its largest beta."""
    prec, safe = _pair_boxes(sc)
    per = {o["name"]: o for o in result.info.get("obstacles", [])}
    t = log["t_s"].to_numpy() if len(log) else np.zeros(0)
    dt = np.diff(t, append=t[-1] + (t[-1] - t[-2] if len(t) > 1 else 0.0)) if len(t) else np.zeros(0)

    def col(name: str) -> np.ndarray:
        return log[name].to_numpy() if name in log else np.full(len(log), np.nan)

    def nanmax(a: np.ndarray) -> float:
        return float(np.nanmax(a)) if np.isfinite(a).any() else float("nan")

    return {
        "precarious_box": prec,
        "knockover": float(bool(per.get(prec, {}).get("knocked_over"))),
        "knockover_time_s": per.get(prec, {}).get("knockover_time_s"),
        "min_clearance_m": float(per[prec]["min_clearance_m"]) if per.get(prec, {}).get("min_clearance_m") is not None else float("nan"),
        "min_clearance_safe_m": float(per[safe]["min_clearance_m"]) if per.get(safe, {}).get("min_clearance_m") is not None else float("nan"),
        "time_near_safe_s": float(dt[col(f"clearance_m_{safe}") < SAFE_NEAR_M].sum()),
        "beta_max": nanmax(col(f"beta_{prec}")),
        "beta_max_safe": nanmax(col(f"beta_{safe}")),
        "n_precarious_glances_truth": int((result.fixations_truth["target"] == prec).sum()) if len(result.fixations_truth) else 0,
        "n_safe_glances_truth": int((result.fixations_truth["target"] == safe).sum()) if len(result.fixations_truth) else 0,
    }


def path_length_m(positions_m: np.ndarray) -> float:
    """Length of a polyline of fork-tip positions (T, 3), m."""
    p = np.asarray(positions_m, dtype=float)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


def obstacle_trial_metrics(result, log: pd.DataFrame) -> dict:
    """One row of the study table from a trial and its policy's per-step log."""
    info = result.info
    moving = log["u_norm"].to_numpy() > 0 if len(log) else np.zeros(0, dtype=bool)
    dis = log["disagreement"].to_numpy()[moving] if len(log) else np.zeros(0)
    min_c = info.get("min_obstacle_clearance_m")
    return {
        "trial_id": info["trial_id"],
        "user_id": info["user"]["user_id"],
        "condition": info["policy"],
        "kind": info.get("obstacle_kind"),
        "seed": info["seed"],
        "goal": info["goal"],
        "success": bool(info["success"]),
        "completion_time_s": info["completion_time_s"] if info["success"] else float("nan"),
        "knockover": float(bool(info.get("knocked_over"))),
        "knockover_time_s": info.get("knockover_time_s"),
        "collision_steps": int(info["collision_steps"]),
        "obstacle_contact": float(min_c is not None and min_c <= 1e-3),
        "min_clearance_m": float(min_c) if min_c is not None else float("nan"),
        "path_length_m": path_length_m(result.robot.ee_pos_m),
        "disagreement_mean": float(np.nanmean(dis)) if np.isfinite(dis).any() else float("nan"),
        "assist_speed_mean_m_s": float(log["assist_norm"].mean()) if len(log) else float("nan"),
        "beta_max": float(np.nanmax(log["beta"])) if len(log) and np.isfinite(log["beta"]).any() else float("nan"),
        "n_obstacle_glances_truth": int((result.fixations_truth["target"] == "obstacle").sum()) if len(result.fixations_truth) else 0,
    }


# ---------------------------------------------------------------------- one task
def _run_task(task: dict) -> dict:
    """Run one trial (picklable: used by local processes and Dask workers)."""
    from gazeassist.sim.world import EatingWorld

    sc = trial_scenario(task)
    policy = ObstaclePolicy(task["condition"], task["params"], learned_model=task.get("learned_model"))
    cfg = TrialConfig(user=task["user"], tracker=task["tracker"], seed=task["seed"], scenario=sc, trial_id=task["trial_id"])
    result = run_trial(cfg, policy=policy)
    log = policy.log_frame()
    # the hidden quantities, recorded (the policies never see them)
    row = {"trial_index": task["trial_index"], **obstacle_trial_metrics(result, log)}
    if task["kind"] == PAIR_KIND:
        prec, safe = _pair_boxes(sc)
        start = EatingWorld(sc, seed=int(task["seed"])).obstacle_clearances()
        margins = {b.name: b.hidden_margin_m for b in sc.obstacles}
        centres = {b.name: b.center_m for b in sc.obstacles}
        sizes = {b.name: b.size_m for b in sc.obstacles}
        row.update(pair_trial_metrics(result, log, sc))
        row.update({"kind": PAIR_KIND, "hidden_margin_m": float(margins[prec]), "start_clearance_m": float(start[prec]),
                    "start_clearance_safe_m": float(start[safe]), "precarious_side": task["precarious_side"],
                    "precarious_x_m": float(centres[prec][0]), "safe_x_m": float(centres[safe][0]),
                    "precarious_height_m": float(sizes[prec][2]), "safe_height_m": float(sizes[safe][2]),
                    "obstacle_shift_m": 0.0})
    else:
        start_clearance = float(EatingWorld(sc, seed=int(task["seed"])).obstacle_clearance())
        row.update({"hidden_margin_m": float(sc.obstacle_hidden_margin_m) if task["kind"] == "precarious" else 0.0,
                    "start_clearance_m": start_clearance, "obstacle_shift_m": float(task.get("obstacle_shift_m") or 0.0)})
    out = {"trial_id": task["trial_id"], "row": row, "log": log}
    if task.get("keep"):
        out["result"] = result
        fx = policy.loop.log.labeled_fixations(world_keypoints(result)) if policy.loop is not None and policy.loop.log.fixations else None
        out["fixations"] = fx
    if task.get("train"):
        out["result"] = result
    return out


def world_keypoints(result) -> list[str]:
    """Keypoint names of a trial's scene (trial.json's, else those seen)."""
    names = result.info.get("keypoint_names")
    return [str(n) for n in names] if names else sorted({str(n) for n in result.keypoints.name})


def _execute(tasks: list[dict], workers: int, dask_address: str | None, on_done: Callable[[int, int, str], None] | None):
    """Every task's output, in task order; ``on_done(done, total, trial_id)`` as each finishes."""
    progress = None if on_done is None else (lambda k, n, out: on_done(k, n, out["trial_id"]))
    return run_tasks(_run_task, tasks, workers=workers, dask_address=dask_address, on_done=progress)


# ---------------------------------------------------------------------- training (held out)
def training_tasks(config: ObstacleStudyConfig) -> list[dict]:
    """The held-out training trials of :func:`fit_concern_models` (teleoperation on both kinds, own seeds)."""
    root = np.random.SeedSequence([int(config.seed), 0x7EA1])
    users = _users(root, config.n_train_users, config.n_train_trials, config.gaze_link, "train_")
    tasks = []
    kinds = OBSTACLE_KINDS if config.scene == "single" else (PAIR_KIND,)
    for ui, (user, tracker, seeds) in enumerate(users):
        for ti, s in enumerate(seeds):
            # the pair scene's boxes are drawn for training users too (their own draws)
            draws = hidden_draws(config, _TRAIN_DRAW_OFFSET + ui, ti) if config.scene == "pair" else {}
            for kind in kinds:
                tasks.append(dict(scenario=config.scenario, kind=kind, condition="none", params=config.params, user=user,
                                  tracker=tracker, seed=s, trial_id=f"{user.user_id}_trial{ti}_{kind}", trial_index=ti,
                                  train=True, **draws))
    return tasks


#: Training users' index offset in :func:`hidden_draws` (their boxes differ from the study users').
_TRAIN_DRAW_OFFSET = 10_000


def fit_from_training(config: ObstacleStudyConfig, tasks: list[dict], outs: list[dict]) -> tuple[float, LearnedConcern | None, dict]:
    """The baseline share and the learned score from :func:`training_tasks` and their outputs (see :func:`fit_concern_models`)."""
    from gazeassist.study.goal_beliefs import replay_trial

    p = config.params
    if config.scene == "pair":
        return _fit_pair_baseline(config, tasks, outs)
    fixes, triples = [], []
    for task, out in zip(tasks, outs):
        res = out["result"]
        log = replay_trial(res, sources=("gaze",))
        fx = log.labeled_fixations(world_keypoints(res))
        fixes.append(fx)
        lg = out["log"]
        times = lg["t_s"].to_numpy()
        sel = times >= p.window_s
        worry = task["user"].gaze.obstacle_worry_clearance_m
        truth = (task["kind"] == "precarious") & (lg["clearance_m"].to_numpy() < worry)
        if sel.sum() > 10 and len(fx):
            triples.append((fx, times[sel][::5], truth[sel][::5]))
    baseline = WindowShareConcern(window_s=p.window_s, soft=p.soft_labels).fit(fixes).baseline_share
    learned = None
    notes = {"train_users": list(dict.fromkeys(t["user"].user_id for t in tasks)), "train_trials": len(tasks), "baseline_share": baseline}
    try:
        learned = LearnedConcern(window_s=p.window_s, soft=p.soft_labels).fit(triples)
        notes["learned_coef"] = dict(zip(("share", "recent_share", "n_glances", "since_last_s", "fixation_time_s"),
                                         learned.coef_.tolist()))
    except GazeassistError as exc:
        notes["learned_error"] = str(exc)
    return float(baseline), learned, notes


def _fit_pair_baseline(config: ObstacleStudyConfig, tasks: list[dict], outs: list[dict]) -> tuple[float, None, dict]:
    """Pair scene: the baseline share per box, averaged over the two boxes (each is precarious in
    about half the training trials); no learned score (its truth is one box's)."""
    from gazeassist.study.goal_beliefs import replay_trial

    p = config.params
    fixes = [replay_trial(o["result"], sources=("gaze",)).labeled_fixations(world_keypoints(o["result"])) for o in outs]
    shares = {}
    for name in PAIR_SIDE_BOX.values():
        try:
            shares[name] = WindowShareConcern(obstacle=name, window_s=p.window_s, soft=p.soft_labels).fit(fixes).baseline_share
        except GazeassistError:
            shares[name] = 0.0  # never looked at in training: this box's usual share is nil
    if sum(shares.values()) <= 0:
        raise GazeassistError("no fixation time on either obstacle in the training trials: cannot fit a baseline "
                              "(more --train-users)", column="baseline_share")
    baseline = float(np.mean(list(shares.values())))
    notes = {"train_users": list(dict.fromkeys(t["user"].user_id for t in tasks)), "train_trials": len(tasks),
             "baseline_share": baseline, "baseline_share_per_box": shares, "learned_error": "not fitted in the pair scene"}
    return baseline, None, notes


def fit_concern_models(config: ObstacleStudyConfig, *, workers: int = 1, dask_address: str | None = None,
                       on_done=None) -> tuple[float, LearnedConcern | None, dict]:
    """Fit the gaze score's baseline share and the learned score on held-out training users.

    Training users (their own seeds) drive teleoperation trials on both kinds; their
    labeled fixations come from the same streaming detector and labeler the closed loop
    runs (:func:`~gazeassist.study.goal_beliefs.replay_trial`). Known concern at a time =
    the obstacle is precarious and the arm is within that user's worry clearance (what the
    simulated user's gaze reacts to).

    Returns (baseline share, fitted LearnedConcern or None, notes).
    """
    tasks = training_tasks(config)
    outs = _execute(tasks, workers, dask_address, on_done)
    return fit_from_training(config, tasks, outs)


def study_tasks(config: ObstacleStudyConfig, arms: list[tuple[str, str, ObstacleAssistParams]], *,
                learned: LearnedConcern | None = None, keep_pair: bool = False, id_prefix: str = "") -> list[dict]:
    """Every evaluation trial of a study: users x trials x kinds x ``arms``.

    ``arms``: (condition, setting name, params) — one per condition in a plain study
    (setting ``""``), one per swept setting in :mod:`~gazeassist.study.obstacle_sweep`.
    Each trial of a user has the same seed and hidden draws in every arm and kind (paired).
    ``keep_pair``: keep the first obstacle-looking user's first precarious trial under
    ``fixed`` and ``gaze`` (for the beta-over-time plot).
    """
    root = np.random.SeedSequence(int(config.seed))
    users = _users(root, config.n_users, config.n_trials, config.gaze_link, "user_")
    lookers = [ui for ui, (u, _, _) in enumerate(users) if u.gaze.obstacle_worry_weight > 0]
    keep_user = lookers[0] if lookers else 0
    tasks = []
    for ui, (user, tracker, seeds) in enumerate(users):
        for ti, s in enumerate(seeds):
            for kind in config.kinds:
                for cond, setting, params in arms:
                    keep = keep_pair and ui == keep_user and ti == 0 and kind == "precarious" and cond in ("fixed", "gaze")
                    tid = f"{id_prefix}{user.user_id}_trial{ti}_{kind}_{cond}" + (f"_{setting}" if setting else "")
                    tasks.append(dict(scenario=config.scenario, kind=kind, condition=cond, setting=setting, params=params,
                                      user=user, tracker=tracker, seed=s, trial_id=tid, trial_index=ti, keep=keep,
                                      learned_model=learned if cond == "learned" else None, **hidden_draws(config, ui, ti)))
    return tasks


# ---------------------------------------------------------------------- the study
@dataclass
class ObstacleStudyResult:
    config: ObstacleStudyConfig
    table: pd.DataFrame
    summary: dict
    tests: dict
    notes: dict
    logs: dict[str, pd.DataFrame]
    kept: dict[str, dict]
    wall_time_s: float
    learned_model: LearnedConcern | None = None

    def metrics(self) -> dict:
        cfg = asdict(self.config)
        cfg["conditions"], cfg["kinds"] = list(self.config.conditions), list(self.config.kinds)
        return {"design": "obstacle", "config": cfg, "conditions": self.summary, "tests": self.tests,
                "notes": self.notes, "wall_time_s": self.wall_time_s}

    def save(self, out: str | Path) -> Path:
        """Write ``metrics.json``, ``trials.csv``, per-trial ``concern/<trial_id>.csv`` and kept trial folders."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        self.table.to_csv(out / "trials.csv", index=False)
        (out / "concern").mkdir(exist_ok=True)
        for tid, lg in self.logs.items():
            lg.to_csv(out / "concern" / f"{tid}.csv", index=False)
        for tid, k in self.kept.items():
            folder = k["result"].save(out / "trials" / tid)
            self.logs[tid].to_csv(folder / "concern.csv", index=False)
            if k.get("fixations") is not None:
                from gazeassist.io.canonical import write_fixations

                write_fixations(k["fixations"], folder / "fixations_labeled.csv")
        write_text_atomic(out / "metrics.json", json.dumps(self.metrics(), indent=2, default=json_default))
        if self.learned_model is not None:
            # the held-out fit, for `gazeassist obstacle infer --model-file`
            self.learned_model.save(out / "concern_model.json")
        return out


def summarize_obstacle(table: pd.DataFrame) -> dict:
    """Per condition and kind: knock-overs, collisions, clearance, time, success, path, disagreement, n."""
    out: dict = {}
    for (cond, kind), g in table.groupby(["condition", "kind"], sort=False):
        ok = g[g["success"]]
        out.setdefault(str(cond), {})[str(kind)] = {
            "n_trials": int(len(g)),
            "knockovers": int(g["knockover"].sum()),
            "knockover_rate": float(g["knockover"].mean()),
            "collisions": int(g["collision_steps"].sum()),
            "obstacle_contacts": int(g["obstacle_contact"].sum()),
            "min_clearance_m_mean": float(g["min_clearance_m"].mean()),
            "completion_time_s_mean": float(ok["completion_time_s"].mean()) if len(ok) else float("nan"),
            "success_rate": float(g["success"].mean()),
            "path_length_m_mean": float(g["path_length_m"].mean()),
            "disagreement_mean": float(g["disagreement_mean"].mean()) if g["disagreement_mean"].notna().any() else float("nan"),
        }
        if kind == PAIR_KIND:
            # the pair scene's cost of caution around the safe box, and where gaze went
            out[str(cond)][str(kind)].update({
                "time_near_safe_s_mean": float(g["time_near_safe_s"].mean()),
                "min_clearance_safe_m_mean": float(g["min_clearance_safe_m"].mean()),
                "beta_max_mean": float(g["beta_max"].mean()),
                "beta_max_safe_mean": float(g["beta_max_safe"].mean()),
                "precarious_glances_mean": float(g["n_precarious_glances_truth"].mean()),
                "safe_glances_mean": float(g["n_safe_glances_truth"].mean()),
            })
    return out


def _per_user(table: pd.DataFrame, metric: str, cond: str, kind: str) -> pd.Series:
    sel = table[(table["condition"] == cond) & (table["kind"] == kind)]
    return sel.groupby("user_id")[metric].mean()


def paired_tests(table: pd.DataFrame, conditions, *, seed: int = 0) -> dict:
    """The study's paired comparisons across users (one-sided: is the first lower?).

    Precarious knock-over rate: gaze < fixed, gaze < distance (and learned likewise);
    min clearance (higher is better, so the test is fixed < gaze); safe completion time:
    gaze vs fixed, with the ratio of means (target: within 10 %).
    """
    tests: dict = {}
    pairs = [(a, b) for a in ("gaze", "learned", "gaze+distance", "distance") for b in ("fixed", "distance", "none") if a != b]
    for a, b in pairs:
        if a not in conditions or b not in conditions:
            continue
        key = f"{a}_vs_{b}"
        t = {}
        if "precarious" in set(table["kind"]):
            t["knockover_rate_precarious"] = paired_comparison(_per_user(table, "knockover", a, "precarious"),
                                                               _per_user(table, "knockover", b, "precarious"), seed=seed)
            t["min_clearance_precarious_higher"] = paired_comparison(_per_user(table, "min_clearance_m", b, "precarious"),
                                                                     _per_user(table, "min_clearance_m", a, "precarious"), seed=seed)
        if "safe" in set(table["kind"]):
            ta, tb = _per_user(table, "completion_time_s", a, "safe"), _per_user(table, "completion_time_s", b, "safe")
            c = paired_comparison(ta, tb, seed=seed)
            c["ratio_of_means"] = float(c["mean_a"] / c["mean_b"]) if c["n"] and c["mean_b"] else float("nan")
            t["completion_time_safe"] = c
        if PAIR_KIND in set(table["kind"]):
            # the pair scene: knock-overs of the precarious box, time, time spent near the safe box
            t["knockover_rate_pair"] = paired_comparison(_per_user(table, "knockover", a, PAIR_KIND),
                                                         _per_user(table, "knockover", b, PAIR_KIND), seed=seed)
            for metric in ("completion_time_s", "time_near_safe_s"):
                c = paired_comparison(_per_user(table, metric, a, PAIR_KIND), _per_user(table, metric, b, PAIR_KIND), seed=seed)
                c["ratio_of_means"] = float(c["mean_a"] / c["mean_b"]) if c["n"] and c["mean_b"] else float("nan")
                t[f"{metric.removesuffix('_s')}_pair"] = c
        tests[key] = t
    return tests


def targets(summary: dict, tests: dict) -> dict:
    """The issue's targets for each gaze condition (``gaze``, ``gaze+distance``; keys prefixed by the
    condition except for plain ``gaze``): halves precarious knock-overs vs fixed and distance; safe
    time within 10 % of fixed."""
    out = {}
    for a in ("gaze", "gaze+distance"):
        g = summary.get(a, {})
        pre = "" if a == "gaze" else f"{a}:"
        for b in ("fixed", "distance"):
            if b in summary and "precarious" in g and "precarious" in summary[b]:
                kg, kb = g["precarious"]["knockover_rate"], summary[b]["precarious"]["knockover_rate"]
                out[f"{pre}halves_knockovers_vs_{b}"] = {a: kg, b: kb, "holds": bool(kb > 0 and kg <= 0.5 * kb)}
        t = tests.get(f"{a}_vs_fixed", {}).get("completion_time_safe")
        if t:
            out[f"{pre}safe_time_within_10pct_of_fixed"] = {"ratio": t["ratio_of_means"], "holds": bool(t["ratio_of_means"] <= 1.10)}
    return out


def concern_auc(tasks: list[dict], logs: dict[str, pd.DataFrame], params: ObstacleAssistParams) -> dict:
    """How well each score tells the simulated user's concern, over the evaluation trials (ROC AUC).

    Truth at a control step: the obstacle is precarious and the arm is within that user's
    worry clearance (what the simulated gaze reacts to). Scores: the closed loop's gaze r
    (condition ``gaze``), the learned r (``learned``) and the distance score recomputed on
    the same steps (gaze-independent). 0.5 = no information.
    """
    from sklearn.metrics import roc_auc_score

    from gazeassist.intent.concern import DistanceConcern

    dist = DistanceConcern(reference_m=params.distance_reference_m)
    out = {}
    for cond in GAZE_CONDITIONS:
        r_all, d_all, y_all = [], [], []
        for t in tasks:
            if t["condition"] != cond:
                continue
            lg = logs[t["trial_id"]]
            worry = t["user"].gaze.obstacle_worry_clearance_m
            if t["kind"] == PAIR_KIND:
                # each box's own score at each step; truth: that box is the precarious one and close
                prec = PAIR_SIDE_BOX[t["precarious_side"]]
                for name in PAIR_SIDE_BOX.values():
                    if f"r_{name}" not in lg:
                        continue
                    y_all.append((name == prec) & (lg[f"clearance_m_{name}"].to_numpy() < worry))
                    r_all.append(lg[f"r_{name}"].to_numpy())
                    d_all.append(dist.predict(lg[f"tip_distance_m_{name}"].to_numpy()))
                continue
            y = (t["kind"] == "precarious") & (lg["clearance_m"].to_numpy() < worry)
            r_all.append(lg["r"].to_numpy())
            d_all.append(dist.predict(lg["tip_distance_m"].to_numpy()))
            y_all.append(y)
        if not y_all:
            continue
        y, r, d = np.concatenate(y_all), np.concatenate(r_all), np.concatenate(d_all)
        ok = np.isfinite(r)
        if y[ok].all() or not y[ok].any():
            continue
        out[cond] = {"auc_gaze_score": float(roc_auc_score(y[ok], r[ok])), "auc_distance_score": float(roc_auc_score(y[ok], d[ok])),
                     "n_steps": int(ok.sum()), "concerned_share": float(y[ok].mean())}
    return out


def run_obstacle_study(config: ObstacleStudyConfig, *, workers: int = 1, dask_address: str | None = None,
                       on_done: Callable[[int, int, str], None] | None = None, keep_pair: bool = True) -> ObstacleStudyResult:
    """Fit the held-out concern models, then run every trial and compute the metrics and paired tests.

    Parameters
    ----------
    config: the study.
    workers: local processes (1 = in this process). dask_address: a Dask scheduler instead.
    on_done: progress callback ``(done, total, description)``.
    keep_pair: keep the first obstacle-looking user's first precarious trial under ``fixed`` and ``gaze``
        (trial folders, labeled fixations) for the beta-over-time plot.
    """
    t0 = time.perf_counter()
    params = config.params
    notes: dict = {}
    learned = None
    if any(c in config.conditions for c in GAZE_CONDITIONS):
        baseline, learned, notes["training"] = fit_concern_models(config, workers=workers, dask_address=dask_address)
        params = dataclasses.replace(params, baseline_share=baseline)
    tasks = study_tasks(config, [(c, "", params) for c in config.conditions], learned=learned, keep_pair=keep_pair)
    users = _users(np.random.SeedSequence(int(config.seed)), config.n_users, config.n_trials, config.gaze_link, "user_")
    outs = _execute(tasks, workers, dask_address, on_done)
    table = pd.DataFrame([o["row"] for o in outs])
    logs = {t["trial_id"]: o["log"] for t, o in zip(tasks, outs)}
    kept = {t["trial_id"]: o for t, o in zip(tasks, outs) if t.get("keep")}
    summary = summarize_obstacle(table)
    tests = paired_tests(table, config.conditions, seed=config.seed)
    notes["concern_auc"] = concern_auc(tasks, logs, params)
    notes["targets"] = targets(summary, tests)
    notes["users"] = [{"user_id": u.user_id, "obstacle_care": u.obstacle_care, "obstacle_buffer_m": u.obstacle_buffer_m,
                       "worry_weight": u.gaze.obstacle_worry_weight, "worry_clearance_m": u.gaze.obstacle_worry_clearance_m,
                       "kind_link": u.gaze.obstacle_kind_link} for u, _, _ in users]
    notes["params"] = asdict(params)
    return ObstacleStudyResult(config, table, summary, tests, notes, logs, kept, time.perf_counter() - t0, learned)


# ---------------------------------------------------------------------- offline (recorded trials)
def infer_concern(trial, *, score: str = "window", model_file: str | Path | None = None,
                  params: ObstacleAssistParams | None = None, obstacle_center_m=None, obstacle_size_m=None,
                  baseline_share: float | str | None = None) -> pd.DataFrame:
    """Concern score and beta at every control step of a recorded (or simulated) trial.

    Parameters
    ----------
    trial: a trial folder (canonical files, :func:`~gazeassist.sim.trial.load_trial`) or a TrialResult.
    score: ``window`` (the seed's share vs baseline), ``learned`` (needs ``model_file``) or ``distance``.
    model_file: a saved :class:`WindowShareConcern` or :class:`LearnedConcern` (overrides ``score``'s defaults).
    params: beta update and score settings (defaults of :class:`ObstacleAssistParams`).
    obstacle_center_m, obstacle_size_m: the obstacle box when the trial's scenario does not give it.
    baseline_share: overrides the window score's baseline.

    Returns
    -------
    DataFrame ``timestamp_s, r, beta, margin_m, tip_distance_m, clearance_m`` (clearance from the
    logged joint angles through the simulated arm when the scenario is known, else NaN) plus
    ``obstacle_fixation`` (1 while a fixation labeled as the obstacle is in progress).

    The fixations are the trial's ``fixations_labeled.csv`` when present, else the
    streaming detector and labeler are run over its gaze (as in the closed loop).
    """
    from gazeassist.assist.obstacle import MarginBeta, ObstacleCost
    from gazeassist.base.obstacles import BoxObstacle
    from gazeassist.intent.concern import DistanceConcern
    from gazeassist.sim.trial import load_trial
    from gazeassist.study.goal_beliefs import control_steps, replay_trial

    p = params or ObstacleAssistParams()
    folder = None
    if isinstance(trial, (str, Path)):
        folder = Path(trial)
        result = load_trial(folder)
    else:
        result = trial
    world = None
    if obstacle_center_m is None:
        try:
            sc = load_scenario(result.info["scenario"])
            kind = result.info.get("obstacle_kind")
            if kind and sc.has_obstacle:
                sc = with_obstacle_kind(sc, kind)
            if sc.has_obstacle:
                from gazeassist.sim.world import EatingWorld

                world = EatingWorld(sc, seed=int(result.info.get("seed", 0)))
                obstacle_center_m, obstacle_size_m = sc.obstacle_center_m, sc.obstacle_size_m
        except (GazeassistError, KeyError):
            pass
    if obstacle_center_m is None or obstacle_size_m is None:
        raise GazeassistError("the trial's scenario has no obstacle: give the obstacle box (centre and size)",
                              file=folder, column="obstacle")
    box = BoxObstacle("obstacle", np.asarray(obstacle_center_m, float), np.asarray(obstacle_size_m, float))
    if model_file is not None:
        d = json.loads(Path(model_file).read_text()) if Path(model_file).exists() else None
        if d is None:
            raise GazeassistError("model file not found", file=model_file)
        model = LearnedConcern.load(model_file) if d.get("model") == "learned" else WindowShareConcern.load(model_file)
    elif score == "window":
        model = WindowShareConcern(window_s=p.window_s, baseline_share=baseline_share if baseline_share is not None else p.baseline_share,
                                   soft=p.soft_labels, min_expected_s=p.min_expected_s)
    elif score == "distance":
        model = DistanceConcern(reference_m=p.distance_reference_m)
    elif score == "learned":
        raise GazeassistError("the learned score needs --model-file (a fitted model)", column="model_file")
    else:
        raise GazeassistError(f"score must be window, learned or distance, got '{score}'", column="score")
    rows = control_steps(result.joystick, result.robot)
    times = result.robot.timestamp_s[rows]
    pos = result.robot.ee_pos_m[rows]
    tip_d = box.signed_distance(pos)[0]
    fx = None
    if not isinstance(model, DistanceConcern):
        path = folder / "fixations_labeled.csv" if folder is not None else None
        if path is not None and path.exists():
            from gazeassist.io.canonical import read_fixations

            fx = read_fixations(path)
        else:
            fx = replay_trial(result, sources=("gaze",)).labeled_fixations(world_keypoints(result))
        if "label" not in fx.extra:
            raise GazeassistError("fixations have no 'label' column", file=path, column="label")
        r = model.predict(fx, times)
    else:
        r = model.predict(tip_d)
    beta = MarginBeta(beta0=p.beta0, gamma=p.gamma, beta_min=p.beta_min, beta_max=p.beta_max).run(r)
    cost = ObstacleCost(box, margin_m=p.margin_m, form=p.form, margin_exponent=p.margin_exponent, beta_ref=p.beta0,
                        margin_range_m=tuple(p.margin_range_m))
    clearance = np.full(len(times), np.nan)
    if world is not None:
        for i, k in enumerate(rows):
            world.set_q(result.robot.q_rad[k])
            clearance[i] = world.obstacle_clearance()
    on = np.zeros(len(times))
    if fx is not None and len(fx):
        lab = np.asarray(fx.extra["label"]).astype(str) == box.name
        for s, e in zip(fx.start_s[lab], fx.end_s[lab]):
            on[(times >= s) & (times <= e)] = 1.0
    return pd.DataFrame({"timestamp_s": times, "r": r, "beta": beta, "margin_m": [cost.margin_at(b) for b in beta],
                         "tip_distance_m": tip_d, "clearance_m": clearance, "obstacle_fixation": on})


def obstacle_demo_pair(out: str | Path, *, seed: int = 0, params: ObstacleAssistParams | None = None) -> dict:
    """One precarious-obstacle trial pair for the demo: fixed vs gaze-based avoidance, same user and seed.

    The user is the first of the study population (seed ``seed``) who worries about the
    box from the start (a chosen example, not a sample). Writes ``OUT/beta_over_time.png`` and the two trials' folders (with
    ``concern.csv``) under ``OUT/obstacle_pair/``; returns their metrics rows.
    """
    from gazeassist.report.obstacle_plots import plot_concern_pair

    out = Path(out)
    p = params or ObstacleAssistParams()
    users = _users(np.random.SeedSequence(int(seed)), 12, 1, "linked", "user_")
    # a user who worries about the box from the start (worry clearance beyond the start
    # pose's 12 cm), so the pair shows what gaze-based updates do when there is gaze to use
    user, tracker, seeds = next((u for u in users if u[0].gaze.obstacle_worry_weight > 1.2
                                 and u[0].gaze.obstacle_worry_clearance_m > 0.13), users[0])
    pair, rows = {}, {}
    for cond in ("fixed", "gaze"):
        o = _run_task(dict(scenario="precarious", kind="precarious", condition=cond, params=p, user=user, tracker=tracker,
                           seed=seeds[0], trial_id=f"{user.user_id}_precarious_{cond}", trial_index=0, keep=True))
        folder = o["result"].save(out / "obstacle_pair" / cond)
        o["log"].to_csv(folder / "concern.csv", index=False)
        pair[cond] = (o["log"], o["result"], o.get("fixations"))
        rows[cond] = o["row"]
    plot_concern_pair(pair, out / "beta_over_time.png")
    return rows
