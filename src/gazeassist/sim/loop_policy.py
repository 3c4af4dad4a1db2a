"""The assistance loop as a simulated trial's control policy (the sim's runner adapter).

:class:`LoopPolicy` is a :class:`~gazeassist.sim.trial.ControlPolicy` that drives one
:class:`~gazeassist.loop.AssistLoop` per trial. The loop sees a *restricted view* of the
simulated world (:class:`SimRobotView`), what a robot would give it: the goals, the world
camera, the keypoint names, the obstacle boxes, the robot's state (tool pose, joint
angles) and the arm's geometry for clearances; the gaze and keypoint streams as they
arrive. Never the EatingWorld itself (the morsel wanted, the obstacle's kind or margin).

Per control step: the gaze chunks and keypoint rows that arrived since the last step,
the stick (:class:`~gazeassist.loop.JoystickInput`), the robot state
(:func:`~gazeassist.loop.replay.robot_state`: the end-effector frame rebuilt from the tool
quaternion, as the replay of the logs rebuilds it, so closed loop and replay agree step for
step), then ``step(t)``; the twist that leaves the loop is executed.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from gazeassist.assist.obstacle import ObstacleCost
from gazeassist.loop import AssistLoop, JoystickInput, LoopConfig, StepOutput
from gazeassist.loop.replay import robot_state

#: Columns of the per-step obstacle log (``concern.csv``).
OBSTACLE_LOG = ("t_s", "r", "beta", "clearance_m", "tip_distance_m", "u_norm", "assist_norm", "disagreement", "n_fixations")
#: With several obstacle boxes these columns are logged per box as well, ``<column>_<box name>``
#: (e.g. ``beta_obstacle_2``); the plain columns are the first box's.
PER_BOX_LOG = ("r", "beta", "clearance_m", "tip_distance_m")


class SimRobotView:
    """What the loop may know of a simulated world: scene, robot state and arm geometry."""

    def __init__(self, world) -> None:
        self._world = world
        self.goals = world.goal_set()
        self.camera = world.camera
        self.keypoint_names = list(world.keypoint_names)
        self.obstacles = world.obstacle_models()

    def tool_quaternion_xyzw(self) -> np.ndarray:
        return self._world.tool_quaternion_xyzw()

    def arm_samples(self):  # ArmGeometry
        return self._world.arm_samples()

    def arm_sample_with_jacobian(self, index: int):  # ArmGeometry
        return self._world.arm_sample_with_jacobian(index)


class LoopPolicy:
    """A control policy that is an :class:`AssistLoop` (module docstring).

    Parameters
    ----------
    name: condition name (logged in trial.json).
    config: the loop's composition.
    gaze_model: a fitted gaze goal model (the loop's default when ``None``).
    learned_concern: a fitted ``LearnedConcern`` (concern ``learned``).
    """

    def __init__(self, name: str, config: LoopConfig, *, gaze_model=None, learned_concern=None) -> None:
        self.name = name
        self.config = config
        self.gaze_model = gaze_model
        self.learned_concern = learned_concern
        self.loop: AssistLoop | None = None
        self.twists: list[np.ndarray] = []
        self.outputs: list[StepOutput] = []

    def reset(self, world, *, goal_names, rng) -> None:  # noqa: D102
        view = self.view = SimRobotView(world)
        if self.loop is not None:
            self.loop.close()
        self.loop = AssistLoop(view.goals, view.camera, view.keypoint_names, self.config, gaze_model=self.gaze_model,
                               obstacles=view.obstacles, arm=view, learned_concern=self.learned_concern)
        self.box = view.obstacles[0] if view.obstacles else None
        self._cost = ObstacleCost(self.box) if self.box is not None else None
        self.log: dict[str, list] = {k: [] for k in OBSTACLE_LOG}
        if len(view.obstacles) > 1:
            # several boxes: r, beta, clearance and tip distance of every box, by name
            for b in view.obstacles:
                for k in PER_BOX_LOG:
                    self.log[f"{k}_{b.name}"] = []
        self._fed_chunks = 0
        self._fed_kp = 0
        self.twists = []
        self.outputs = []

    @property
    def belief_log(self):
        """The loop's per-step beliefs and labeled fixations (:class:`~gazeassist.loop.LoopLog`)."""
        return self.loop.log

    def _feed(self, streams) -> None:
        loop = self.loop
        if loop.gaze is None:
            return
        while self._fed_chunks < len(streams.gaze_t):
            k = self._fed_chunks
            loop.push_gaze(streams.gaze_t[k], streams.gaze_x[k], streams.gaze_y[k], streams.gaze_conf[k])
            self._fed_chunks += 1
        n = len(streams.kp_t)
        if n > self._fed_kp:
            a = self._fed_kp
            loop.push_keypoint_rows(streams.kp_t[a:n], streams.kp_name[a:n], streams.kp_x[a:n], streams.kp_y[a:n])
            self._fed_kp = n

    def twist(self, user_input, state, world, streams) -> np.ndarray:  # noqa: D102
        loop = self.loop
        t = float(state.t_s)
        self._feed(streams)
        loop.push_joystick(JoystickInput(t, np.asarray(user_input.axes, dtype=float), int(user_input.mode), bool(user_input.done)))
        loop.push_robot(robot_state(t, state.tool_pos_m, self.view.tool_quaternion_xyzw(), state.q_rad))
        out = loop.step(t)
        self.twists.append(out.twist)
        self.outputs.append(out)
        if self.box is not None:
            self._log_obstacle(out, state)
        return out.twist

    def _log_obstacle(self, out: StepOutput, state) -> None:
        name = self.box.name
        st = self.loop.obstacle_state().get(name)
        if st is None:
            clearance = self._cost.clearance(self.view.arm_samples())[0]
            tip_d = float(self.box.signed_distance(state.tool_pos_m)[0][0])
        else:
            clearance, tip_d = st["clearance_m"], st["tip_distance_m"]
        u, a = out.user_twist, out.twist
        lg = self.log
        lg["t_s"].append(out.t_s)
        lg["r"].append(float(out.concern.get(name, float("nan"))))
        lg["beta"].append(float(out.beta.get(name, float("nan"))))
        lg["clearance_m"].append(float(clearance))
        lg["tip_distance_m"].append(tip_d)
        lg["u_norm"].append(float(np.linalg.norm(u[:3])))
        lg["assist_norm"].append(float(np.linalg.norm((a - u)[:3])))
        lg["disagreement"].append(_disagreement(u, a))
        lg["n_fixations"].append(len(self.loop.log.fixations))
        if len(self.view.obstacles) > 1:
            states = self.loop.obstacle_state()
            arm = None
            for b in self.view.obstacles:
                st = states.get(b.name)
                if st is None:
                    arm = arm if arm is not None else self.view.arm_samples()
                    st = {"clearance_m": ObstacleCost(b).clearance(arm)[0],
                          "tip_distance_m": float(b.signed_distance(state.tool_pos_m)[0][0])}
                lg[f"r_{b.name}"].append(float(out.concern.get(b.name, float("nan"))))
                lg[f"beta_{b.name}"].append(float(out.beta.get(b.name, float("nan"))))
                lg[f"clearance_m_{b.name}"].append(float(st["clearance_m"]))
                lg[f"tip_distance_m_{b.name}"].append(float(st["tip_distance_m"]))

    def log_frame(self) -> pd.DataFrame:
        """The per-step obstacle log as a table (``concern.csv``)."""
        return pd.DataFrame(self.log)


def _disagreement(u: np.ndarray, a: np.ndarray) -> float:
    """1 - cos of the angle between the user's and the executed translation (NaN without user input)."""
    nu, na = float(np.linalg.norm(u[:3])), float(np.linalg.norm(a[:3]))
    if nu < 1e-9 or na < 1e-9:
        return float("nan")
    return 1.0 - float(u[:3] @ a[:3]) / (nu * na)
