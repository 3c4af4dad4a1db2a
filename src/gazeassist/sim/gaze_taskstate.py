"""Simulated gaze from a task-state process (the ``taskstate`` generator, the default).

The ``glance`` generator (:class:`~gazeassist.sim.gaze_model.GazeModel`) draws every
off-tool glance independently, the goal with one weight and every other morsel with an
equal share: that *is* the constant gaze goal model's form, so a study run on it tests
the estimator on its own assumptions. This generator is built instead from what is known
of eye–hand coordination in manipulation, and none of the gaze goal models assume it:

- **A task state drives where the eyes go.** ``plan`` (still before the first move),
  ``reach`` (moving, far from the goal), ``align`` (moving within
  :attr:`TaskStateParams.align_distance_m` of the goal, or turning the fork in the
  rotation mode), ``pause`` (the stick let go: a pause or a mode switch, read from the
  joystick side of the same simulated person), ``correct`` (the fork moves away from the
  goal), ``spear`` (done). How often the eyes leave the tool, and what for, depends on it.
- **Look-ahead fixations.** Before the hand moves again (the end of the planning pause,
  of a pause, of a mode switch) the eyes go to the next target some hundreds of ms ahead
  (Johansson et al. 2001, *J. Neurosci.* 21:6917; Land & Hayhoe 2001, *Vision Res.*
  41:3559: gaze leads the hand to the next landmark by ~0.5–1 s). Gaze therefore depends on
  the joystick: goal evidence from the eyes bunches where the stick is idle.
- **Distractor glances** go to non-goal morsels by their *salience* (drawn per trial and
  morsel) and their *proximity to the fork's path* (the segment from the fork along its
  current heading, as far as the goal is; fork to goal while still): a morsel the fork
  passes close to or heads toward draws looks. The eyes follow the hand, so when the
  hand drifts toward a distractor both the stick and the eyes point at it (conditional
  independence of gaze and joystick given the goal fails, as it does in people).
- **Temporal correlation.** A glance away often *returns* to what the previous glance
  away looked at (refixation of an object of interest), and dwell on the goal and tool
  grows with the difficulty of the moment (closeness to the goal, alignment; Johansson
  et al. 2001: fixations last until the hand reaches the landmark's precision zone).
- **Obstacle glances** (:meth:`TaskStateGazeModel.obstacle_worry`), from their own random
  stream so that a scene without an obstacle gives the same fixations as before they
  existed. People fixate the obstacle a moving hand must clear, before the hand gets
  there, and leave it once it is passed (Johansson et al. 2001: gaze goes to the
  obstacle's tip on the way, "landmarks" where contact is to be avoided; Land & Hayhoe
  2001: look-ahead to what the next part of the action depends on). Here a worry
  ``w = obstacle_worry_weight x kind x proximity`` (kind: 1 for a precarious obstacle,
  ``1 - obstacle_kind_link`` for a safe one; proximity 1 while the arm, or the fork's
  path ahead, is within the user's ``obstacle_worry_clearance_m`` of the box, falling off
  smoothly beyond) gives a look during planning with probability
  ``w / (w + obstacle_plan_half)`` and, at every fixation that starts from the tool, a
  check with probability ``w / (w + obstacle_check_half)``; worried looks last longer.
  How much a user looks is therefore graded by their worry weight and how close the
  arm comes, not switched on by a threshold.
- **Per-user goal share.** How goal-directed a user's task glances are is drawn per user
  from a wide range (:func:`sample_taskstate_params`), not fixed near one number.

The thesis figures it keeps (the seed's Sec. 3.2.4, DESIGN.md "Thesis gaze behaviour"):
68.1 ± 2.1 % of fixations on the end-effector or tool (the per-user
:attr:`GazeParams.p_tool` sets the leave odds; the state multipliers average to ~1), a
planning glance in 76 % of trials (:attr:`GazeParams.p_planning_glance`), monitoring
glances more frequent in translation than rotation (the ``rotation`` leave multiplier is
below the ``translation`` one), fixations 200–1200 ms (the glance generator's truncated
log-normal, scaled by difficulty and clipped to the same range). Tested in
``tests/sim/test_sim_gaze_taskstate.py``.

Informativeness (:attr:`GazeParams.goal_informativeness`, the study's knob, shared with
``glance``): at 1 goal-directed glances go to the goal; at 0 every goal-directed glance
(planning and look-ahead fixations included) goes to a uniformly drawn morsel and the path
proximity stops steering distractor glances, so gaze says nothing about the goal; in
between, the linear mix. Everything else (how often, how long, returns) stays.

The sample-level machinery (saccades on the main sequence, pursuit, VOR, landing points
on objects' extents, off-task landings) is the glance generator's, inherited.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gazeassist.sim.gaze_model import NONE_TARGET, TOOL_TARGETS, GazeContext, GazeModel, GazeParams, GazeScene, obstacle_views


@dataclass(frozen=True)
class TaskStateParams:
    """One user's task-state gaze behaviour (beside the shared :class:`GazeParams`).

    Sources: [J01] Johansson, Westling, Bäckström & Flanagan 2001, *Eye–hand coordination
    in object manipulation*, J. Neurosci. 21:6917; [LH01] Land & Hayhoe 2001, *In what ways
    do eye movements contribute to everyday activities?*, Vision Res. 41:3559; [T] the seed
    thesis' Sec. 3.2.4 figures. "assumed" = no published number; chosen so the thesis
    figures hold, and varied across users where it matters.

    Attributes
    ----------
    goal_share: share of *task* glances (off-tool glances that are not off-task, obstacle
        or stuck-joint checks) that go to the goal rather than a distractor morsel; drawn
        per user from a wide range (assumed: 0.25–0.9).
    p_lookahead: probability that the first movement of a trial (after the planning
        pause) is preceded by a look-ahead fixation ([J01], [LH01]: gaze leads the hand; the
        probability is assumed).
    p_lookahead_switch: the same after a pause or a mode switch (assumed; lower: the
        target is already known, and the eyes often stay on the tool).
    lookahead_lead_s: (low, high) how long before the hand moves the look-ahead fixation
        starts, seconds ([J01], [LH01]: ~0.3–1 s).
    lookahead_goal_bonus: the look-ahead goes to the goal with probability
        ``min(1, goal_share + lookahead_goal_bonus)`` (assumed: the next target of the hand
        is the goal more reliably than a monitoring glance is).
    p_return: a glance away returns to the previous glance away's morsel with this
        probability (assumed; refixations of objects of interest).
    salience_sigma: log-normal s.d. of a morsel's salience, drawn per trial (assumed).
    path_sigma_m: s.d. of the Gaussian fall-off of a distractor's draw with its distance
        from the fork's path to the goal, metres (assumed; about the fork's reach).
    path_weight: extra weight of a distractor right on the path (assumed).
    align_distance_m: the fork is "aligning" within this distance of the goal, m (assumed;
        the precision zone of [J01] scaled to a 1 cm tolerance).
    dwell_difficulty_gain: fixation durations on the goal and tool are scaled by
        ``1 + gain · difficulty``, difficulty in [0, 1] rising as the fork nears the goal
        ([J01]: dwell lasts until the precision zone is reached; the gain is assumed).
    leave_translation, leave_rotation, leave_pause, leave_plan, leave_correct: multipliers
        of the odds of leaving the tool by state ([T]: monitoring more in translation than
        rotation; pause: the eyes are free while the hand is idle, [LH01]: gaze moves on
        to the next sub-task when the hand's current one ends, so glances away bunch at
        pauses and mode switches (this makes gaze depend on the joystick); correction: the
        goal is checked when the fork heads the wrong way; values assumed; the pull of
        :meth:`TaskStateGazeModel._leave_odds` keeps the trial's tool share the user's).
    goal_share_pause: factor on ``goal_share`` while the stick is idle (assumed: re-planning
        glances at the goal at a mode switch).
    obstacle_plan_half: worry at which a planning look at the obstacle has probability 1/2
        (assumed; [J01]: obstacles on the way are fixated before the hand moves past them,
        [LH01]: look-ahead to what the action will depend on).
    obstacle_check_half: worry at which a fixation starting from the tool goes to the
        obstacle with probability 1/2 (assumed; with the study's worry weights 0.8–2.5 a
        worried user checks every ~3rd–6th fixation while close).
    obstacle_falloff_m: s.d. of the Gaussian fall-off of the proximity beyond the user's
        worry clearance, m (assumed: a few cm, so looks fade rather than stop at a line).
    obstacle_dwell_gain: worried looks last ``1 + gain · w / (w + obstacle_check_half)``
        times a check's usual duration ([J01]: gaze stays on the landmark until the hand
        has cleared it; the gain is assumed).
    """

    goal_share: float = 0.6
    p_lookahead: float = 0.8
    p_lookahead_switch: float = 0.3
    lookahead_lead_s: tuple[float, float] = (0.3, 0.8)
    lookahead_goal_bonus: float = 0.1
    p_return: float = 0.35
    salience_sigma: float = 0.6
    path_sigma_m: float = 0.04
    path_weight: float = 2.5
    align_distance_m: float = 0.06
    dwell_difficulty_gain: float = 0.6
    leave_translation: float = 0.75
    leave_rotation: float = 0.25
    leave_pause: float = 2.0
    leave_plan: float = 0.8
    leave_correct: float = 1.3
    goal_share_pause: float = 1.15
    obstacle_plan_half: float = 1.0
    obstacle_check_half: float = 4.0
    obstacle_falloff_m: float = 0.03
    obstacle_dwell_gain: float = 1.0

    def __post_init__(self) -> None:
        for name in ("goal_share", "p_lookahead", "p_lookahead_switch", "p_return"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {v}")
        lo, hi = self.lookahead_lead_s
        if not 0 <= lo < hi:
            raise ValueError(f"lookahead_lead_s must be (low, high) with 0 <= low < high, got {self.lookahead_lead_s}")
        if self.path_sigma_m <= 0 or self.align_distance_m <= 0:
            raise ValueError("path_sigma_m and align_distance_m must be > 0")
        for name in ("obstacle_plan_half", "obstacle_check_half", "obstacle_falloff_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.obstacle_dwell_gain < 0:
            raise ValueError(f"obstacle_dwell_gain must be >= 0, got {self.obstacle_dwell_gain}")


def sample_taskstate_params(rng: np.random.Generator) -> TaskStateParams:
    """A population member: the goal share from a wide range, the rest around the defaults."""
    return TaskStateParams(
        goal_share=float(rng.uniform(0.25, 0.9)),
        p_lookahead=float(rng.uniform(0.6, 0.95)),
        p_lookahead_switch=float(rng.uniform(0.15, 0.45)),
        p_return=float(rng.uniform(0.2, 0.5)),
        path_weight=float(rng.uniform(1.0, 4.0)),
        dwell_difficulty_gain=float(rng.uniform(0.3, 0.9)),
    )


#: Key of the obstacle glances' random stream (appended to the gaze stream's spawn key).
_OBSTACLE_STREAM_KEY = 0x0B57
#: Half-width of the obstacle box when the scene gives no extent, m (the shipped box: 6 cm).
_OBSTACLE_HALF_WIDTH_M = 0.03

#: Strength of the pull of the running tool share toward the user's (per unit of share).
_SHARE_PULL = 15.0


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    """Distance from point ``p`` to the segment ``a``–``b``, metres (horizontal plane)."""
    p, a, b = p[:2], a[:2], b[:2]
    ab = b - a
    n2 = float(ab @ ab)
    s = 0.0 if n2 < 1e-12 else min(max(float((p - a) @ ab) / n2, 0.0), 1.0)
    d = p - (a + s * ab)
    return math.sqrt(float(d @ d))


class TaskStateGazeModel(GazeModel):
    """The task-state generator (see the module docstring); same interface as :class:`GazeModel`.

    Parameters
    ----------
    params: the user's shared gaze parameters (tool share, planning glance, durations,
        landing, informativeness).
    taskstate: the task-state parameters.
    rng, rate_hz, scene: as :class:`GazeModel`.
    """

    name = "taskstate"

    def __init__(self, params: GazeParams, rng: np.random.Generator, *, taskstate: TaskStateParams | None = None,
                 rate_hz: float = 120.0, scene: GazeScene | None = None) -> None:
        super().__init__(params, rng, rate_hz=rate_hz, scene=scene)
        self.taskstate = taskstate if taskstate is not None else TaskStateParams()
        self.state_log: list[tuple[float, str]] = []  # (t_s, task state) at every change

    # ------------------------------------------------------------------ set-up
    def reset(self, context: GazeContext, *, planning_s: float) -> None:  # noqa: D102 - see GazeModel.reset
        self._salience: dict[str, float] = {}
        self._last_away: str | None = None
        self._lookahead_for: float | None = None  # resume time a look-ahead was made for
        self._prev_tool: np.ndarray | None = None
        self._prev_goal_dist: float | None = None
        self._state = "plan"
        self.state_log = [(float(context.t_s), "plan")]
        for n in context.points_m:
            if n.startswith("morsel_"):
                self._salience[n] = float(np.exp(self.rng.normal(0.0, self.taskstate.salience_sigma)))
        super().reset(context, planning_s=planning_s)
        self._n_resets = getattr(self, "_n_resets", 0) + 1
        self._obst_rng = self._obstacle_stream() if obstacle_views(context) else None
        if self._obst_rng is not None:
            self._plan_obstacle_look(context)

    # ------------------------------------------------------------------ obstacle glances
    def _obstacle_stream(self) -> np.random.Generator:
        """The obstacle glances' own random stream, a pure function of the gaze stream's seed
        (no draw from ``self.rng``, no spawn that would change the trial's other children):
        the goal-related fixations of a scene without an obstacle stay what they were."""
        seq = getattr(self.rng.bit_generator, "seed_seq", None)
        if isinstance(seq, np.random.SeedSequence):
            key = tuple(seq.spawn_key) + (_OBSTACLE_STREAM_KEY, self._n_resets)
            return np.random.default_rng(np.random.SeedSequence(seq.entropy, spawn_key=key))
        return np.random.default_rng(int(self.rng.integers(2**63)))  # a generator without a seed sequence

    def obstacle_worry(self, ctx: GazeContext, name: str | None = None) -> float:
        """w = worry weight x kind x proximity (module docstring) of box ``name`` (default: the
        first box); 0 without an obstacle.

        Proximity is 1 while the nearer of the arm's clearance (the context's, else the
        tool's distance to the box) and the fork's path ahead (:meth:`_path_end`, less
        the box's half-width) is within the user's worry clearance, and falls off as a
        Gaussian of s.d. :attr:`TaskStateParams.obstacle_falloff_m` beyond it.
        """
        views = obstacle_views(ctx)
        view = next((v for v in views if name is None or v[0] == name), None)
        return 0.0 if view is None else self._worry(ctx, *view)

    def obstacle_worries(self, ctx: GazeContext) -> dict[str, float]:
        """:meth:`obstacle_worry` of every box (name -> w)."""
        return {v[0]: self._worry(ctx, *v) for v in obstacle_views(ctx)}

    def _worry(self, ctx: GazeContext, name: str, precarious: bool, clearance_m: float | None) -> float:
        obst = ctx.points_m.get(name)
        tool = self._tool(ctx)
        if obst is None or tool is None:
            return 0.0
        p, ts = self.params, self.taskstate
        kind = 1.0 if precarious else 1.0 - p.obstacle_kind_link
        if p.obstacle_worry_weight <= 0 or kind <= 0:
            return 0.0
        half = self._box_half(name)
        d = obst - tool
        clearance = clearance_m if clearance_m is not None else max(math.sqrt(float(d @ d)) - half, 0.0)
        excess = max(min(clearance, self._path_gap(ctx, obst, half)) - p.obstacle_worry_clearance_m, 0.0)
        return p.obstacle_worry_weight * kind * math.exp(-0.5 * (excess / ts.obstacle_falloff_m) ** 2)

    def _box_half(self, name: str) -> float:
        ext = self._extent(name)
        return ext.radius_m if ext is not None and ext.radius_m > 0 else _OBSTACLE_HALF_WIDTH_M

    def _path_gap(self, ctx: GazeContext, point: np.ndarray, half: float) -> float:
        """Distance from the fork's path ahead (tool to :meth:`_path_end`) to a box of half-width ``half``, m."""
        tool, end = self._tool(ctx), self._path_end(ctx)
        if tool is None or end is None:
            return math.inf
        return max(_segment_distance(point, tool, end) - half, 0.0)

    def _pick_worried(self, worries: dict[str, float]) -> str:
        """The box a worried look goes to: the only worrying one, else by worry (the obstacle stream's draw)."""
        names = [n for n, w in worries.items() if w > 0]
        if len(names) == 1:
            return names[0]
        w = np.array([worries[n] for n in names])
        return names[int(self._obst_rng.choice(len(names), p=w / w.sum()))]

    def _obstacle_duration(self, worry: float) -> float:
        """A worried look's duration: a check's (0.8 x the user's median), longer with worry,
        truncated to the user's range by redrawing (the obstacle stream's draws)."""
        ts = self.taskstate
        scale = 0.8 * (1.0 + ts.obstacle_dwell_gain * worry / (worry + ts.obstacle_check_half))
        return self._draw_duration(scale, rng=self._obst_rng)

    def _plan_obstacle_look(self, ctx: GazeContext) -> None:
        """During planning, a look at a worrying obstacle with probability w / (w + plan_half)
        (w summed over the boxes; the look goes to one box by its worry): after the planning
        glance's goal fixation, else right after the first tool fixation."""
        worries = self.obstacle_worries(ctx)
        w = sum(worries.values())
        if w <= 0 or self._obst_rng.random() >= w / (w + self.taskstate.obstacle_plan_half):
            return
        name = self._pick_worried(worries)
        look = (name, "obstacle_plan", self._obstacle_duration(worries[name]))
        self._queue.insert(1 if self._queue else 0, look)

    def _obstacle_check(self, ctx: GazeContext) -> tuple[str, str, float] | None:
        """From the tool, a check of a worrying obstacle with probability w / (w + check_half)
        (w summed over the boxes; the check goes to one box by its worry)."""
        if self._obst_rng is None:
            return None
        worries = self.obstacle_worries(ctx)
        w = sum(worries.values())
        if w <= 0 or self._obst_rng.random() >= w / (w + self.taskstate.obstacle_check_half):
            return None
        name = self._pick_worried(worries)
        return name, "obstacle", self._obstacle_duration(worries[name])

    def _casual_box(self, ctx: GazeContext, views: tuple) -> str:
        """The box a casual look goes to: the only one, else by proximity to the fork's path
        (the morsel distractors' rule, :attr:`TaskStateParams.path_weight` and ``path_sigma_m``),
        whatever the boxes' kinds: looking at a box is not by itself concern."""
        if len(views) == 1:
            return views[0][0]
        ts = self.taskstate
        w = []
        for name, _, _ in views:
            gap = self._path_gap(ctx, ctx.points_m[name], self._box_half(name))
            w.append(1.0 + ts.path_weight * (math.exp(-0.5 * (gap / ts.path_sigma_m) ** 2) if math.isfinite(gap) else 0.0))
        w = np.asarray(w)
        return views[int(self.rng.choice(len(views), p=w / w.sum()))][0]

    # ------------------------------------------------------------------ the task state
    def _tool(self, ctx: GazeContext) -> np.ndarray | None:
        return ctx.points_m.get("fork_tip", ctx.points_m.get("end_effector"))

    def _goal_distance(self, ctx: GazeContext) -> float:
        tool, goal = self._tool(ctx), ctx.points_m.get(ctx.goal)
        if tool is None or goal is None:
            return float("inf")
        d = tool - goal
        return math.sqrt(float(d @ d))

    def task_state(self, ctx: GazeContext) -> str:
        """``plan``, ``reach``, ``align``, ``pause``, ``correct`` or ``spear`` (see the module docstring)."""
        if ctx.phase == "done":
            return "spear"
        if ctx.phase == "planning":
            return "plan"
        if ctx.phase == "still":
            return "pause"
        dist = self._goal_distance(ctx)
        prev, self._prev_goal_dist = self._prev_goal_dist, dist
        if prev is not None and dist > prev + 0.002 and dist > self.taskstate.align_distance_m:
            return "correct"  # heading away from the goal by more than 2 mm between looks
        if ctx.mode == 2 or dist < self.taskstate.align_distance_m:
            return "align"
        return "reach"

    def _difficulty(self, ctx: GazeContext) -> float:
        """0 far from the goal, rising to 1 at it (over twice the align distance)."""
        d = self._goal_distance(ctx)
        return float(np.clip(1.0 - d / (2.0 * self.taskstate.align_distance_m), 0.0, 1.0))

    # ------------------------------------------------------------------ choices
    def _goal_directed_target(self, ctx: GazeContext) -> str:
        """The goal at informativeness 1; a uniform morsel at 0; the mix in between."""
        lam = self.params.goal_informativeness
        morsels = [n for n in ctx.points_m if n.startswith("morsel_")]
        if lam >= 1.0 or len(morsels) < 2 or self.rng.random() < lam:
            return ctx.goal
        return morsels[int(self.rng.integers(len(morsels)))]

    def _planning_target(self, ctx: GazeContext) -> str:  # the middle of the planning glance
        return self._goal_directed_target(ctx)

    def _path_end(self, ctx: GazeContext) -> np.ndarray | None:
        """Where the fork is heading: along its current motion (as far as the goal is) while it
        moves, else the goal. The eyes follow the hand's actual heading, so a hand drifting
        toward a distractor draws the eyes there too: gaze and joystick err together."""
        tool, goal = self._tool(ctx), ctx.points_m.get(ctx.goal)
        if tool is None or goal is None:
            return goal
        prev = self._prev
        prev_tool = None if prev is None else prev.points_m.get("fork_tip", prev.points_m.get("end_effector"))
        dt = ctx.t_s - prev.t_s if prev is not None else 0.0
        if prev_tool is not None and dt > 1e-6:
            v = (tool - prev_tool) / dt
            v[2] = 0.0
            speed = math.sqrt(float(v @ v))
            if speed > 0.01:  # moving more than 1 cm/s in the plane
                d = goal - tool
                return tool + v / speed * math.sqrt(float(d[:2] @ d[:2]))
        return goal

    def _distractor(self, ctx: GazeContext) -> str | None:
        """A non-goal morsel by salience and (scaled by informativeness) proximity to the fork's path.

        Below informativeness 1 the "distractor" is, with probability 1 − λ, a uniformly
        drawn morsel (the goal included): otherwise at λ = 0 the goal would draw *fewer*
        glances than the others, which is information too.
        """
        ts = self.taskstate
        others = [n for n in ctx.points_m if n.startswith("morsel_") and n != ctx.goal]
        if not others:
            return None
        lam = self.params.goal_informativeness
        if lam < 1.0 and self.rng.random() >= lam:
            morsels = [n for n in ctx.points_m if n.startswith("morsel_")]
            return morsels[int(self.rng.integers(len(morsels)))]
        tool, goal = self._tool(ctx), self._path_end(ctx)
        w = []
        for n in others:
            near = 0.0
            if tool is not None and goal is not None:
                d = _segment_distance(ctx.points_m[n], tool, goal)
                near = math.exp(-0.5 * (d / ts.path_sigma_m) ** 2)
            w.append(self._salience.get(n, 1.0) * (1.0 + lam * ts.path_weight * near))
        w = np.asarray(w)
        return others[int(self.rng.choice(len(others), p=w / w.sum()))]

    def _task_glance(self, ctx: GazeContext, state: str) -> tuple[str, str]:
        """A glance at a morsel: a return to the last one, the goal, or a distractor."""
        ts = self.taskstate
        if self._last_away is not None and self._last_away in ctx.points_m and self.rng.random() < ts.p_return:
            return self._last_away, "return"
        share = ts.goal_share * (ts.goal_share_pause if state == "pause" else 1.0)
        if self.rng.random() < min(share, 1.0):
            return self._goal_directed_target(ctx), "goal_check"
        d = self._distractor(ctx)
        return (d, "other_morsel") if d is not None else (self._goal_directed_target(ctx), "goal_check")

    def _choose_off_tool(self, ctx: GazeContext) -> tuple[str, str]:
        """What a glance away from the tool goes to: obstacle, stuck joint, off task, or a morsel."""
        p = self.params
        state = self._state
        # a casual look at an obstacle, whatever its kind (each box its own weight); worried
        # looks are the obstacle stream's (:meth:`_obstacle_check`), drawn before the eyes
        # decide to leave the tool
        views = obstacle_views(ctx)
        w_obst = p.obstacle_weight * len(views)
        w_stuck = p.stuck_weight if ctx.stuck_joint is not None and ctx.stuck_joint in ctx.points_m else 0.0
        w_off = p.off_task_weight
        # a task glance carries the weight the glance generator gives all morsel glances together
        w_task = p.goal_weight_translation + p.other_morsel_weight
        if state == "plan" and not self.planning_glance:
            w_task *= 0.3  # no planning glance this trial: the morsels are rarely looked at before moving
        w = np.array([w_obst, w_stuck, w_off, w_task])
        k = int(self.rng.choice(4, p=w / w.sum()))
        if k == 0:
            return self._casual_box(ctx, views), "obstacle"
        if k == 1:
            return str(ctx.stuck_joint), "stuck"
        if k == 2:
            return NONE_TARGET, "off_task"
        return self._task_glance(ctx, state)

    def _leave_odds(self, state: str) -> float:
        """Odds of leaving the tool now: the state's multiplier times the user's base odds,
        times a pull back toward the user's tool share (the eyes return to the tool by
        need when they have been away a lot, e.g. after several look-ahead fixations;
        assumed, it keeps the thesis share whatever the trial's pauses and switches)."""
        ts = self.taskstate
        m = {"reach": ts.leave_translation, "align": ts.leave_rotation if self._mode == 2 else ts.leave_translation,
             "pause": ts.leave_pause, "plan": ts.leave_plan, "correct": ts.leave_correct, "spear": 0.5}[state]
        p_tool = self.params.p_tool
        return m * (1.0 - p_tool) / p_tool * math.exp(_SHARE_PULL * (self._tool_share() - p_tool))

    def _tool_share(self) -> float:
        """The trial's share of tool fixations so far, with 4 pseudo-fixations at the user's share."""
        p_tool = self.params.p_tool
        n_tool = sum(1 for f in self.fixations if f.target in TOOL_TARGETS)
        return (n_tool + 4.0 * p_tool) / (len(self.fixations) + 4.0)

    def _next_target(self, ctx: GazeContext) -> tuple[str, str, float]:
        ts = self.taskstate
        self._mode = ctx.mode
        state = self.task_state(ctx)
        if state != self._state:
            self._state = state
            self.state_log.append((float(ctx.t_s), state))
        if self._queue:
            return self._queue.pop(0)
        current = self.fixations[-1].target if self.fixations else TOOL_TARGETS[0]
        t = float(ctx.t_s)
        resume = ctx.resume_at_s
        if (state in ("plan", "pause") and resume is not None and self._lookahead_for != resume
                and 0.15 < resume - t <= ts.lookahead_lead_s[1]):
            self._lookahead_for = resume
            p_look = ts.p_lookahead if state == "plan" else ts.p_lookahead_switch
            if state != "plan":  # the same pull toward the user's tool share as glances away
                p_look = min(1.0, p_look * math.exp(_SHARE_PULL * (self._tool_share() - self.params.p_tool)))
            if self.rng.random() < p_look and resume - t >= ts.lookahead_lead_s[0] * self.rng.random():
                # the eyes go to the hand's next target before it moves, and stay a little into the motion
                if self.rng.random() < min(1.0, ts.goal_share + ts.lookahead_goal_bonus):
                    target = self._goal_directed_target(ctx)
                else:
                    target = self._distractor(ctx) or self._goal_directed_target(ctx)
                dur = float(np.clip(resume - t + self.rng.uniform(0.1, 0.4), self.params.min_fixation_s,
                                    self.params.max_fixation_s))
                self._last_away = target
                return target, "lookahead", dur
        if current in TOOL_TARGETS and (look := self._obstacle_check(ctx)) is not None:
            return look
        difficulty = self._difficulty(ctx)
        if current in TOOL_TARGETS and self.rng.random() < min(self._leave_odds(state), 0.95):
            target, reason = self._choose_off_tool(ctx)
            if target.startswith("morsel_"):
                self._last_away = target
            scale = 0.8 * (1.0 + ts.dwell_difficulty_gain * difficulty if target == ctx.goal else 1.0)
            return target, reason, self._draw_duration(scale)
        return self._tool_name(), "tool", self._draw_duration(1.0 + ts.dwell_difficulty_gain * difficulty)
