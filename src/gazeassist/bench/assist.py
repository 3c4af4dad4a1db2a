"""``gazeassist bench assist``: the time of one shared-autonomy control step, beside an ada-shaped baseline.

One control step = joystick belief update (:class:`JoystickGoalBelief`) + gaze belief
(the streaming :class:`~gazeassist.intent.gaze_constant.ConstantGazeGoalModel` stream: a
fixation closes every 30 steps, 300 ms at 100 Hz, and is pushed; its belief is read every
step) + fusion ∝ p_f p_u / p(g) (:class:`~gazeassist.intent.fusion.FusedGoalBelief`) +
the hindsight blended action (:class:`HindsightAssistance`).

The in-run baseline does the same math the way ada_assistance_policy is written (Javdani's
ROS node, ported here with scipy in place of ``tf.transformations``): one Python object per
goal (``AssistancePolicyOneGoal``) and per target pose (``HuberAssistancePolicy``), a deep
copy of the robot state per target and a copied state after the user's action, every value
and Q-value recomputed per call through ``if``/``else`` per target, scipy ``Rotation``
for every orientation, a per-goal loop for the belief (``GoalPredictor``) and for the
blended action. The gaze and fusion parts are the same objects in both (they are not
ada-shaped code). Both implementations are run on the same inputs first and their beliefs
and actions compared (``max |diff|`` column): the baseline is the same computation.

Timings are per step, p50/p99 over ``steps`` steps (fewer for the baseline, which is
5-250x slower: ``baseline_steps``, divided by the pose count): wall time
(``time.perf_counter_ns``, what a real-time loop sees, including the moments the OS gives
the core to another process) and the thread's CPU time (``time.thread_time_ns``, the cost
of the computation itself; on a loaded machine the wall p99 is the scheduler's, not the
code's). The machine is shared: absolute numbers move with its load; the ratio is the
figure. Rows starting with ``·`` break our step down: the steps on which no fixation
closed (a fixation closing every 30th step costs the gaze model's update, about as much
again as a step), and each part separately (CPU time).
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.assist.shared_autonomy import (
    NEAR_ROTATION_RAD,
    NEAR_TRANSLATION_M,
    ROBOT_ROTATION_COST_MULTIPLIER,
    ROBOT_TRANSLATION_COST_MULTIPLIER,
    HindsightAssistance,
)
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.intent.costs import ACTION_APPLY_TIME_S
from gazeassist.intent.fusion import FusedGoalBelief
from gazeassist.intent.gaze_constant import ConstantGazeGoalModel
from gazeassist.intent.joystick import JoystickGoalBelief, clip_top

#: (n_goals, poses per goal) of the benchmark cases (the issue's).
CASES = ((3, 1), (10, 1), (10, 30))
#: Targets of the issue, µs (p99): 10 x 1 and 10 x 30.
TARGET_P99_US = {(10, 1): 100.0, (10, 30): 1000.0}
#: A fixation closes every this many control steps (300 ms at 100 Hz).
FIXATION_EVERY_STEPS = 30


@dataclass
class AssistBenchRow:
    """One timed implementation on one case."""

    n_goals: int
    n_poses: int
    implementation: str
    steps: int
    p50_us: float
    p99_us: float
    cpu_p50_us: float = float("nan")
    cpu_p99_us: float = float("nan")
    max_abs_diff: float = float("nan")

    @property
    def case(self) -> str:
        return f"{self.n_goals} x {self.n_poses}"


# ---------------------------------------------------------------------- inputs
def make_case(n_goals: int, n_poses: int, *, seed: int = 0) -> GoalSet:
    """A goal set like the eating task's: goals on a 30 cm plate, fork-down headings per pose."""
    rng = np.random.default_rng([seed, n_goals, n_poses])
    down = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    goals = []
    for i in range(n_goals):
        centre = np.array([0.0, -0.45, 0.06]) + np.append(rng.uniform(-0.15, 0.15, 2), 0.0)
        yaws = rng.uniform(0, 2 * np.pi, n_poses)
        rots = (Rotation.from_euler("z", yaws.reshape(-1, 1)) * down).as_quat().reshape(-1, 4)
        pos = centre + rng.normal(scale=0.005, size=(n_poses, 3))
        goals.append(Goal(f"morsel_{i}", pos, rots, f"morsel_{i}"))
    return GoalSet(goals)


def make_inputs(n: int, *, seed: int = 0):
    """(positions (n, 3), quaternions (n, 4), user twists (n, 6)): a wandering tool, a third of steps idle."""
    rng = np.random.default_rng(seed)
    pos = np.array([0.0, -0.3, 0.3]) + np.cumsum(rng.normal(scale=0.002, size=(n, 3)), axis=0)
    down = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
    rot = (Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.005, size=(n, 3)), axis=0)) * down).as_quat()
    tw = np.concatenate([rng.normal(scale=0.1, size=(n, 3)), rng.normal(scale=0.2, size=(n, 3))], axis=1)
    tw[rng.random(n) < 1 / 3] = 0.0
    return pos, rot, tw


def _fixation(i: int, goals: GoalSet, rng: np.random.Generator) -> dict[str, float]:
    """Soft labels of a fixation: mostly one goal or the fork tip."""
    names = [*goals.keypoints, "fork_tip"]
    p = rng.dirichlet(np.full(len(names), 0.3))
    return dict(zip(names, p.tolist()))


# ---------------------------------------------------------------------- our control step
class ControlStep:
    """One shared-autonomy control step with gazeassist's objects (the benchmarked unit)."""

    def __init__(self, goals: GoalSet, *, cost: str = "huber", normalisation: str = "seed") -> None:
        self.goals = goals
        self.joystick = JoystickGoalBelief(goals, cost=cost, normalisation=normalisation)
        self.gaze = ConstantGazeGoalModel(alpha=3.0).stream(goals)
        self.fused = FusedGoalBelief(len(goals))
        self.assistance = HindsightAssistance(goals, cost=cost)

    def __call__(self, t_s, position_m, rotation_xyzw, user_twist, fixation=None):
        """(fused belief (n,), assisted twist (6,)); ``fixation`` = soft labels of a fixation that just closed."""
        b_u = self.joystick.update(t_s, position_m, rotation_xyzw, user_twist)
        if fixation is not None:
            self.fused.push_gaze(t_s, self.gaze.push(t_s - 0.3, t_s, max(fixation, key=fixation.get), fixation))
        b = self.fused.update(t_s, b_u)
        return b, self.assistance.action(position_m, rotation_xyzw, user_twist, b)


# ---------------------------------------------------------------------- the ada-shaped baseline
class _AdaRobotState:
    """ada's RobotState: an end-effector pose, copied whole for every hypothetical action."""

    def __init__(self, position_m: np.ndarray, rotation: Rotation) -> None:
        self.position_m = position_m.copy()
        self.rotation = rotation

    def state_after_action(self, twist: np.ndarray, time_s: float) -> "_AdaRobotState":
        state_copy = copy.deepcopy(self)
        state_copy.position_m = state_copy.position_m + time_s * twist[:3]
        if np.any(twist[3:]):
            state_copy.rotation = Rotation.from_rotvec(time_s * twist[3:]) * state_copy.rotation
        return state_copy


class _AdaTargetPolicy:
    """HuberAssistancePolicy-shaped: one target pose, everything recomputed per call."""

    ACTION_APPLY_TIME = ACTION_APPLY_TIME_S

    def __init__(self, position_m: np.ndarray, quat_xyzw: np.ndarray, cost) -> None:
        self.goal_pos = position_m.copy()
        self.goal_rot = Rotation.from_quat(quat_xyzw)
        t, r = cost.translation, cost.rotation
        self.T_SLOPE, self.T_K, self.T_SWITCH, self.T_W = t.inside_slope, t.constant, t.switch, t.weight
        self.R_SLOPE, self.R_K, self.R_SWITCH, self.R_W = r.inside_slope, r.constant, r.switch, r.weight

    def update(self, robot_state: _AdaRobotState, user_twist: np.ndarray) -> None:
        self.robot_state = copy.deepcopy(robot_state)
        self.user_twist = copy.deepcopy(user_twist)
        self.robot_state_after_action = robot_state.state_after_action(user_twist, self.ACTION_APPLY_TIME)
        self.dist_translation = np.linalg.norm(robot_state.position_m - self.goal_pos)
        self.dist_translation_after = np.linalg.norm(self.robot_state_after_action.position_m - self.goal_pos)
        self.dist_rotation = (self.goal_rot * robot_state.rotation.inv()).magnitude()
        self.dist_rotation_after = (self.goal_rot * self.robot_state_after_action.rotation.inv()).magnitude()

    def _value(self, d, slope, k, switch, w):
        if d <= switch:
            return w * (0.5 * slope * d * d + k * d)
        return w * ((slope * switch + k) * d - 0.5 * slope * switch * switch)

    def _rate(self, d, slope, k, switch, w):
        if d > switch:
            return w * (slope * switch + k)
        return w * (slope * d + k)

    def get_value(self):
        return (self._value(self.dist_translation, self.T_SLOPE, self.T_K, self.T_SWITCH, self.T_W)
                + self._value(self.dist_rotation, self.R_SLOPE, self.R_K, self.R_SWITCH, self.R_W))

    def get_cost(self):
        return self.ACTION_APPLY_TIME * (self._rate(self.dist_translation, self.T_SLOPE, self.T_K, self.T_SWITCH, self.T_W)
                                         + self._rate(self.dist_rotation, self.R_SLOPE, self.R_K, self.R_SWITCH, self.R_W))

    def get_qvalue(self):
        return self.get_cost() + (self._value(self.dist_translation_after, self.T_SLOPE, self.T_K, self.T_SWITCH, self.T_W)
                                  + self._value(self.dist_rotation_after, self.R_SLOPE, self.R_K, self.R_SWITCH, self.R_W))

    def get_qvalue_zero(self):
        return self.get_cost() + self.get_value()

    def get_action(self):
        diff = self.robot_state_after_action.position_m - self.goal_pos
        d = np.linalg.norm(diff)
        trans = self._rate(d, self.T_SLOPE, self.T_K, self.T_SWITCH, self.T_W) * diff / d if d > 0 else np.zeros(3)
        if d < NEAR_TRANSLATION_M:
            trans = trans * d / NEAR_TRANSLATION_M
        between = (self.goal_rot * self.robot_state_after_action.rotation.inv()).as_quat()
        theta = self.dist_rotation_after
        vec = between[:3]
        norm = np.linalg.norm(vec)
        rot = np.zeros(3) if norm == 0 else vec / norm * np.sign(between[3] if between[3] != 0 else 1.0)
        rot = -rot * self._rate(theta, self.R_SLOPE, self.R_K, self.R_SWITCH, self.R_W)
        if theta < NEAR_ROTATION_RAD:
            rot = rot * theta / NEAR_ROTATION_RAD
        derivative = np.append(trans / ROBOT_TRANSLATION_COST_MULTIPLIER, rot / ROBOT_ROTATION_COST_MULTIPLIER)
        return -derivative


class _AdaGoalPolicy:
    """AssistancePolicyOneGoal-shaped: one object per target, soft-min over them in a Python loop."""

    def __init__(self, goal: Goal, cost, temperature: float = 1.0) -> None:
        self.target_assist_policies = [_AdaTargetPolicy(p, q, cost) for p, q in zip(goal.positions_m, goal.rotations_xyzw)]
        self.tau = temperature

    def update(self, robot_state, user_twist) -> None:
        for target_policy in self.target_assist_policies:
            target_policy.update(robot_state, user_twist)

    def _softmin(self, xs):
        if len(xs) == 1:
            return xs[0]
        m = min(xs)
        return m - self.tau * np.log(sum(np.exp((m - x) / self.tau) for x in xs))

    def get_value(self):
        return self._softmin([t.get_value() for t in self.target_assist_policies])

    def get_qvalue(self):
        return self._softmin([t.get_qvalue() for t in self.target_assist_policies])

    def get_qvalue_zero(self):
        return self._softmin([t.get_qvalue_zero() for t in self.target_assist_policies])

    def get_action(self):
        # the original recomputes the values to pick the target to follow
        after = [t for t in self.target_assist_policies]
        values = []
        for t in after:
            d = np.linalg.norm(t.robot_state_after_action.position_m - t.goal_pos)
            values.append(t._value(d, t.T_SLOPE, t.T_K, t.T_SWITCH, t.T_W)
                          + t._value(t.dist_rotation_after, t.R_SLOPE, t.R_K, t.R_SWITCH, t.R_W))
        return after[int(np.argmin(values))].get_action()


class AdaStyleControlStep:
    """The baseline: ada_assistance_policy's structure for the joystick belief and the blended action."""

    def __init__(self, goals: GoalSet, *, cost: str = "huber", clip_max: float = 0.99) -> None:
        from gazeassist.intent.costs import make_pose_cost

        c = make_pose_cost(cost)
        self.goal_assist_policies = [_AdaGoalPolicy(g, c) for g in goals]
        self.log_goal_distribution = np.log(np.full(len(goals), 1.0 / len(goals)))
        self.clip_max = clip_max
        self.gaze = ConstantGazeGoalModel(alpha=3.0).stream(goals)
        self.fused = FusedGoalBelief(len(goals))

    def __call__(self, t_s, position_m, rotation_xyzw, user_twist, fixation=None):
        robot_state = _AdaRobotState(np.asarray(position_m, dtype=float), Rotation.from_quat(rotation_xyzw))
        user_twist = np.asarray(user_twist, dtype=float)
        for goal_policy in self.goal_assist_policies:
            goal_policy.update(robot_state, user_twist)
        if np.any(user_twist):  # the seed normalisation: Q(x, u) - Q(x, 0)
            qvalues = np.array([g.get_qvalue() for g in self.goal_assist_policies])
            qzero = np.array([g.get_qvalue_zero() for g in self.goal_assist_policies])
            self.log_goal_distribution = self.log_goal_distribution - (qvalues - qzero)
            m = np.max(self.log_goal_distribution)
            self.log_goal_distribution -= m + np.log(np.sum(np.exp(self.log_goal_distribution - m)))
            self.log_goal_distribution = clip_top(self.log_goal_distribution, self.clip_max)
        b_u = np.exp(self.log_goal_distribution)
        if fixation is not None:
            self.fused.push_gaze(t_s, self.gaze.push(t_s - 0.3, t_s, max(fixation, key=fixation.get), fixation))
        b = self.fused.update(t_s, b_u)
        total_action_twist = np.zeros(6)
        for goal_policy, goal_prob in zip(self.goal_assist_policies, b):
            total_action_twist += goal_prob * goal_policy.get_action()
        total_action_twist /= np.sum(b)
        return b, total_action_twist + user_twist


# ---------------------------------------------------------------------- timing
def _time_steps(step, goals: GoalSet, n_steps: int, inputs, seed: int):
    """Per-step wall and CPU times (ns) of ``n_steps`` steps cycling through ``inputs``; also the first outputs."""
    pos, rot, tw = inputs
    rng = np.random.default_rng(seed)
    fixations = [_fixation(i, goals, rng) for i in range(64)]
    m = len(pos)
    wall = np.empty(n_steps, dtype=np.int64)
    cpu = np.empty(n_steps, dtype=np.int64)
    outputs = []
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for i in range(n_steps):
        j = i % m
        fx = fixations[(i // FIXATION_EVERY_STEPS) % 64] if i % FIXATION_EVERY_STEPS == FIXATION_EVERY_STEPS - 1 else None
        c0 = cpu_clock()
        t0 = clock()
        out = step(i * 0.01, pos[j], rot[j], tw[j], fx)
        wall[i] = clock() - t0
        cpu[i] = cpu_clock() - c0
        if i < 200:
            outputs.append(out)
    return wall, cpu, outputs


class _PartTimer:
    """Our control step with each part's CPU time recorded (ns lists per part)."""

    PARTS = ("joystick belief", "gaze + fusion", "assisted action")

    def __init__(self, step: ControlStep) -> None:
        self.step = step
        self.times = {k: [] for k in self.PARTS}

    def __call__(self, t_s, position_m, rotation_xyzw, user_twist, fixation=None):
        s, clock = self.step, time.thread_time_ns
        t0 = clock()
        b_u = s.joystick.update(t_s, position_m, rotation_xyzw, user_twist)
        t1 = clock()
        if fixation is not None:
            s.fused.push_gaze(t_s, s.gaze.push(t_s - 0.3, t_s, max(fixation, key=fixation.get), fixation))
        b = s.fused.update(t_s, b_u)
        t2 = clock()
        a = s.assistance.action(position_m, rotation_xyzw, user_twist, b)
        t3 = clock()
        for k, dt in zip(self.PARTS, (t1 - t0, t2 - t1, t3 - t2)):
            self.times[k].append(dt)
        return b, a


def _row(n, k, name, wall, cpu, diff=float("nan")) -> AssistBenchRow:
    p50, p99 = (np.percentile(wall, [50, 99]) / 1e3) if wall is not None else (float("nan"),) * 2
    c50, c99 = np.percentile(cpu, [50, 99]) / 1e3
    return AssistBenchRow(n, k, name, len(cpu), float(p50), float(p99), float(c50), float(c99), diff)


def bench_assist(*, steps: int = 100_000, baseline_steps: int = 3000, seed: int = 0, cases=CASES,
                 progress=None) -> list[AssistBenchRow]:
    """Time our control step and the ada-shaped baseline on each (n_goals, n_poses) case.

    Parameters
    ----------
    steps: timed steps of ours per case.
    baseline_steps: timed steps of the baseline for single-pose cases; divided by the pose
        count for multi-pose cases (at least 100).
    seed: inputs and goal layouts.
    progress: optional callable(description) called before each timed run.

    Returns
    -------
    Rows per case: ours, ours on the steps closing no fixation, the baseline (its
    ``max_abs_diff`` is the largest difference between the two implementations' beliefs
    and actions over the first 200 steps), then our step's parts (CPU time only, at most
    20 000 steps).
    """
    rows = []
    inputs = make_inputs(5000, seed=seed)
    for n, k in cases:
        goals = make_case(n, k, seed=seed)
        if progress:
            progress(f"{n} goals x {k} poses: gazeassist")
        ControlStep(goals)(0.0, inputs[0][0], inputs[1][0], inputs[2][0])  # warm-up
        ours_wall, ours_cpu, ours_out = _time_steps(ControlStep(goals), goals, steps, inputs, seed)
        if progress:
            progress(f"{n} goals x {k} poses: ada-style baseline")
        nb = max(100, min(steps, baseline_steps // k))
        base_wall, base_cpu, base_out = _time_steps(AdaStyleControlStep(goals), goals, nb, inputs, seed)
        diff = max(max(float(np.max(np.abs(a[0] - b[0]))), float(np.max(np.abs(a[1] - b[1]))))
                   for a, b in zip(ours_out, base_out))
        rows.append(_row(n, k, "gazeassist", ours_wall, ours_cpu))
        quiet = np.arange(len(ours_cpu)) % FIXATION_EVERY_STEPS != FIXATION_EVERY_STEPS - 1
        rows.append(_row(n, k, "· steps closing no fixation", ours_wall[quiet], ours_cpu[quiet]))
        rows.append(_row(n, k, "ada-style baseline", base_wall, base_cpu, diff))
        if progress:
            progress(f"{n} goals x {k} poses: parts")
        timer = _PartTimer(ControlStep(goals))
        _time_steps(timer, goals, min(steps, 20_000), inputs, seed)
        rows.extend(_row(n, k, f"· {name}", None, np.array(t)) for name, t in timer.times.items())
    return rows
