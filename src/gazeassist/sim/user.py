"""A simulated participant: joystick commands, mode switches, pauses and a goal, plus gaze parameters.

The user wants one morsel (sometimes changing their mind mid-trial, as the seed reports)
and drives the fork there with the modal joystick (:mod:`gazeassist.assist.modal`):

- *noisy-rational commands*: every reaction interval the user looks at the remaining
  pose error, asks which stick deflection in the current mode best reduces it
  (:func:`~gazeassist.assist.modal.best_input`) and holds that deflection, scaled down
  near the goal and corrupted by noise proportional to the deflection;
- *mode switching*: when another mode would remove clearly more of the (weighted) error
  than the current one, the user lets go, presses the mode button and resumes after a
  switching delay;
- *pauses*: a planning pause at the start (while the gaze makes its planning glance),
  and occasional short pauses while moving;
- *kinematic failure*: if the arm is stuck for a while the user backs off (pushes the
  stick the other way for a moment, retracing the last motion out of the contact), then
  switches to another mode and steers with it for a few seconds before the usual mode
  choice resumes; a mode that got stuck recently is not the escape, and every further
  failure in a row lengthens the detour;
- *done*: once the fork is within the goal tolerance the user presses "done" (after a
  reaction time); the trial runner then spears autonomously. Out of patience, the user
  gives up.
- *reacting to assistance* (shared autonomy, as the seed's study saw it): at every
  command update the user compares how the fork really moved since the last update with
  what their own stick deflection should have done (the modal mapping they know). The
  difference is the robot's own contribution. The part of it that moves toward the
  user's goal lets them ease off the stick (a smaller deflection, by ``carry_trust``
  times the share of the wanted motion the robot already makes: e.g. the arm already goes
  down to the spearing plane, so they need not switch to the z mode); the rest — a pull
  toward another morsel, or away from theirs — they push against (``fight_gain``).
  Contributions below ``assist_deadband`` (in goal tolerances per second) go unnoticed,
  so under plain teleoperation the user acts as without this rule. The user knows
  nothing of the assistance's belief or costs: only the motion they see.

Per-user parameters (:class:`UserParams`) are drawn by :func:`sample_user`, so a
population differs in skill, noise and patience.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.assist.modal import N_MODES, best_input, input_basis, twist_from_input
from gazeassist.sim.gaze_generators import DEFAULT_GAZE_GENERATOR
from gazeassist.sim.gaze_model import GazeParams, sample_gaze_params
from gazeassist.sim.gaze_taskstate import TaskStateParams, sample_taskstate_params

#: Weights that put position (m) and orientation (rad) errors on one scale: an error of
#: one goal tolerance (1 cm, π/48 rad; DESIGN.md) counts 1 either way.
POS_TOL_M = 0.01
ROT_TOL_RAD = np.pi / 48
_W = np.array([1 / POS_TOL_M] * 3 + [1 / ROT_TOL_RAD] * 3)
#: An escape mode is worth switching to when its best input removes at least this much of
#: the weighted error (in goal tolerances per second of the user's gain).
_USEFUL_REDUCTION = 2.0


@dataclass(frozen=True)
class UserParams:
    """One simulated participant.

    Attributes
    ----------
    user_id: name used in logs and file names.
    skill: 0..1; higher = firmer commands (gain) and less hesitation before switching.
    noise: joystick noise, s.d. as a fraction of the commanded deflection (plus a small floor).
    patience_s: the user gives up after this long in a trial, seconds.
    reaction_s: mean interval between command updates (human reaction time), seconds.
    switch_delay_s: time from letting go to moving again in a new mode, seconds.
    planning_pause_s: stillness at the start of a trial, seconds.
    pause_rate_hz: rate of short pauses while moving, per second.
    pause_s: (low, high) duration of such a pause, seconds.
    switch_margin: another mode must remove this many times more error to trigger a switch.
    p_goal_change: probability that the user changes their goal once mid-trial.
    gain_per_s: how hard the stick is pushed per unit of remaining error (P gain, 1/s).
    carry_trust: 0..1, share of the robot's helpful motion (toward the user's goal) the
        user lets carry them, easing off the stick by that much.
    fight_gain: 0..1+, share of the robot's unhelpful motion (not toward the user's goal)
        the user counters with the stick.
    assist_deadband: the robot's own motion goes unnoticed below this speed, in goal
        tolerances per second (1 = 1 cm/s or π/48 rad/s).
    obstacle_care: 0..1, how much of the motion toward an obstacle the user takes out of
        their command once the arm is within ``obstacle_lookahead_m`` of the clearance
        they keep (1 = slide along it; 0 = ignore it). See :func:`avoid_obstacle`.
    obstacle_buffer_m: clearance the user keeps beyond the danger they know of (contact
        for a safe obstacle; the hidden knock-over margin for a precarious one), m.
    obstacle_lookahead_m: the user starts steering this far outside that clearance, m.
    gaze: the user's gaze behaviour (shared by every generator: tool share, planning
        glance, durations, landing, informativeness).
    gaze_generator: which simulated gaze generator drives the eyes
        (:mod:`gazeassist.sim.gaze_generators`: ``taskstate``, the default, or ``glance``).
    taskstate: the ``taskstate`` generator's own parameters.
    """

    user_id: str = "user_0"
    skill: float = 0.7
    noise: float = 0.15
    patience_s: float = 90.0
    reaction_s: float = 0.2
    switch_delay_s: float = 0.6
    planning_pause_s: float = 1.8
    pause_rate_hz: float = 0.06
    pause_s: tuple[float, float] = (0.3, 1.0)
    switch_margin: float = 1.6
    p_goal_change: float = 0.1
    gain_per_s: float = 3.0
    carry_trust: float = 0.6
    fight_gain: float = 0.8
    assist_deadband: float = 2.5
    gaze: GazeParams = field(default_factory=GazeParams)
    obstacle_care: float = 1.0
    obstacle_buffer_m: float = 0.025
    obstacle_lookahead_m: float = 0.12
    gaze_generator: str = DEFAULT_GAZE_GENERATOR
    taskstate: TaskStateParams = field(default_factory=TaskStateParams)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["pause_s"] = list(self.pause_s)
        d["taskstate"]["lookahead_lead_s"] = list(self.taskstate.lookahead_lead_s)
        return d


def sample_user(rng: np.random.Generator, user_id: str = "user_0") -> UserParams:
    """Draw a participant from the population: skill, noise, patience, timing and gaze differ."""
    skill = float(rng.beta(5, 2))  # most users are fairly skilled, a few are not
    return UserParams(
        user_id=user_id,
        skill=skill,
        noise=float(np.clip(rng.normal(0.25 - 0.15 * skill, 0.04), 0.03, 0.4)),
        patience_s=float(rng.uniform(60.0, 120.0)),
        reaction_s=float(rng.uniform(0.15, 0.3)),
        switch_delay_s=float(np.clip(rng.normal(0.9 - 0.5 * skill, 0.1), 0.25, 1.2)),
        planning_pause_s=float(rng.uniform(1.3, 2.6)),
        pause_rate_hz=float(rng.uniform(0.02, 0.1)),
        switch_margin=float(rng.uniform(1.3, 2.0)),
        p_goal_change=float(rng.uniform(0.05, 0.2)),
        gain_per_s=float(2.0 + 2.0 * skill),
        gaze=sample_gaze_params(rng),
        taskstate=_taskstate(rng),
        **_assist_reaction(rng),
    )


def _taskstate(rng: np.random.Generator) -> TaskStateParams:
    """The task-state gaze parameters from a generator of their own (as :func:`_assist_reaction`):
    the population's other draws stay what they were."""
    state = rng.bit_generator.state.get("state", {})
    key = state.get("state", 0) if isinstance(state, dict) else int(state)
    return sample_taskstate_params(np.random.default_rng(np.random.SeedSequence([int(key) % 2**63, 0x7A5])))


def _assist_reaction(rng: np.random.Generator) -> dict:
    """How a participant reacts to assistance, from a generator of its own.

    Seeded from the population generator's current state without drawing from it, so
    adding these parameters changed no other parameter, tracker session or trial seed of
    a study (the same users and trials as before, plus a reaction to assistance).
    """
    state = rng.bit_generator.state.get("state", {})
    key = state.get("state", 0) if isinstance(state, dict) else int(state)
    sub = np.random.default_rng(np.random.SeedSequence([int(key) % 2**63, 0x5A]))
    return {"carry_trust": float(sub.uniform(0.3, 0.9)), "fight_gain": float(sub.uniform(0.8, 1.2))}


@dataclass
class UserInput:
    """What the user does with the joystick at one control step.

    Attributes
    ----------
    t_s: time, seconds.
    axes: (2,) stick deflection in [-1, 1] (axis_0 right, axis_1 forward).
    mode: modal control mode in force.
    done: the "done" button has been pressed (this step or earlier).
    mode_button: the mode button was pressed at this step.
    """

    t_s: float
    axes: np.ndarray
    mode: int
    done: bool = False
    mode_button: bool = False


def pose_error(world, goal: str, goal_pose=None) -> np.ndarray:
    """(6,) remaining error to a goal: fork-tip position (m) and rotation vector (rad), base frame."""
    pos, rot = world.tool_pose()
    gpos, grot = goal_pose if goal_pose is not None else world.goal_pose(goal)
    rerr = (grot * rot.inv()).as_rotvec()
    return np.concatenate([np.asarray(gpos) - np.asarray(pos), rerr])


def mode_reduction(desired: np.ndarray, mode: int, frame: Rotation) -> float:
    """How much of the weighted error ``desired`` a mode's best input can remove (unitless).

    ``frame`` is the end-effector rotation the modal mapping's rotations turn in.
    """
    B = np.asarray(input_basis(mode, frame), dtype=float)  # (6, 2) twist per unit input
    WB = _W[:, None] * B
    wd = _W * desired
    u, *_ = np.linalg.lstsq(WB, wd, rcond=None)
    return float(np.linalg.norm(wd) - np.linalg.norm(wd - WB @ u))


def avoid_obstacle(desired: np.ndarray, world, params: UserParams) -> np.ndarray:
    """The user's wish ``desired`` (6,) bent around the obstacle they see (and know).

    The user keeps ``keep = hidden margin + obstacle_buffer_m`` of clearance between any
    part of the arm and the obstacle: within ``obstacle_lookahead_m`` outside it they take
    a growing share (up to ``obstacle_care``) of the translation toward the obstacle
    (along the outward normal at the arm's closest point) out of their command, and inside
    it they push out. The user knows the hidden margin of a precarious obstacle; the robot
    does not.
    """
    if getattr(world, "obstacle_kind", None) is None or params.obstacle_care <= 0:
        return desired
    # every box the user sees, each with the clearance they keep from it (a scene with
    # several: bent around each in turn, the nearest first)
    near = world.obstacles_nearest()
    margins = world.obstacle_hidden_margins_m
    out = np.array(desired, dtype=float)
    for name in sorted(near, key=lambda k: near[k][0]):
        d, n, _ = near[name]
        out = _bend_around(out, d, n, margins[name] + params.obstacle_buffer_m, params)
    return out


def _bend_around(out: np.ndarray, d: float, n: np.ndarray, keep: float, params: UserParams) -> np.ndarray:
    """:func:`avoid_obstacle` for one box at clearance ``d`` (m) with outward normal ``n``, keeping ``keep`` (m)."""
    look = max(params.obstacle_lookahead_m, 1e-3)
    if not d < keep + look:
        return out
    out = np.array(out, dtype=float)
    v = out[:3]
    approach = float(v @ n)
    share = params.obstacle_care * float(np.clip((keep + look - d) / look, 0.0, 1.0))
    if approach < 0:
        v -= share * approach * n
    if d < keep:
        # inside the clearance they keep: back out, harder the deeper (per-second gain as the goal's)
        v += params.obstacle_care * params.gain_per_s * (keep - d) * n
    out[:3] = v
    return out


class SimulatedUser:
    """The joystick side of a simulated participant, one trial at a time.

    Parameters
    ----------
    params: who the user is.
    rng: random generator (the trial's).
    goal: the morsel wanted at the start.
    morsel_names: all morsels (for a change of mind).
    start_mode: joystick mode at the start.
    """

    def __init__(self, params: UserParams, rng: np.random.Generator, goal: str, morsel_names, *, start_mode: int = 0) -> None:
        self.params = params
        self.rng = rng
        self.goal = goal
        self.initial_goal = goal
        self.morsel_names = list(morsel_names)
        self.mode = int(start_mode)
        self.phase = "planning"
        self.done = False
        self.gave_up = False
        self.done_time_s: float | None = None
        self.first_move_s: float | None = None
        self.n_mode_switches = 0
        self.goal_changes: list[tuple[float, str]] = []
        self._axes = np.zeros(2)
        self._next_decision_s = params.planning_pause_s
        self._still_until_s = params.planning_pause_s
        self._pending_mode: int | None = None
        self._press_at_s: float | None = None
        self._reached_since_s: float | None = None
        self._stuck_since_s: float | None = None
        self._escape_until_s = -np.inf
        # recovery from a kinematic failure: the last motion commanded (mode, axes), the
        # back-off in progress and the mode to escape into, when each mode last got stuck
        self._last_command: tuple[int, np.ndarray] | None = None
        self._recovery: list[tuple[float, np.ndarray]] = []
        self._escape_mode: int | None = None
        self._stuck_at_s: dict[int, float] = {}
        self._n_failures = 0
        self._last_failure_s = -np.inf
        self._change_at_s = np.inf
        self._goal_poses: dict = {}
        # what the user saw at the last command update: (time, fork position, tool
        # rotation, the twist their stick should have produced), to tell the robot's own
        # motion from theirs
        self._seen: tuple | None = None
        self.assist_seen_s = 0.0  # time with the robot's own motion noticed, seconds
        others = [m for m in self.morsel_names if m != goal]
        if others and rng.random() < params.p_goal_change:
            self._change_at_s = params.planning_pause_s + rng.uniform(1.5, 6.0)
            self._change_to = others[int(rng.integers(len(others)))]

    @property
    def resume_at_s(self) -> float | None:
        """While still (planning, a pause, a mode switch): when the stick moves again, s; else ``None``."""
        return float(self._still_until_s) if self.phase in ("planning", "still") and np.isfinite(self._still_until_s) else None

    # ------------------------------------------------------------------ helpers
    def _reaction(self) -> float:
        return float(max(0.05, self.rng.normal(self.params.reaction_s, 0.25 * self.params.reaction_s)))

    def _best_mode(self, desired: np.ndarray, R: Rotation) -> tuple[int, np.ndarray]:
        red = np.array([mode_reduction(desired, m, R) for m in range(N_MODES)])
        return int(np.argmax(red)), red

    def _start_switch(self, t: float, new_mode: int) -> None:
        # let go, press the button half-way through the delay, resume at the end
        self._axes = np.zeros(2)
        self._pending_mode = new_mode
        delay = self.params.switch_delay_s * float(self.rng.uniform(0.8, 1.2))
        self._press_at_s = t + 0.5 * delay
        self._still_until_s = t + delay
        self.phase = "still"

    def _recover(self, t_s: float, desired: np.ndarray, R: Rotation, pressed: bool) -> UserInput:
        """A lasting kinematic failure: back off along the last command, then a detour.

        The detour is another mode when one can remove a useful share of the remaining
        error (not one that just failed, while another is left); otherwise a side-step
        in the current mode, across the blocked direction, so the next approach comes
        from elsewhere. Failures within a few seconds of each other are one struggle:
        each makes the detour longer.
        """
        self._n_failures = self._n_failures + 1 if t_s - self._last_failure_s < 8.0 else 1
        self._last_failure_s = t_s
        self._stuck_at_s[self.mode] = t_s
        self._stuck_since_s = None
        _, red = self._best_mode(desired, R)
        red = red.astype(float)
        red[self.mode] = -np.inf
        recent = [m for m, ts in self._stuck_at_s.items() if t_s - ts < 10.0 and m != self.mode]
        if len(recent) < N_MODES - 1:
            red[recent] = -np.inf
        escape = int(np.argmax(red))
        longer = 1.0 + 0.5 * min(self._n_failures - 1, 4)
        last = self._last_command[1] if self._last_command is not None and self._last_command[0] == self.mode else None
        self._recovery = []  # (until_s, axes) segments, played in order
        t = t_s
        if last is not None:
            # retrace the motion that ran into the failure: a short, gentle push back
            unit = last / max(float(np.linalg.norm(last)), 1e-9)
            t += float(self.rng.uniform(0.25, 0.5))
            self._recovery.append((t, -0.4 * unit))
        if red[escape] > _USEFUL_REDUCTION or last is None:
            self._escape_mode = escape
            self._escape_until_s = t + self.params.switch_delay_s * 1.2 + 2.0 * longer
        else:
            # nothing else to do in another mode: step sideways and come at it again
            side = np.array([-unit[1], unit[0]]) * (1.0 if self.rng.random() < 0.5 else -1.0)
            t += float(self.rng.uniform(0.4, 0.8)) * longer
            self._recovery.append((t, 0.5 * side))
            self._escape_mode = None
            self._escape_until_s = t + 1.0
        first = self._recovery[0][1] if self._recovery else np.zeros(2)
        self._axes = np.asarray(first, dtype=float).copy()
        return UserInput(t_s, self._axes.copy(), self.mode, False, pressed)

    def _react_to_assistance(self, t_s: float, world, desired: np.ndarray, R: Rotation) -> tuple[np.ndarray, np.ndarray | None]:
        """(twist the user now wants from their stick, the robot's own motion seen (weighted) or None).

        ``desired`` is the twist (6,) that would remove the remaining error at the user's
        gain. The robot's contribution is what the fork did since the last command update
        minus what the stick should have done. Its part not along the wanted motion (in
        the tolerance-weighted space) is countered by ``fight_gain``; how much it already
        does of what the stick is about to do lets the user ease off (:meth:`_ease`).
        """
        p = self.params
        seen, self._seen = self._seen, None
        if seen is None or (p.carry_trust == 0.0 and p.fight_gain == 0.0):
            return desired, None
        if seen[4] != self.mode or not np.array_equal(seen[3], self._axes):
            return desired, None  # the stick changed in between (pause, switch): no clean comparison
        pos, rot = world.tool_pose()
        t0, pos0, rot0, _, _, own0 = seen
        dt = t_s - t0
        if dt <= 1e-6:
            return desired, None
        observed = np.concatenate([(pos - pos0) / dt, (rot * rot0.inv()).as_rotvec() / dt])
        robot_w = _W * (observed - own0)
        own_w = _W * own0
        n_own = float(np.linalg.norm(own_w))
        if n_own > 1e-9:
            # the arm doing less than commanded (a joint limit, a contact) is not the robot
            # steering: only motion added to the command counts
            c = float(robot_w @ own_w) / n_own
            if c < 0.0:
                robot_w = robot_w - c * own_w / n_own
        if float(np.linalg.norm(robot_w)) < p.assist_deadband:
            return desired, None
        self.assist_seen_s += dt
        want_w = _W * desired
        n = float(np.linalg.norm(want_w))
        if n < 1e-9:
            return desired - p.fight_gain * robot_w / _W, robot_w
        e = want_w / n
        along = float(robot_w @ e)
        helpful = max(along, 0.0) * e
        unhelpful = robot_w - helpful
        return (want_w - p.fight_gain * unhelpful) / _W, robot_w

    def _ease(self, axes: np.ndarray, R: Rotation, robot_w: np.ndarray | None) -> float:
        """Factor on the deflection: ``1 - carry_trust * s``, ``s`` in [0, 1] the share of the
        command's motion (this mode, tolerance-weighted) the robot already makes."""
        if robot_w is None or self.params.carry_trust == 0.0 or not np.any(axes):
            return 1.0
        cmd_w = _W * twist_from_input(axes, self.mode, R)
        n2 = float(cmd_w @ cmd_w)
        if n2 < 1e-12:
            return 1.0
        share = min(max(float(robot_w @ cmd_w) / n2, 0.0), 1.0)
        return 1.0 - self.params.carry_trust * share

    # ------------------------------------------------------------------ the policy
    def act(self, t_s: float, world, stuck: bool = False) -> UserInput:
        """The user's joystick at time ``t_s`` given the world now (call once per control step).

        Parameters
        ----------
        t_s: time, seconds.
        world: the :class:`~gazeassist.sim.world.EatingWorld` (read only).
        stuck: the last world step reported a kinematic failure.
        """
        p = self.params
        pressed = False
        if self.done:
            return UserInput(t_s, np.zeros(2), self.mode, True)
        if t_s >= self._change_at_s:
            self._change_at_s = np.inf
            self.goal = self._change_to
            self.goal_changes.append((t_s, self.goal))
            # a change of mind is a short pause before steering to the new morsel
            self._axes = np.zeros(2)
            self._still_until_s = t_s + self._reaction() + 0.3
            self._reached_since_s = None
            self.phase = "still"
        if self._press_at_s is not None and t_s >= self._press_at_s:
            if self._pending_mode is not None and self._pending_mode != self.mode:
                self.mode = self._pending_mode
                self.n_mode_switches += 1
                pressed = True
            self._press_at_s = None
            self._pending_mode = None
        if self._reached_since_s is not None and t_s >= self._reached_since_s:
            # the goal looked reached a reaction time ago: press done if it still is
            if world.goal_reached(self.goal):
                self.done, self.done_time_s, self.phase = True, t_s, "done"
                return UserInput(t_s, np.zeros(2), self.mode, True)
            self._reached_since_s = None
        if t_s >= p.patience_s:
            self.done, self.gave_up, self.done_time_s, self.phase = True, True, t_s, "done"
            return UserInput(t_s, np.zeros(2), self.mode, True)
        if t_s < self._still_until_s:
            return UserInput(t_s, np.zeros(2), self.mode, False, pressed)
        if self.phase in ("planning", "still"):
            self.phase = "moving"
            self._next_decision_s = t_s
        if self._recovery or self._escape_mode is not None:
            while self._recovery and t_s >= self._recovery[0][0]:
                self._recovery.pop(0)
            if self._recovery:
                self._axes = np.asarray(self._recovery[0][1], dtype=float).copy()
                return UserInput(t_s, self._axes.copy(), self.mode, False, pressed)
            self._stuck_since_s = None
            if self._escape_mode is not None:
                # backed off: now the other mode
                escape, self._escape_mode = self._escape_mode, None
                self._start_switch(t_s, escape)
                return UserInput(t_s, np.zeros(2), self.mode, False, pressed)
            self._next_decision_s = t_s  # side-stepped: look again and steer
        # a kinematic failure that lasts: back off, then try another mode for a while
        if stuck:
            self._stuck_since_s = t_s if self._stuck_since_s is None else self._stuck_since_s
        else:
            self._stuck_since_s = None
        if t_s >= self._next_decision_s:
            self._next_decision_s = t_s + self._reaction()
            if self._reached_since_s is None and world.goal_reached(self.goal):
                # let go and press done after a reaction time
                self._axes = np.zeros(2)
                self._reached_since_s = t_s + self._reaction()
                self.phase = "still"
                self._still_until_s = self._reached_since_s + 0.5
                return UserInput(t_s, np.zeros(2), self.mode, False, pressed)
            R = world.ee_rotation()  # the modal rotations turn in the end-effector frame
            if self.goal not in self._goal_poses:
                self._goal_poses[self.goal] = world.goal_pose(self.goal)
            err = pose_error(world, self.goal, self._goal_poses[self.goal])
            # the wish bent around the obstacle the user knows, then the reaction to the robot's motion
            desired, robot_w = self._react_to_assistance(t_s, world, avoid_obstacle(err * p.gain_per_s, world, p), R)
            if self._stuck_since_s is not None and t_s - self._stuck_since_s > 0.6 and t_s > self._escape_until_s:
                return self._recover(t_s, desired, R, pressed)
            best, red = self._best_mode(desired, R)
            cur = red[self.mode]
            if t_s > self._escape_until_s and best != self.mode and red[best] > p.switch_margin * max(cur, 0.0) + 0.5:
                self._start_switch(t_s, best)
                return UserInput(t_s, np.zeros(2), self.mode, False, pressed)
            if self.rng.random() < p.pause_rate_hz * p.reaction_s:
                self._axes = np.zeros(2)
                self._still_until_s = t_s + float(self.rng.uniform(*p.pause_s))
                self.phase = "still"
                return UserInput(t_s, np.zeros(2), self.mode, False, pressed)
            u = np.asarray(best_input(desired, self.mode, R), dtype=float)
            # the firmer the skilled user, the closer to the ideal deflection; eased off by
            # what the robot already does of it
            u = u * (0.6 + 0.4 * p.skill) * self._ease(u, R, robot_w)
            mag = float(np.linalg.norm(u))
            u = u + self.rng.normal(0.0, p.noise * mag + 0.02, 2)
            self._axes = np.clip(u, -1.0, 1.0)
            pos, rot = world.tool_pose()
            own = twist_from_input(self._axes, self.mode, R) if np.any(self._axes) else np.zeros(6)
            self._seen = (t_s, pos, rot, self._axes.copy(), self.mode, own)
            if np.any(self._axes != 0):
                self._last_command = (self.mode, self._axes.copy())
                if self.first_move_s is None:
                    self.first_move_s = t_s
        return UserInput(t_s, self._axes.copy(), self.mode, False, pressed)
