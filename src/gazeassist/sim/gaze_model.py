"""Where a simulated user looks, sample by sample: fixations, saccades, pursuit and VOR in 3-D.

The model follows the seed's Sec. 3.2.4 findings (DESIGN.md, "Thesis gaze behaviour"):

- most fixations land on the end-effector or the fork (``p_tool`` ≈ 68 %);
- at the start, while the arm is still, a *planning glance* end-effector -> goal ->
  end-effector happens in ``p_planning_glance`` ≈ 76 % of trials;
- while the arm moves, *monitoring glances* check the goal, more often in the translation
  modes than in the rotation mode;
- the obstacle draws glances when the tool is close to it, the stuck joint draws them
  during a kinematic failure, and a few glances go off task;
- fixations last about 200–1200 ms; saccades follow the main sequence.

Gaze is a 3-D target point per sample. A fixation keeps the eye on a point attached to an
object, so when the object moves the eye pursues it (smooth pursuit), and when the head
moves the eye counter-rotates (VOR) — both fall out of "look at a 3-D point" without extra
machinery. The eye tracker (:mod:`gazeassist.sim.eyetracker`) turns the point into a ray in
the head camera and adds the device's errors.

Where on an object a fixation lands (with a :class:`GazeScene`, which the trial builds from
the world's geometry): a point drawn over the object's extent (:class:`ObjectExtent`: the
hand's 4 cm, the fork's working end, the morsel's 1.5 cm), attached to the object so it
moves and turns with it, plus a small aiming error; the ground truth still names the object.
A refixation on the same object draws a new point on that object, at least
``refixation_min_step_deg`` from the current one when the object allows it, so the landing
point is bounded by the object's size however long the run of refixations. Off-task
glances (truth ``none``) land partly near the objects, on the plate's rim or the table
beside the plate, a degree or a few from the nearest keypoint, and partly far away.

Fixation targets form a simple chain: after a tool fixation the next one leaves the tool
with probability ``a = (1 - p_tool) / p_tool``, and every off-tool fixation is followed by
a tool fixation. The stationary share of tool fixations is then exactly ``p_tool``
whatever the context decides about *which* off-tool object is looked at, so the
configured share holds in every phase of a trial (the planning glance is one such
tool -> goal -> tool excursion).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Ground-truth per-sample event names (same vocabulary as :mod:`gazeassist.base.types`).
FIXATION, SACCADE, PURSUIT = "fixation", "saccade", "pursuit"
#: Keypoints that count as "the end-effector or the tool".
TOOL_TARGETS = ("end_effector", "fork_tip")
#: Target name of an off-task glance at no keypoint.
NONE_TARGET = "none"


@dataclass(frozen=True)
class GazeParams:
    """One simulated user's gaze behaviour.

    Attributes
    ----------
    p_tool: share of fixations on the end-effector or fork (thesis: 0.681 ± 0.021).
    p_planning_glance: probability of a planning glance at the start (thesis: 0.76).
    p_fork_tip: among tool fixations, the share on the fork tip rather than the wrist.
    fixation_median_s: median fixation duration, seconds (log-normal).
    fixation_sigma: log-normal shape of fixation durations.
    min_fixation_s, max_fixation_s: fixation durations are clipped to this range, seconds.
    goal_weight_translation, goal_weight_rotation, goal_weight_still: weight of a goal
        check among off-tool glances, by what the arm is doing. Translation > rotation
        gives the thesis' "more monitoring glances in translation".
    other_morsel_weight: weight of a glance at a non-goal morsel.
    off_task_weight: weight of an off-task glance (at no keypoint).
    obstacle_weight: weight of an obstacle glance when the tool is far from it.
    obstacle_worry_weight, obstacle_worry_distance_m: weight when the tool is within this
        distance of the obstacle, metres.
    obstacle_worry_clearance_m: when the context gives the arm's clearance to the
        obstacle (the user sees the whole arm), "close" means a clearance below this, m.
    obstacle_kind_link: 0..1, how much of the worry a *safe* obstacle takes away: the
        worry weight is multiplied by 1 for a precarious obstacle and by
        ``1 - obstacle_kind_link`` for a safe one. 0 (default) = glances unrelated to
        precariousness (the closeness alone draws them, as before); 1 = only a precarious
        obstacle draws worried glances (the seed's hypothesis, Sec. 5.4). Users who never
        look at the obstacle have ``obstacle_weight = obstacle_worry_weight = 0``.
    stuck_weight: weight of a glance at the stuck joint during a kinematic failure.
    landing_error_deg: s.d. of the saccade's aiming error around the chosen point on the
        object, degrees (truncated at 2 s.d. per axis, so a landing stays near its object).
    drift_deg: s.d. of fixational drift (slow random walk), degrees.
    saccade_v0_deg_s, saccade_c_deg: main sequence ``v_peak = v0 (1 - exp(-A / c))``.
    pursuit_threshold_deg_s: ground truth calls a fixation "pursuit" while its target
        moves faster than this (direction from the eye, world frame), degrees/second.
    extent_spread: landing points fall within this share of an object's extent around
        its centre line (:class:`ObjectExtent`; people look near the middle of an object,
        not at its outline); 0 = always on the keypoint itself.
    refixation_min_step_deg: a refixation on the same object moves the landing point by
        at least this much when the object is large enough (a visible small saccade),
        degrees; the new point is drawn on the object, so refixations never walk off it.
    off_task_near_share: share of off-task glances that land on the scene near the
        objects (the plate rim, the table beside the plate) rather than far from them.
    off_task_near_gap_deg: (low, high) angular gap from the nearest keypoint of such a
        near off-task landing, degrees.
    goal_informativeness: how much *which* morsel a glance goes to says about the goal,
        in [0, 1] (see :func:`morsel_glance_weights`). 1 is the thesis level: goal checks
        weigh ``goal_weight_*`` against ``other_morsel_weight`` shared by all other
        morsels, and the planning glance goes to the goal. Source: the seed thesis'
        Sec. 3.2.4 (DESIGN.md "Thesis gaze behaviour"): planning glances end-effector ->
        goal -> end-effector in 76 % of trials and monitoring glances that check the
        goal, more in translation than rotation. The thesis gives no number for the
        goal's share of morsel glances; at 1 the weights above make it 0.70 / 0.82 = 85 %
        while translating, 0.20 / 0.32 = 62 % while rotating, 0.50 / 0.62 = 81 % while
        still. 0 is uninformative: every morsel glance, the planning glance's middle
        fixation included, goes to each morsel with the same probability (1/3 of three).
        In between, the per-morsel weights mix linearly; the total weight of morsel
        glances is the same at every level, so only *which* morsel is looked at changes,
        never how often morsels are looked at.
    """

    p_tool: float = 0.68
    p_planning_glance: float = 0.76
    p_fork_tip: float = 0.5
    fixation_median_s: float = 0.42
    fixation_sigma: float = 0.45
    min_fixation_s: float = 0.2
    max_fixation_s: float = 1.2
    goal_weight_translation: float = 0.70
    goal_weight_rotation: float = 0.20
    goal_weight_still: float = 0.50
    other_morsel_weight: float = 0.12
    off_task_weight: float = 0.12
    obstacle_weight: float = 0.04
    obstacle_worry_weight: float = 1.5
    obstacle_worry_distance_m: float = 0.12
    obstacle_worry_clearance_m: float = 0.12
    obstacle_kind_link: float = 0.0
    stuck_weight: float = 3.0
    landing_error_deg: float = 0.3
    drift_deg: float = 0.08
    saccade_v0_deg_s: float = 700.0
    saccade_c_deg: float = 15.0
    pursuit_threshold_deg_s: float = 3.0
    extent_spread: float = 0.7
    refixation_min_step_deg: float = 1.0
    off_task_near_share: float = 0.4
    off_task_near_gap_deg: tuple[float, float] = (1.5, 5.0)
    goal_informativeness: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 <= self.goal_informativeness <= 1.0:
            raise ValueError(f"goal_informativeness must be in [0, 1], got {self.goal_informativeness}")
        if not 0.5 <= self.p_tool < 1.0:
            # below 0.5 the chain "every off-tool fixation returns to the tool" cannot
            # reach the share; the thesis' value is 0.68
            raise ValueError(f"p_tool must be in [0.5, 1), got {self.p_tool}")
        if not 0.0 <= self.p_planning_glance <= 1.0:
            raise ValueError(f"p_planning_glance must be in [0, 1], got {self.p_planning_glance}")
        if not 0 < self.min_fixation_s < self.max_fixation_s:
            raise ValueError("need 0 < min_fixation_s < max_fixation_s")
        if not 0.0 <= self.obstacle_kind_link <= 1.0:
            raise ValueError(f"obstacle_kind_link must be in [0, 1], got {self.obstacle_kind_link}")
        if not 0.0 <= self.extent_spread <= 1.0 or not 0.0 <= self.off_task_near_share <= 1.0:
            raise ValueError("extent_spread and off_task_near_share must be in [0, 1]")
        lo, hi = self.off_task_near_gap_deg
        if not 0 <= lo < hi:
            raise ValueError(f"off_task_near_gap_deg must be (low, high) with 0 <= low < high, got {self.off_task_near_gap_deg}")


def sample_gaze_params(rng: np.random.Generator) -> GazeParams:
    """A population member's gaze parameters, around the thesis' numbers."""
    return GazeParams(
        p_tool=float(np.clip(rng.normal(0.68, 0.021), 0.55, 0.85)),
        p_planning_glance=float(np.clip(rng.normal(0.76, 0.08), 0.4, 1.0)),
        p_fork_tip=float(rng.uniform(0.35, 0.65)),
        fixation_median_s=float(rng.uniform(0.35, 0.5)),
        goal_weight_translation=float(rng.uniform(0.6, 0.8)),
        goal_weight_rotation=float(rng.uniform(0.12, 0.28)),
        landing_error_deg=float(rng.uniform(0.2, 0.4)),
    )


def morsel_glance_weights(goal_weight: float, other_morsel_weight: float, n_morsels: int,
                          informativeness: float) -> tuple[float, float]:
    """(weight of the goal, weight of *each* other morsel) among off-tool glance options.

    At ``informativeness`` 1 the goal gets ``goal_weight`` and the other morsels share
    ``other_morsel_weight``; at 0 every morsel gets the same share of the total
    ``goal_weight + other_morsel_weight``; in between, the linear mix. The total is the
    same at every level.
    """
    n_other = max(n_morsels - 1, 0)
    if n_other == 0:
        return goal_weight, 0.0
    total = goal_weight + other_morsel_weight
    flat = total / n_morsels
    lam = float(informativeness)
    return (lam * goal_weight + (1 - lam) * flat, lam * other_morsel_weight / n_other + (1 - lam) * flat)


def main_sequence_peak_deg_s(amplitude_deg, v0_deg_s: float = 700.0, c_deg: float = 15.0):
    """Peak saccade velocity from amplitude, ``v0 (1 - exp(-A / c))``, degrees/second."""
    return v0_deg_s * (1.0 - np.exp(-np.asarray(amplitude_deg, dtype=float) / c_deg))


#: Minimum-jerk position profile s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ has peak slope 15/8.
_MINJERK_PEAK = 1.875


def saccade_duration_s(amplitude_deg: float, v0_deg_s: float = 700.0, c_deg: float = 15.0) -> float:
    """Duration of a minimum-jerk saccade whose peak velocity is on the main sequence, seconds."""
    a = max(float(amplitude_deg), 1e-3)
    return _MINJERK_PEAK * a / float(main_sequence_peak_deg_s(a, v0_deg_s, c_deg))


def _minjerk(tau: float) -> float:
    tau = min(max(tau, 0.0), 1.0)
    return tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))


def _norm(v: np.ndarray) -> float:
    """Length of a 3-vector (``np.linalg.norm`` costs several times more on tiny vectors)."""
    return math.sqrt(float(v @ v))


def _unit(v: np.ndarray) -> np.ndarray:
    n = _norm(v)
    return v / n if n > 0 else v


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = min(max(float(_unit(a) @ _unit(b)), -1.0), 1.0)
    return math.degrees(math.acos(c))


def _slerp(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    a, b = _unit(a), _unit(b)
    omega = math.acos(min(max(float(a @ b), -1.0), 1.0))
    if omega < 1e-9:
        return b
    so = math.sin(omega)
    return (math.sin((1 - s) * omega) / so) * a + (math.sin(s * omega) / so) * b


@dataclass
class GazeContext:
    """What the gaze model needs to know about the world at one instant.

    Attributes
    ----------
    t_s: time, seconds.
    eye_m: (3,) eye (head camera) centre in the robot base frame, metres.
    points_m: keypoint name -> (3,) world position, metres.
    phase: the user's phase: ``planning`` (still, before the first move), ``moving``,
        ``still`` (a pause or mode switch), ``done`` (spearing / finished).
    mode: joystick mode in force (0 x/y, 1 z/yaw, 2 rotation).
    goal: name of the morsel the user wants.
    stuck_joint: keypoint name of a joint in kinematic failure, or ``None``.
    obstacle_precarious: the user knows the obstacle is precarious.
    obstacle_clearance_m: the arm's clearance to the obstacle, m, or ``None`` (then the
        tool's distance to the obstacle's centre decides closeness).
    obstacles: a scene with several boxes: ``(name, precarious, clearance_m or None)`` per
        box (the user knows which is precarious); empty: the one box ``obstacle`` with the
        two fields above (:func:`obstacle_views`).
    resume_at_s: while the user is still (planning, a pause, a mode switch), the time they
        will move the stick again, seconds (the same person's plan: the ``taskstate``
        generator looks ahead before it); ``None`` while moving or unknown.
    """

    t_s: float
    eye_m: np.ndarray
    points_m: dict[str, np.ndarray]
    phase: str = "moving"
    mode: int = 0
    goal: str = "morsel_0"
    stuck_joint: str | None = None
    obstacle_precarious: bool = False
    obstacle_clearance_m: float | None = None
    resume_at_s: float | None = None
    obstacles: tuple = ()


def obstacle_views(ctx: "GazeContext") -> tuple:
    """Every obstacle box the user sees: ``(name, precarious, clearance_m or None)``, in scene order.

    ``ctx.obstacles`` when given, else the one box ``obstacle`` (when it is a keypoint) with
    ``ctx.obstacle_precarious`` and ``ctx.obstacle_clearance_m``.
    """
    if ctx.obstacles:
        return tuple(o for o in ctx.obstacles if o[0] in ctx.points_m)
    if "obstacle" in ctx.points_m:
        return (("obstacle", bool(ctx.obstacle_precarious), ctx.obstacle_clearance_m),)
    return ()


@dataclass(frozen=True)
class ObjectExtent:
    """Where on an object gaze can land, around its keypoint (sizes from the world geometry).

    A landing point is ``keypoint + s · u + r``: ``u`` the unit direction from the keypoint
    toward keypoint ``axis_to`` (the fork extends from its tip toward the hand), ``s`` in
    ``[0, length_m]``, ``r`` within a ball of ``radius_m`` (times
    :attr:`GazeParams.extent_spread`). The object moves and turns with its keypoints.

    Attributes
    ----------
    radius_m: half-width of the object, metres.
    length_m: extent along ``axis_to`` from the keypoint, metres (0 = a ball).
    axis_to: keypoint the object extends toward, or ``None``.
    """

    radius_m: float = 0.0
    length_m: float = 0.0
    axis_to: str | None = None


@dataclass(frozen=True)
class GazeScene:
    """The static scene a gaze model needs beyond the keypoints: object sizes and surfaces.

    Attributes
    ----------
    extents: keypoint name -> :class:`ObjectExtent`; objects not named are points.
    plate_center_m: (3,) centre of the plate's top face (off-task glances land on its rim),
        or ``None``.
    plate_radius_m: plate radius, metres.
    table_z_m: height of the table top, metres.
    """

    extents: dict[str, ObjectExtent]
    plate_center_m: np.ndarray | None = None
    plate_radius_m: float = 0.0
    table_z_m: float = 0.0


@dataclass
class GazeSampleBatch:
    """Gaze model output for a run of samples.

    Attributes
    ----------
    timestamp_s: (n,) sample times, seconds.
    point_m: (n, 3) looked-at 3-D point, robot base frame, metres.
    eye_m: (n, 3) eye centre, metres.
    target: (n,) object looked at (keypoint name or ``none``); during a saccade the
        object the saccade is heading for.
    event: (n,) ``fixation``, ``pursuit`` or ``saccade``.
    fixation_id: (n,) index of the fixation (dwell) a sample belongs to; -1 in saccades.
    """

    timestamp_s: np.ndarray
    point_m: np.ndarray
    eye_m: np.ndarray
    target: np.ndarray
    event: np.ndarray
    fixation_id: np.ndarray


@dataclass
class FixationRecord:
    """One ground-truth fixation (dwell) as planned by the model."""

    fixation_id: int
    target: str
    start_s: float
    planned_end_s: float
    reason: str  # tool, planning, goal_check, obstacle, stuck, other_morsel, off_task
    phase: str
    mode: int
    end_s: float = float("nan")


@dataclass
class SaccadeRecord:
    """One ground-truth saccade: its amplitude and the main-sequence peak velocity it used."""

    start_s: float
    duration_s: float
    amplitude_deg: float
    peak_deg_s: float


class GazeModel:
    """Generate 120 Hz gaze target points for one trial, online (the ``glance`` generator).

    Call :meth:`reset` once, then :meth:`advance` after every world step with the
    context at the new time; each call returns the samples whose times fall between the
    previous context and this one, with object positions and eye position interpolated
    linearly between the two (so pursuit is smooth, not stepped at the control rate).

    Parameters
    ----------
    params: the user's gaze behaviour.
    rng: random generator (the trial's; the model draws from it only).
    rate_hz: sample rate, Hz (Pupil Core eye cameras: 120).
    scene: object extents and surfaces (:class:`GazeScene`); ``None``: every object is
        its keypoint and off-task glances land only far from the objects.
    """

    name = "glance"

    def __init__(self, params: GazeParams, rng: np.random.Generator, *, rate_hz: float = 120.0,
                 scene: GazeScene | None = None) -> None:
        self.params = params
        self.rng = rng
        self.rate_hz = float(rate_hz)
        self.scene = scene
        self.fixations: list[FixationRecord] = []
        self.saccades: list[SaccadeRecord] = []
        self.planning_glance = False
        self._prev: GazeContext | None = None
        self._next_k = 0
        self._t0 = 0.0

    # ------------------------------------------------------------------ set-up
    def reset(self, context: GazeContext, *, planning_s: float) -> None:
        """Start a trial at ``context``; the user stays still for ``planning_s`` seconds.

        A planning glance (tool -> goal -> tool) is drawn with probability
        ``p_planning_glance`` and timed to end before the arm starts moving.
        """
        p = self.params
        self.fixations, self.saccades = [], []
        self._prev = context
        self._t0 = context.t_s
        self._next_k = 0
        self._queue: list[tuple[str, str, float]] = []  # (target, reason, duration_s)
        self._drift = np.zeros(3)
        self._fix_point_offset = np.zeros(3)
        self._aim_s = 0.0  # landing point's distance along the object's axis, m
        self._saccade: dict | None = None
        self._last_dir: np.ndarray | None = None  # last target base point
        self._last_depth = 0.6
        self.planning_glance = bool(self.rng.random() < p.p_planning_glance)
        first_tool = self._tool_name()
        self._last_point = context.points_m[first_tool]
        if self.planning_glance:
            # tool, goal, tool: three fixations and two saccades (~60 ms each) inside the pause
            budget = max(planning_s - 0.15, 3 * p.min_fixation_s)
            d = np.array([self._draw_duration() for _ in range(3)])
            if d[:2].sum() > budget - p.min_fixation_s:
                d[:2] *= (budget - p.min_fixation_s) / d[:2].sum()
                d[:2] = np.maximum(d[:2], p.min_fixation_s)
            self._queue = [(self._planning_target(context), "planning", float(d[1])), (first_tool, "planning", float(d[2]))]
            self._start_fixation(first_tool, "planning", context.t_s, float(d[0]), context)
        else:
            self._start_fixation(first_tool, "tool", context.t_s, self._draw_duration(), context)

    # ------------------------------------------------------------------ choices
    def _draw_duration(self, scale: float = 1.0, rng: np.random.Generator | None = None) -> float:
        """A fixation duration from a log-normal truncated to [min, max] (redrawn, not
        clipped, so the range ends carry no spike of durations), seconds; drawn from ``rng``
        (default: the model's own stream)."""
        p = self.params
        rng = self.rng if rng is None else rng
        for _ in range(20):
            d = p.fixation_median_s * scale * float(np.exp(rng.normal(0.0, p.fixation_sigma)))
            if p.min_fixation_s <= d <= p.max_fixation_s:
                return d
        return float(np.clip(d, p.min_fixation_s, p.max_fixation_s))

    def _planning_target(self, ctx: GazeContext) -> str:
        """The morsel in the middle of the planning glance: the goal at full informativeness;
        with less, another morsel with the probability that makes every morsel equally
        likely at 0 (:func:`morsel_glance_weights` with the planning glance's weights 1, 0).
        The draw is made only below full informativeness, so the thesis-level random
        stream is unchanged."""
        lam = self.params.goal_informativeness
        others = [n for n in ctx.points_m if n.startswith("morsel_") and n != ctx.goal]
        if lam >= 1.0 or not others:
            return ctx.goal
        w_goal, w_other = morsel_glance_weights(1.0, 0.0, len(others) + 1, lam)
        w = np.array([w_goal] + [w_other] * len(others))
        i = int(self.rng.choice(len(w), p=w / w.sum()))
        return ctx.goal if i == 0 else others[i - 1]

    def _tool_name(self) -> str:
        return TOOL_TARGETS[1] if self.rng.random() < self.params.p_fork_tip else TOOL_TARGETS[0]

    def _choose_off_tool(self, ctx: GazeContext) -> tuple[str, str]:
        """Which object an off-tool glance goes to, given what the arm is doing."""
        p = self.params
        options: list[tuple[str, str, float]] = []
        if ctx.phase == "moving":
            goal_w = p.goal_weight_rotation if ctx.mode == 2 else p.goal_weight_translation
        elif ctx.phase == "planning" and not self.planning_glance:
            # a trial without a planning glance: the goal is not looked at before moving
            goal_w = 0.0
        else:
            goal_w = p.goal_weight_still
        others = [n for n in ctx.points_m if n.startswith("morsel_") and n != ctx.goal]
        goal_w, other_w = morsel_glance_weights(goal_w, p.other_morsel_weight, len(others) + 1, p.goal_informativeness)
        options.append((ctx.goal, "goal_check", goal_w))
        for n in others:
            options.append((n, "other_morsel", other_w))
        for name, precarious, clearance in obstacle_views(ctx):
            if clearance is not None:
                close = clearance < p.obstacle_worry_clearance_m
            else:
                tool = ctx.points_m.get("fork_tip", ctx.points_m.get("end_effector"))
                dist = _norm(ctx.points_m[name] - tool) if tool is not None else np.inf
                close = dist < p.obstacle_worry_distance_m
            kind = 1.0 if precarious else 1.0 - p.obstacle_kind_link
            # worry replaces the casual weight when close, scaled by how much the kind matters
            w = max(p.obstacle_worry_weight * kind, p.obstacle_weight) if close else p.obstacle_weight
            options.append((name, "obstacle", w))
        if ctx.stuck_joint is not None and ctx.stuck_joint in ctx.points_m:
            options.append((ctx.stuck_joint, "stuck", p.stuck_weight))
        options.append((NONE_TARGET, "off_task", p.off_task_weight))
        w = np.array([o[2] for o in options], dtype=float)
        i = int(self.rng.choice(len(options), p=w / w.sum()))
        return options[i][0], options[i][1]

    def _next_target(self, ctx: GazeContext) -> tuple[str, str, float]:
        if self._queue:
            return self._queue.pop(0)
        p = self.params
        current = self.fixations[-1].target if self.fixations else TOOL_TARGETS[0]
        leave = (1.0 - p.p_tool) / p.p_tool
        if current in TOOL_TARGETS and self.rng.random() < leave:
            target, reason = self._choose_off_tool(ctx)
            # glances away from the tool are checks: a little shorter than tool fixations
            return target, reason, self._draw_duration(0.8)
        return self._tool_name(), "tool", self._draw_duration()

    def _off_task_point(self, ctx: GazeContext) -> np.ndarray:
        """Where an off-task glance lands: near the objects (the plate rim, the table beside
        the plate; share ``off_task_near_share`` when the scene is known) or on the table
        away from every keypoint."""
        p = self.params
        pts = np.array(list(ctx.points_m.values()))
        sc = self.scene
        if sc is not None and sc.plate_center_m is not None and self.rng.random() < p.off_task_near_share:
            lo, hi = p.off_task_near_gap_deg
            best, best_miss = None, np.inf
            for _ in range(12):
                ang = self.rng.uniform(0, 2 * np.pi)
                ring = np.array([np.cos(ang), np.sin(ang), 0.0])
                if self.rng.random() < 0.5:  # the plate's rim
                    cand = np.asarray(sc.plate_center_m, dtype=float) + sc.plate_radius_m * ring
                else:  # the table just beside the plate
                    cand = np.asarray(sc.plate_center_m, dtype=float) + sc.plate_radius_m * self.rng.uniform(1.15, 1.6) * ring
                    cand[2] = sc.table_z_m
                gap = min(_angle_deg(cand - ctx.eye_m, q - ctx.eye_m) for q in pts)
                miss = max(lo - gap, gap - hi, 0.0)
                if miss < best_miss:
                    best, best_miss = cand, miss
                if miss == 0.0:
                    break
            if best_miss < 0.5 * lo:
                return best
        centre = ctx.points_m.get(ctx.goal, next(iter(ctx.points_m.values())))
        best, best_gap = None, -1.0
        for _ in range(8):
            ang = self.rng.uniform(0, 2 * np.pi)
            r = self.rng.uniform(0.2, 0.35)
            cand = centre + np.array([r * np.cos(ang), r * np.sin(ang), 0.0])
            gap = min(_angle_deg(cand - ctx.eye_m, q - ctx.eye_m) for q in pts)
            if gap > best_gap:
                best, best_gap = cand, gap
            if gap > 8.0:
                break
        return best

    def _start_fixation(self, target: str, reason: str, t_s: float, duration_s: float, ctx: GazeContext,
                        *, offset: np.ndarray | None = None, fixed_point: np.ndarray | None = None,
                        aim_s: float = 0.0) -> None:
        """Begin a fixation; ``offset``/``aim_s``/``fixed_point`` carry over what a saccade aimed at."""
        p = self.params
        self.fixations.append(
            FixationRecord(len(self.fixations), target, t_s, t_s + duration_s, reason, ctx.phase, ctx.mode)
        )
        depth = self._last_depth
        if target == NONE_TARGET:
            self._fixed_point = fixed_point if fixed_point is not None else self._off_task_point(ctx)
            depth = _norm(self._fixed_point - ctx.eye_m)
        else:
            self._fixed_point = None
            if target in ctx.points_m:
                depth = _norm(ctx.points_m[target] - ctx.eye_m)
        if offset is None:
            if target == NONE_TARGET or target not in ctx.points_m:
                aim_s, offset = 0.0, self._aim_error(depth)
            else:
                aim_s, offset = self._draw_landing(target, ctx.points_m, ctx.eye_m)
        self._fix_point_offset = offset
        self._aim_s = float(aim_s)
        self._drift = np.zeros(3)
        self._last_dir = None

    def _aim_error(self, depth_m: float) -> np.ndarray:
        """The saccade's aiming error at a distance, metres: normal, truncated at 2 s.d. per axis."""
        sd = math.radians(self.params.landing_error_deg) * depth_m
        return np.clip(self.rng.normal(0.0, sd, 3), -2.0 * sd, 2.0 * sd)

    def _extent(self, target: str) -> ObjectExtent | None:
        return None if self.scene is None else self.scene.extents.get(target)

    def _axis(self, target: str, points: dict[str, np.ndarray]) -> np.ndarray | None:
        ext = self._extent(target)
        if ext is None or ext.axis_to is None or ext.length_m <= 0 or ext.axis_to not in points:
            return None
        return _unit(points[ext.axis_to] - points[target])

    def _landing_at(self, target: str, points: dict[str, np.ndarray], aim_s: float, offset: np.ndarray) -> np.ndarray:
        """The 3-D landing point ``keypoint + s · axis + offset`` on the object now."""
        base = points[target]
        axis = self._axis(target, points) if aim_s else None
        return base + offset if axis is None else base + aim_s * axis + offset

    def _draw_landing(self, target: str, points: dict[str, np.ndarray], eye: np.ndarray, *,
                      previous: np.ndarray | None = None) -> tuple[float, np.ndarray]:
        """A landing point on the object's extent: (distance along its axis, m; 3-D offset, m).

        With ``previous`` (the current landing point, a refixation), points are redrawn on
        the same object until one is ``refixation_min_step_deg`` away (the farthest of a
        dozen draws when the object is too small for that): the landing moves, but only
        within the object, so refixations cannot walk away from it.
        """
        p = self.params
        ext = self._extent(target) or ObjectExtent()
        depth = _norm(points[target] - eye)
        radius = ext.radius_m * p.extent_spread
        length = ext.length_m * p.extent_spread if self._axis(target, points) is not None else 0.0
        best, best_step = None, -1.0
        for _ in range(1 if previous is None else 12):
            s = float(self.rng.uniform(0.0, length)) if length > 0 else 0.0
            ball = np.zeros(3)
            if radius > 0:
                d = self.rng.normal(size=3)
                ball = _unit(d) * radius * float(self.rng.random()) ** (1.0 / 3.0)  # uniform in the ball
            off = ball + self._aim_error(depth)
            if previous is None:
                return s, off
            step = _angle_deg(previous - eye, self._landing_at(target, points, s, off) - eye)
            if step > best_step:
                best, best_step = (s, off), step
            if step >= p.refixation_min_step_deg:
                break
        return best

    def _target_point(self, target: str, points: dict[str, np.ndarray]) -> np.ndarray:
        if target == NONE_TARGET or target not in points:
            return self._fixed_point if self._fixed_point is not None else self._last_point
        return points[target]

    def _gaze_point(self, target: str, points: dict[str, np.ndarray]) -> np.ndarray:
        """Where the current aim lands on ``target`` now (its keypoint moved with it)."""
        if target == NONE_TARGET or target not in points:
            return self._target_point(target, points) + self._fix_point_offset
        return self._landing_at(target, points, self._aim_s, self._fix_point_offset)

    # ------------------------------------------------------------------ generation
    def advance(self, context: GazeContext) -> GazeSampleBatch:
        """Samples with times in [previous context time, ``context.t_s``)."""
        if self._prev is None:
            raise RuntimeError("GazeModel.advance called before reset")
        prev = self._prev
        dt_ctx = context.t_s - prev.t_s
        times = []
        while True:
            t = self._t0 + self._next_k / self.rate_hz
            if t >= context.t_s:
                break
            times.append(t)
            self._next_k += 1
        n = len(times)
        out_pt = np.zeros((n, 3))
        out_eye = np.zeros((n, 3))
        targets, events, ids = [], [], np.zeros(n, dtype=np.int64)
        names = [k for k in context.points_m if k in prev.points_m]
        if n:
            # linear interpolation of every object and the eye between the two contexts
            a = np.zeros(n) if dt_ctx <= 0 else (np.array(times) - prev.t_s) / dt_ctx
            p0 = np.array([prev.points_m[k] for k in names])
            p1 = np.array([context.points_m[k] for k in names])
            pts_all = (1 - a)[:, None, None] * p0[None] + a[:, None, None] * p1[None]
            eyes = (1 - a)[:, None] * prev.eye_m[None] + a[:, None] * context.eye_m[None]
        for i, t in enumerate(times):
            pts = dict(zip(names, pts_all[i]))
            eye = eyes[i]
            pt, target, event, fid = self._sample(t, pts, eye, context)
            out_pt[i], out_eye[i] = pt, eye
            targets.append(target)
            events.append(event)
            ids[i] = fid
        self._prev = context
        return GazeSampleBatch(np.array(times), out_pt, out_eye, np.array(targets, dtype=object),
                               np.array(events, dtype=object), ids)

    def _sample(self, t: float, pts: dict[str, np.ndarray], eye: np.ndarray, ctx: GazeContext):
        p = self.params
        dt = 1.0 / self.rate_hz
        if self._saccade is not None:
            s = self._saccade
            if t < s["start"] + s["duration"]:
                goal_dir = self._gaze_point(s["target"], pts) - eye
                tau = (t - s["start"]) / s["duration"]
                d = _slerp(s["from_dir"], goal_dir, _minjerk(tau))
                depth = (1 - tau) * s["from_depth"] + tau * _norm(goal_dir)
                pt = eye + d * depth
                self._last_point = pt
                return pt, s["target"], SACCADE, -1
            # saccade over: the fixation it was heading for starts now
            self._saccade = None
            self._start_fixation(s["target"], s["reason"], t, s["fix_duration"], ctx,
                                 offset=self._fix_point_offset, fixed_point=s["fixed_point"], aim_s=self._aim_s)
        fix = self.fixations[-1]
        if t >= fix.planned_end_s:
            fix.end_s = t
            target, reason, duration = self._next_target(ctx)
            cur_pt = self._last_point
            if target == NONE_TARGET or target not in pts:
                next_pt = self._off_task_point(ctx) if target == NONE_TARGET else self._target_point(target, pts)
                aim_s, offset = 0.0, self._aim_error(_norm(next_pt - eye))
                landing = next_pt + offset
            else:
                next_pt = pts[target]
                # a refixation on the same object (a catch-up saccade in pursuit) moves to
                # a new point on the same object, so that the dwell boundary is visible
                previous = cur_pt if target == fix.target else None
                aim_s, offset = self._draw_landing(target, pts, eye, previous=previous)
                landing = self._landing_at(target, pts, aim_s, offset)
            amp = _angle_deg(cur_pt - eye, landing - eye)
            if amp < 0.5:
                # same object again: a refixation without a visible saccade
                self._start_fixation(target, reason, t, duration, ctx, offset=offset, aim_s=aim_s,
                                     fixed_point=next_pt if target == NONE_TARGET else None)
            else:
                dur = saccade_duration_s(amp, p.saccade_v0_deg_s, p.saccade_c_deg)
                self.saccades.append(SaccadeRecord(t, dur, amp, float(main_sequence_peak_deg_s(amp, p.saccade_v0_deg_s, p.saccade_c_deg))))
                self._saccade = dict(start=t, duration=dur, target=target, reason=reason, fix_duration=duration,
                                     from_dir=_unit(cur_pt - eye), from_depth=_norm(cur_pt - eye),
                                     fixed_point=next_pt if target == NONE_TARGET else None)
                if target == NONE_TARGET:
                    self._fixed_point = next_pt
                self._fix_point_offset = offset
                self._aim_s = aim_s
                return self._sample(t, pts, eye, ctx)
            fix = self.fixations[-1]
        # fixation: object point + landing offset + slow drift
        depth = max(_norm(self._target_point(fix.target, pts) - eye), 0.05)
        self._drift += self.rng.normal(0.0, math.radians(p.drift_deg) * depth * math.sqrt(dt / 0.5), 3)
        self._drift *= 1.0 - dt / 0.5  # mean-reverting: drift stays around drift_deg
        base = self._target_point(fix.target, pts)
        pt = self._gaze_point(fix.target, pts) + self._drift
        event = FIXATION
        if self._last_dir is not None and fix.target != NONE_TARGET:
            # the target's own motion as seen from the eye; the eye's (head's) motion is
            # left out, because a fixation on a still point during head motion is VOR
            speed = _angle_deg(self._last_dir - eye, base - eye) / dt
            if speed > p.pursuit_threshold_deg_s:
                event = PURSUIT
        self._last_dir = base.copy()
        self._last_point = pt
        self._last_depth = depth
        return pt, fix.target, event, fix.fixation_id

    def finish(self, t_s: float) -> None:
        """Close the last fixation at the end of the trial."""
        if self.fixations and not np.isfinite(self.fixations[-1].end_s):
            self.fixations[-1].end_s = float(t_s)
