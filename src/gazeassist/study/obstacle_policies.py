"""Control policies of the obstacle study (seed Sec. 5.4.3), closed loop inside simulated trials.

Conditions (:data:`OBSTACLE_CONDITIONS`):

1. ``none`` — no assistance: the modal joystick twist D(u) (the goal study's teleoperation);
2. ``fixed`` — goal assistance (:class:`~gazeassist.assist.shared_autonomy.HindsightAssistance`
   on the joystick goal belief) plus the obstacle cost at a fixed height ``beta0``;
3. ``distance`` — the same, beta updated each control step from the gaze-independent
   :class:`~gazeassist.intent.concern.DistanceConcern` (fork tip to the obstacle's box);
4. ``gaze`` — the same, beta updated from the gaze-based
   :class:`~gazeassist.intent.concern.WindowShareConcern` on the fixations the streaming
   detector and labeler of the assistance loop close during the trial
   (:class:`~gazeassist.loop.AssistLoop`, which feeds them to the concern as they appear);
5. ``learned`` (optional) — the same with a fitted :class:`~gazeassist.intent.concern.LearnedConcern`;
6. ``gaze+distance`` — gaze adds to distance: r = max(gaze r, distance r)
   (:class:`~gazeassist.intent.concern.MaxConcern`), so a glance can raise the margin
   early and a user who never looks gets the distance condition.

All assisted conditions use the same goal belief (joystick only) and the same goal
assistance, so conditions 2–6 differ only in how beta moves. The policies see what a robot
would: the joystick, the arm, the box of the obstacle (``world.obstacle_model()``), the
camera streams. They never read the obstacle's kind or hidden margin.

Each condition is a preset of the one assistance loop (:func:`obstacle_condition_config`,
run by :class:`~gazeassist.sim.loop_policy.LoopPolicy`): goal assistance on the joystick
belief while the user drives (no confidence scaling: the seed's obstacle study), the
obstacle term whenever the arm is within the margin, also with the stick at rest.

Per control step each policy logs ``t_s, r, beta, clearance_m, user and assisted twists``
(:attr:`ObstaclePolicy.log`), which the study saves as ``concern.csv`` beside the trial.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

from gazeassist.base.errors import GazeassistError
from gazeassist.intent.concern import LearnedConcern
from gazeassist.loop import LoopConfig, ObstacleConfig

#: Condition names in the study's order.
OBSTACLE_CONDITIONS = ("none", "fixed", "distance", "gaze", "learned", "gaze+distance")
#: Conditions whose concern reads the gaze stream.
GAZE_CONDITIONS = ("gaze", "learned", "gaze+distance")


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
    open_fixation: the window score counts the fixation in progress (the loop's
        :attr:`~gazeassist.loop.ObstacleConfig.open_fixation`).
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
    open_fixation: bool = True
    extra: dict = field(default_factory=dict)


def obstacle_condition_config(condition: str, params: ObstacleAssistParams | None = None) -> LoopConfig:
    """The :class:`LoopConfig` of one of :data:`OBSTACLE_CONDITIONS`."""
    from gazeassist.study.goal_policies import STUDY_SAFETY

    if condition not in OBSTACLE_CONDITIONS:
        raise GazeassistError(f"unknown obstacle condition '{condition}' (known: {', '.join(OBSTACLE_CONDITIONS)})",
                              column="condition")
    p = params or ObstacleAssistParams()
    concern = "none" if condition == "none" else condition
    # every setting of the loop's obstacle term comes from the study's params of the same name
    shared = {f.name: getattr(p, f.name) for f in fields(ObstacleConfig) if f.name != "concern"}
    oc = ObstacleConfig(concern=concern, **{**shared, "margin_range_m": tuple(p.margin_range_m)})
    gaze_based = condition in GAZE_CONDITIONS
    return LoopConfig(sources=("joystick", "gaze") if gaze_based else ("joystick",), belief="joystick",
                      arbitration="none" if condition == "none" else "hindsight", confidence="none", yield_to_user=False, assist_at_rest=False,
                      obstacle_at_rest=True, obstacle=oc, safety=STUDY_SAFETY)


def ObstaclePolicy(condition: str, params: ObstacleAssistParams | None = None, *, learned_model: LearnedConcern | None = None):
    """One condition of the obstacle study: a :class:`~gazeassist.sim.loop_policy.LoopPolicy`
    on :func:`obstacle_condition_config` (``learned`` needs a fitted :class:`LearnedConcern`)."""
    from gazeassist.sim.loop_policy import LoopPolicy

    if condition == "learned" and learned_model is None:
        raise GazeassistError("condition 'learned' needs a fitted LearnedConcern", column="condition")
    pol = LoopPolicy(condition, obstacle_condition_config(condition, params), learned_concern=learned_model)
    pol.condition = condition
    pol.params = params or ObstacleAssistParams()
    return pol
