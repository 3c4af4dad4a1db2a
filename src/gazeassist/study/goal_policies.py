"""Shared-autonomy control policies of the goal-assistance study, one per condition.

Each is a :class:`~gazeassist.sim.trial.ControlPolicy` that, at every control step,

1. hands the gaze samples and keypoint detections that arrived since the last step to a
   :class:`~gazeassist.study.goal_beliefs.GoalBeliefTracker` (streaming detector,
   streaming labeler, gaze goal stream, joystick belief, fusion: only what a live system
   has by then);
2. computes the user's twist D(u) from the stick, as the robot log will let anyone
   recompute it (:func:`~gazeassist.study.goal_beliefs.user_twist`);
3. asks the assistance for the twist to execute, given the condition's belief.

=================  ===========================  ================================================
condition          belief acted on              arbitration
=================  ===========================  ================================================
``joystick``       joystick (MaxEnt IRL)        hindsight optimisation (Javdani et al.)
``gaze``           gaze goal model              hindsight optimisation
``joystick+gaze``  fused (÷ prior)              hindsight optimisation
``policy-blend``   fused                        policy blending (Dragan & Srinivasa 2013)
=================  ===========================  ================================================

Every policy keeps all three beliefs per step (:attr:`GoalAssistPolicy.log`), so a
condition's log can be checked against the offline replay of the same trial. Importing
this module registers the four conditions with :func:`gazeassist.study.register_condition`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from gazeassist.study.conditions import register_condition
from gazeassist.study.goal_beliefs import GoalBeliefTracker, TrackerLog, user_twist

#: condition -> (belief acted on, arbitration)
GOAL_CONDITIONS: dict[str, tuple[str, str]] = {
    "joystick": ("joystick", "hindsight"),
    "gaze": ("gaze", "hindsight"),
    "joystick+gaze": ("fused", "hindsight"),
    "policy-blend": ("fused", "blend"),
}
#: The belief each condition's metrics are read from (teleoperation acts on none: the
#: joystick belief, the baseline predictor without gaze, stands for it).
OWN_BELIEF = {"teleoperation": "joystick", **{c: b for c, (b, _) in GOAL_CONDITIONS.items()}}


def make_assistance(kind: str, goals, **params):
    """The arbitration: ``hindsight`` (:class:`HindsightAssistance`) or ``blend`` (:class:`PolicyBlending`)."""
    from gazeassist.assist.shared_autonomy import HindsightAssistance, PolicyBlending

    return (HindsightAssistance if kind == "hindsight" else PolicyBlending)(goals, **params)


class GoalAssistPolicy:
    """Closed-loop shared autonomy from a goal belief (see the module table).

    Parameters
    ----------
    name: condition name.
    belief: which belief to act on: ``joystick``, ``gaze`` or ``fused``.
    arbitration: ``hindsight`` or ``blend``.
    gaze_model: a fitted gaze goal model (the tracker's default when ``None``).
    tracker_params: keyword arguments of :class:`GoalBeliefTracker`.
    assistance_params: keyword arguments of the assistance.
    """

    def __init__(self, name: str, belief: str, arbitration: str, *, gaze_model=None,
                 tracker_params: dict | None = None, assistance_params: dict | None = None) -> None:
        self.name = name
        self.belief = belief
        self.arbitration = arbitration
        self.gaze_model = gaze_model
        self.tracker_params = dict(tracker_params or {})
        self.assistance_params = dict(assistance_params or {})
        self.tracker: GoalBeliefTracker | None = None
        self.twists: list[np.ndarray] = []  # executed twist per step (m/s, rad/s)

    def reset(self, world, *, goal_names, rng) -> None:  # noqa: D102
        goals = world.goal_set()
        self.tracker = GoalBeliefTracker(goals, world.camera, world.keypoint_names, sources=("joystick", "gaze"),
                                         gaze_model=self.gaze_model, **self.tracker_params)
        self.assistance = make_assistance(self.arbitration, goals, **self.assistance_params)
        self.twists = []

    @property
    def log(self) -> TrackerLog:
        """Per-step beliefs and labeled fixations of the trial so far."""
        return self.tracker.log

    def twist(self, user_input, state, world, streams) -> np.ndarray:  # noqa: D102
        tr = self.tracker
        tr.feed(streams)
        quat = world.tool_quaternion_xyzw()
        pos = state.tool_pos_m
        u = user_twist(user_input.axes, user_input.mode, quat)
        beliefs = tr.step(state.t_s, pos, quat, u)
        out = np.asarray(self.assistance.action(pos, quat, u, beliefs[self.belief]), dtype=float).reshape(6)
        self.twists.append(out)
        return out


def goal_policy_factory(condition: str, *, gaze_model=None, **params) -> Callable[[], GoalAssistPolicy]:
    """A factory of fresh policies for one of :data:`GOAL_CONDITIONS` (picklable arguments)."""
    belief, arbitration = GOAL_CONDITIONS[condition]

    def make() -> GoalAssistPolicy:
        return GoalAssistPolicy(condition, belief, arbitration, gaze_model=gaze_model, **params)

    return make


for _name in GOAL_CONDITIONS:
    register_condition(_name, goal_policy_factory(_name))
