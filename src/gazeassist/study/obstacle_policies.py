"""Control policies of the obstacle study (seed Sec. 5.4.3), closed loop inside simulated trials.

Conditions (:data:`OBSTACLE_CONDITIONS`):

1. ``none`` — no assistance: the modal joystick twist D(u) (the goal study's teleoperation);
2. ``fixed`` — goal assistance (:class:`~gazeassist.assist.shared_autonomy.HindsightAssistance`
   on the joystick goal belief) plus the obstacle cost at a fixed height ``beta0``;
3. ``distance`` — the same, beta updated each control step from the gaze-independent
   :class:`~gazeassist.intent.concern.DistanceConcern` (fork tip to the obstacle's box);
4. ``gaze`` — the same, beta updated from the gaze-based
   :class:`~gazeassist.intent.concern.WindowShareConcern` on the fixations the streaming
   detector and labeler close during the trial (the goal study's
   :class:`~gazeassist.study.goal_beliefs.GoalBeliefTracker`, whose labeled fixations
   this policy reads as they appear);
5. ``learned`` (optional) — the same with a fitted :class:`~gazeassist.intent.concern.LearnedConcern`;
6. ``gaze+distance`` — gaze adds to distance: r = max(gaze r, distance r)
   (:class:`~gazeassist.intent.concern.MaxConcern`), so a glance can raise the margin
   early and a user who never looks gets the distance condition.

All assisted conditions use the same goal belief (joystick only) and the same goal
assistance, so conditions 2–6 differ only in how beta moves. The policies see what a robot
would: the joystick, the arm, the box of the obstacle (``world.obstacle_model()``), the
camera streams. They never read the obstacle's kind or hidden margin.

Per control step each policy logs ``t_s, r, beta, clearance_m, user and assisted twists``
(:attr:`ObstaclePolicy.log`), which the study saves as ``concern.csv`` beside the trial.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from gazeassist.assist.modal import twist_from_input
from gazeassist.assist.obstacle import MarginBeta, ObstacleCost, obstacle_twist
from gazeassist.base.errors import GazeassistError
from gazeassist.intent.concern import DistanceConcern, LearnedConcern, MaxConcern, WindowShareConcern

#: Condition names in the study's order.
OBSTACLE_CONDITIONS = ("none", "fixed", "distance", "gaze", "learned", "gaze+distance")
#: Conditions whose concern reads the gaze stream.
GAZE_CONDITIONS = ("gaze", "learned", "gaze+distance")
_IDENTITY = Rotation.identity()


@dataclass(frozen=True)
class ObstacleAssistParams:
    """Settings of the obstacle term shared by the assisted conditions.

    Attributes
    ----------
    margin_m: Δ at ``beta0``: the robot's ordinary margin around the box, m.
    form: ``hinge`` (seed) or ``potential``.
    margin_exponent, margin_range_m: Δ(beta) = margin_m (beta / beta0) ** exponent within
        the range (:meth:`~gazeassist.assist.obstacle.ObstacleCost.margin_at`).
    beta0: fixed height (condition ``fixed``) and start value of the dynamic ones.
    gamma, beta_min, beta_max: the update ``beta <- clip(beta * gamma ** r)`` (once per control step).
    gain_m_s: push speed per unit beta, m/s.
    window_s, baseline_share: the gaze score's window and baseline (``"running"`` or a share).
    min_expected_s: the gaze score's evidence rule for r < 0
        (:class:`~gazeassist.intent.concern.WindowShareConcern`), s.
    soft_labels: the gaze score weights fixations by the labeler's ``p_obstacle`` (else the
        hard label): on the simulated task the soft mass the labeler spreads onto the
        obstacle from nearby tool fixations is the size of the baseline share itself.
    distance_reference_m: the distance score's r = 0 distance, m.
    """

    margin_m: float = 0.04
    form: str = "hinge"
    margin_exponent: float = 0.5
    margin_range_m: tuple[float, float] = (0.02, 0.09)
    beta0: float = 0.1
    gamma: float = 1.05
    beta_min: float = 0.05
    beta_max: float = 1.5
    gain_m_s: float = 0.2
    window_s: float = 3.0
    baseline_share: float | str = 0.05
    min_expected_s: float = 0.25
    distance_reference_m: float = 0.15
    soft_labels: bool = False
    extra: dict = field(default_factory=dict)


class ObstaclePolicy:
    """One condition of the obstacle study as a :class:`~gazeassist.sim.trial.ControlPolicy`.

    Parameters
    ----------
    condition: one of :data:`OBSTACLE_CONDITIONS`.
    params: the obstacle term's settings.
    learned_model: a fitted :class:`LearnedConcern` (condition ``learned``).
    """

    def __init__(self, condition: str, params: ObstacleAssistParams | None = None, *,
                 learned_model: LearnedConcern | None = None) -> None:
        if condition not in OBSTACLE_CONDITIONS:
            raise GazeassistError(f"unknown obstacle condition '{condition}' (known: {', '.join(OBSTACLE_CONDITIONS)})",
                                  column="condition")
        if condition == "learned" and learned_model is None:
            raise GazeassistError("condition 'learned' needs a fitted LearnedConcern", column="condition")
        self.name = condition
        self.condition = condition
        self.params = params or ObstacleAssistParams()
        self.learned_model = learned_model

    # ------------------------------------------------------------------ trial start
    def reset(self, world, *, goal_names, rng) -> None:
        from gazeassist.assist.shared_autonomy import HindsightAssistance
        from gazeassist.study.goal_beliefs import GoalBeliefTracker

        p = self.params
        self.log: dict[str, list] = {k: [] for k in ("t_s", "r", "beta", "clearance_m", "tip_distance_m", "u_norm",
                                                      "assist_norm", "disagreement", "n_fixations")}
        box = world.obstacle_model()
        if box is None and self.condition != "none":
            raise GazeassistError("the obstacle study needs a scenario with an obstacle", column="scenario")
        self.box = box
        self.cost = (ObstacleCost(box, margin_m=p.margin_m, form=p.form, margin_exponent=p.margin_exponent,
                                  beta_ref=p.beta0, margin_range_m=tuple(p.margin_range_m)) if box is not None else None)
        self.beta = MarginBeta(beta0=p.beta0, gamma=p.gamma, beta_min=p.beta_min, beta_max=p.beta_max)
        gaze_based = self.condition in GAZE_CONDITIONS
        self.tracker = None
        if self.condition != "none":
            goals = world.goal_set()
            self.assistance = HindsightAssistance(goals)
            self.tracker = GoalBeliefTracker(goals, world.camera, world.keypoint_names,
                                             sources=("joystick", "gaze") if gaze_based else ("joystick",))
        window = WindowShareConcern(window_s=p.window_s, baseline_share=p.baseline_share, soft=p.soft_labels,
                                    min_expected_s=p.min_expected_s)
        if self.condition == "gaze":
            self.concern = window.stream()
        elif self.condition == "gaze+distance":
            self.concern = MaxConcern(window, DistanceConcern(reference_m=p.distance_reference_m)).stream()
        elif self.condition == "learned":
            self.concern = self.learned_model.stream()
        else:
            self.concern = DistanceConcern(reference_m=p.distance_reference_m).stream()
        self._n_fix = 0

    # ------------------------------------------------------------------ per step
    def twist(self, user_input, state, world, streams) -> np.ndarray:
        if np.any(user_input.axes):
            R = _IDENTITY if user_input.mode == 0 else state.ee_rotation
            u = twist_from_input(user_input.axes, user_input.mode, R)
        else:
            u = np.zeros(6)
        pos = state.tool_pos_m
        arm = world.arm_samples() if self.cost is not None else None
        clearance, k = self.cost.clearance(arm) if arm is not None else (float("inf"), -1)
        tip_d = float(self.box.signed_distance(pos)[0][0]) if self.box is not None else float("inf")
        r = float("nan")
        if self.condition == "none":
            out = u
            beta = float("nan")
        else:
            quat = state.tool_rotation.as_quat()
            if self.condition in GAZE_CONDITIONS:
                self.tracker.feed(streams)
            belief = self.tracker.step(state.t_s, pos, quat, u)["joystick"]
            fx = self.tracker.log.fixations
            while self._n_fix < len(fx):
                f = fx[self._n_fix]
                self.concern.push_fixation(f["start_s"], f["end_s"], f["label"], f["p"].get(self.box.name))
                self._n_fix += 1
            if self.condition == "fixed":
                beta = self.beta.beta
            else:
                r = self.concern.score(state.t_s, tip_d)
                beta = self.beta.update(r)
            # goal assistance acts while the user drives (stick at rest: the arm holds, as
            # under teleoperation); the obstacle term acts whenever the arm is in the margin
            out = self.assistance.action(pos, quat, u, belief) if u.any() else u.copy()
            if clearance < self.cost.margin_at(beta):
                out = out + obstacle_twist(self.cost, world.arm_sample_with_jacobian(k), beta, gain_m_s=self.params.gain_m_s)
        lg = self.log
        lg["t_s"].append(state.t_s)
        lg["r"].append(r)
        lg["beta"].append(beta)
        lg["clearance_m"].append(clearance)
        lg["tip_distance_m"].append(tip_d)
        lg["u_norm"].append(float(np.linalg.norm(u[:3])))
        lg["assist_norm"].append(float(np.linalg.norm((out - u)[:3])))
        lg["disagreement"].append(_disagreement(u, out))
        lg["n_fixations"].append(self._n_fix if self.tracker is not None else 0)
        return out

    def log_frame(self) -> pd.DataFrame:
        """The per-step log as a table (``concern.csv``)."""
        return pd.DataFrame(self.log)


def _disagreement(u: np.ndarray, a: np.ndarray) -> float:
    """1 - cos of the angle between the user's and the executed translation (NaN without user input)."""
    nu, na = float(np.linalg.norm(u[:3])), float(np.linalg.norm(a[:3]))
    if nu < 1e-9 or na < 1e-9:
        return float("nan")
    return 1.0 - float(u[:3] @ a[:3]) / (nu * na)
