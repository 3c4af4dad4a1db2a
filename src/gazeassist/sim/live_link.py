"""The in-process simulated robot as a live robot link (``gazeassist live --robot sim``).

:class:`SimRobotLink` is a :class:`~gazeassist.loop.interfaces.RobotLink` around one
simulated trial (:func:`~gazeassist.sim.trial.run_trial`, unchanged) running on its own
thread at wall-clock pace (``pace`` = simulated seconds per wall second). Each control
step of the trial:

1. hands out what the simulated world produced since the last step, each to its own
   adapter: new gaze (``gaze_out``: e.g. a
   :class:`~gazeassist.live.sources.gaze.LoopbackGazeFeed`, so it reaches the loop through
   the loopback tracker's sockets), new keypoint rows (``scene``: a ``QueueScene``), the
   simulated user's stick (``joystick``: a ``QueueJoystickSource``);
2. publishes the robot's state (:class:`~gazeassist.loop.interfaces.RobotState`: tool
   pose, end-effector frame rebuilt from it as the replay of the logs rebuilds it, joint
   angles), stamped with the trial's clock;
3. waits for the runner's twist for *this* state (:meth:`send`) at most
   ``command_timeout_s`` of wall time; without one the arm gets zero (what the Kinova
   driver does when commands stop) and ``n_missed_commands`` counts it;
4. executes it; then sleeps until the step's wall time (late steps are counted).

With ``lockstep=True`` (the default, ``gazeassist live --robot sim``) the runner steps
once per robot state, at the state's time, so the loop clock *is* the simulated clock,
which the simulated tracker's gaze shares. With ``lockstep=False`` the world behaves like a
real arm's driver: it steps on its own at wall pace with the newest twist it has (zero once
that is older than ``command_timeout_s``), stamps states and the stick with ``clock``
(the runner's free-running clock), and never waits for the loop. The world never sees
the loop and the loop never sees the world: only the adapters' records cross.

Faults for tests (as :class:`~gazeassist.live.sources.loopback.LoopbackPupilServer` has
``pause``/``stop``): :meth:`hold_states` (the link stops reporting: a stale robot state),
:meth:`corrupt_states` (states pass through a function first, e.g. NaN positions).

When the trial ends (the simulated user pressed "done", or :meth:`close`), :attr:`result`
is the ordinary :class:`~gazeassist.sim.trial.TrialResult`; :meth:`save` writes the
canonical trial folder (``score``, ``infer`` and ``gazeassist console`` read it).
"""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from gazeassist.loop.interfaces import JoystickInput, RobotState, SafetyStatus
from gazeassist.loop.lockstep import LockstepStateMixin
from gazeassist.loop.replay import robot_state
from gazeassist.sim.trial import TrialConfig, TrialResult, run_trial
from gazeassist.sim.user import UserInput


def user_trial_config(*, scenario="default", user: int = 0, seed: int = 0, goal: str | None = None) -> TrialConfig:
    """The trial of simulated user ``user`` of population ``seed`` (``simulate``, ``live --robot sim``).

    The same derivation as a study's: user k of seed S is the same person everywhere
    (parameters, tracker error model, trial seed).
    """
    from gazeassist.sim.eyetracker import sample_tracker
    from gazeassist.sim.scenario import load_scenario
    from gazeassist.sim.user import sample_user

    seqs = np.random.SeedSequence(int(seed)).spawn(int(user) + 1)
    rng = np.random.default_rng(seqs[int(user)])
    params = sample_user(rng, f"user_{user}")
    sc = scenario if not isinstance(scenario, (str, Path)) else load_scenario(scenario)
    tracker = sample_tracker(rng, sc.tracker)
    trial_seed = int(rng.integers(0, 2**31 - 1, size=1)[0])
    return TrialConfig(user=params, tracker=tracker, seed=trial_seed, scenario=scenario, goal=goal, trial_id=f"user_{user}_seed{seed}")


class _LinkPolicy:
    """The trial's control policy: the twist comes from the link (the live loop)."""

    name = "live"

    def __init__(self, link: "SimRobotLink") -> None:
        self.link = link

    def reset(self, world, *, goal_names, rng) -> None:  # noqa: D102
        self.link._world = world

    def twist(self, user_input: UserInput, state, world, streams) -> np.ndarray:  # noqa: D102
        return self.link._exchange(user_input, state, world, streams)


class SimRobotLink(LockstepStateMixin):
    """A simulated trial as a robot link (module docstring).

    Parameters
    ----------
    config: the trial (scenario, simulated user, seed, rates).
    pace: simulated seconds per wall second (1: real time).
    gaze_out: ``publish(t_s, x_px, y_px, confidence)`` for each new gaze chunk, or None.
    scene: a ``QueueScene`` for the simulator's keypoint rows, or None.
    joystick: a ``QueueJoystickSource`` for the simulated user's stick, or None.
    command_timeout_s: lockstep: wall seconds a step waits for its twist before the arm
        gets zero; free-running: the oldest twist the arm still executes.
    lockstep: see the module docstring.
    clock: free-running: the clock states and stick inputs are stamped with (s).
    """

    def __init__(self, config: TrialConfig, *, pace: float = 1.0, gaze_out: Callable | None = None, scene=None, joystick=None,
                 command_timeout_s: float = 0.5, lockstep: bool = True, clock: Callable[[], float] = time.monotonic) -> None:
        self.lockstep = bool(lockstep)
        self.clock = clock
        self._cmd_t = -math.inf
        self._hold = False
        self._corrupt: Callable | None = None
        if not (math.isfinite(pace) and pace > 0):
            raise ValueError(f"pace must be positive, got {pace}")
        self.config = config
        self.pace = float(pace)
        self.gaze_out = gaze_out
        self.scene = scene
        self.joystick = joystick
        self.command_timeout_s = float(command_timeout_s)
        self._init_lockstep()
        self._cmd = np.zeros(6)
        self._thread: threading.Thread | None = None
        self._world = None
        self._fed_chunks = 0
        self._fed_kp = 0
        self._wall0: float | None = None
        self._t0: float | None = None
        self.result: TrialResult | None = None
        self.error: BaseException | None = None
        self.n_missed_commands = 0
        self.n_late_steps = 0
        self.n_sent = 0
        self.last_status: SafetyStatus | None = None

    # ------------------------------------------------------------------ scene facts
    def scene_facts(self):
        """(goals, camera, keypoint names, obstacle boxes) of this trial's world (the same seed)."""
        from gazeassist.sim.scenario import load_scenario
        from gazeassist.sim.world import EatingWorld

        sc = self.config.scenario
        world = EatingWorld(sc if not isinstance(sc, (str, Path)) else load_scenario(sc), seed=int(self.config.seed))
        return world.goal_set(), world.camera, list(world.keypoint_names), world.obstacle_models()

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "SimRobotLink":
        self._thread = threading.Thread(target=self._run, daemon=True, name="sim-robot")
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self.result = run_trial(self.config, policy=_LinkPolicy(self), on_step=self._pace, input_override=self._override)
        except BaseException as exc:  # noqa: BLE001 - reported by the runner, never lost
            self.error = exc
        finally:
            if self.joystick is not None:
                self.joystick.finish()
            with self._cv:
                self._cv.notify_all()

    @property
    def alive(self) -> bool:
        """The trial is still running."""
        return self._thread is not None and self._thread.is_alive()

    def _override(self, t_s: float, inp: UserInput) -> UserInput:
        # the simulated user drives; close() presses "done" so the trial ends and saves
        if self._stop.is_set():
            return UserInput(t_s, np.zeros(2), inp.mode, True, False)
        return inp

    def _pace(self, t_s: float, streams) -> None:
        if self._wall0 is None:
            self._wall0, self._t0 = time.perf_counter(), 0.0
        wait = self._wall0 + (t_s - self._t0) / self.pace - time.perf_counter()
        if wait > 0:
            self._stop.wait(wait)
        elif wait < -1.0 / self.config.control_hz:
            self.n_late_steps += 1

    # ------------------------------------------------------------------ one step (sim thread)
    def _exchange(self, user_input: UserInput, state, world, streams) -> np.ndarray:
        t = float(state.t_s)
        if self.gaze_out is not None:
            while self._fed_chunks < len(streams.gaze_t):
                k = self._fed_chunks
                self.gaze_out(streams.gaze_t[k], streams.gaze_x[k], streams.gaze_y[k], streams.gaze_conf[k])
                self._fed_chunks += 1
        if self.scene is not None:
            n = len(streams.kp_t)
            if n > self._fed_kp:
                a = self._fed_kp
                self.scene.push_rows(streams.kp_t[a:n], streams.kp_name[a:n], streams.kp_x[a:n], streams.kp_y[a:n])
                self._fed_kp = n
        stamp = t if self.lockstep else float(self.clock())
        if self.joystick is not None:
            self.joystick.push(JoystickInput(stamp, np.asarray(user_input.axes, dtype=float), int(user_input.mode), bool(user_input.done)))
        rs = robot_state(stamp, state.tool_pos_m, world.tool_quaternion_xyzw(), state.q_rad)
        if self._corrupt is not None:
            rs = self._corrupt(rs)
        if not self.lockstep:
            with self._cv:
                if not self._hold:
                    self._publish(rs)
                fresh = (float(self.clock()) - self._cmd_t) <= self.command_timeout_s
                if not fresh:
                    self.n_missed_commands += 1
                return self._cmd.copy() if fresh else np.zeros(6)
        if not self._publish_and_wait(rs, self.command_timeout_s):
            self.n_missed_commands += 1
            return np.zeros(6)
        with self._cv:
            return self._cmd.copy()

    # ------------------------------------------------------------------ RobotLink (runner thread)
    def send(self, twist: np.ndarray, status: SafetyStatus) -> None:
        """The twist for the newest state (answers the step waiting for it)."""
        tw = np.asarray(twist, dtype=float).reshape(6)
        if not np.all(np.isfinite(tw)):
            tw = np.zeros(6)  # the envelope never sends this; a link does not execute it either
        with self._cv:
            self._cmd = tw.copy()
            self._cmd_t = float(self.clock())
            self.last_status = status
            self.n_sent += 1
            self._answered()

    def hold_states(self, hold: bool = True) -> None:
        """Stop (or resume) reporting robot states while the arm goes on (a stale robot state)."""
        with self._cv:
            self._hold = bool(hold)

    def corrupt_states(self, fn: Callable[[RobotState], RobotState] | None) -> None:
        """Pass every state through ``fn`` before it is reported (None: stop)."""
        self._corrupt = fn

    def close(self, timeout_s: float = 30.0) -> None:
        """End the trial ("done" at the next step) and wait for it to finish."""
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def save(self, folder) -> Path | None:
        """Write the trial folder (None when the trial produced no result)."""
        return None if self.result is None else self.result.save(folder)

    def counters(self) -> dict:
        return {"robot_missed_commands": self.n_missed_commands, "robot_late_steps": self.n_late_steps, "robot_commands": self.n_sent}
