"""A saved trial's logs as live sources: robot link, joystick, keypoints and gaze, at wall pace.

``gazeassist live --loopback --robot sim --replay TRIAL`` (and the one-loop equality
test) replays one trial folder through the live runner: :class:`ReplayRobotLink` steps
through the trial's control steps (the robot log's rows before "done",
:func:`~gazeassist.loop.replay.control_steps`) on its own thread at ``pace`` and, at each
step's time ``t``,

- publishes the gaze samples with timestamp <= ``t`` not yet sent (``gaze_out``: the
  loopback tracker's feed, so they cross real sockets),
- pushes the keypoint rows with timestamp <= ``t`` (``scene``),
- pushes that step's joystick row (``joystick``) and publishes that step's robot state
  (tool pose with the end-effector frame rebuilt from it, as every replay does),
- waits (at most ``command_timeout_s`` of wall time) for the runner's twist, which it
  records in :attr:`twists` (the replayed arm does not move: its poses are the log's).

It is a lockstep link like the in-process simulated robot: the runner steps once per
state at the state's time (the log's clock, which the trial's gaze shares).
"""

from __future__ import annotations

import threading
import time
from typing import Callable

import numpy as np

from gazeassist.base.types import GazeSamples, JoystickLog, KeypointTracks, RobotLog
from gazeassist.loop.interfaces import JoystickInput, SafetyStatus
from gazeassist.loop.lockstep import LockstepStateMixin
from gazeassist.loop.replay import control_steps, robot_state


class ReplayRobotLink(LockstepStateMixin):
    """A trial's logs as a lockstep robot link (module docstring)."""

    lockstep = True

    def __init__(self, robot: RobotLog, joystick_log: JoystickLog, *, gaze: GazeSamples | None = None,
                 keypoints: KeypointTracks | None = None, gaze_out: Callable | None = None, scene=None, joystick=None,
                 pace: float = 1.0, command_timeout_s: float = 0.5) -> None:
        self.rows = control_steps(joystick_log, robot)
        self.robot_log = robot
        self.joystick_log = joystick_log
        self.gaze = gaze
        self.keypoints = keypoints
        self.gaze_out = gaze_out
        self.scene = scene
        self.joystick = joystick
        self.pace = float(pace)
        self.command_timeout_s = float(command_timeout_s)
        self._init_lockstep()
        self._thread: threading.Thread | None = None
        self.twists: list[np.ndarray] = []
        self.statuses: list[SafetyStatus] = []
        self.n_missed_commands = 0
        self._g = 0
        self._k = 0

    def start(self) -> "ReplayRobotLink":
        self._thread = threading.Thread(target=self._run, daemon=True, name="replay-robot")
        self._thread.start()
        return self

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _feed_until(self, t: float) -> None:
        g = self.gaze
        if g is not None and self.gaze_out is not None:
            b = int(np.searchsorted(g.timestamp_s, t, side="right"))
            if b > self._g:
                self.gaze_out(g.timestamp_s[self._g:b], g.x_px[self._g:b], g.y_px[self._g:b], g.confidence[self._g:b])
                self._g = b
        kp = self.keypoints
        if kp is not None and self.scene is not None:
            b = int(np.searchsorted(kp.timestamp_s, t, side="right"))
            if b > self._k:
                self.scene.push_rows(kp.timestamp_s[self._k:b], kp.name[self._k:b], kp.x_px[self._k:b], kp.y_px[self._k:b])
                self._k = b

    def _run(self) -> None:
        rb, js = self.robot_log, self.joystick_log
        wall0 = time.perf_counter()
        t0 = float(rb.timestamp_s[self.rows[0]]) if len(self.rows) else 0.0
        try:
            for k in self.rows:
                if self._stop.is_set():
                    break
                t = float(rb.timestamp_s[k])
                wait = wall0 + (t - t0) / self.pace - time.perf_counter()
                if wait > 0 and self._stop.wait(wait):
                    break
                self._feed_until(t)
                if self.joystick is not None:
                    self.joystick.push(JoystickInput(t, np.array([js.axis_0[k], js.axis_1[k]], dtype=float), int(js.mode[k])))
                rs = robot_state(t, rb.ee_pos_m[k], rb.ee_quat_xyzw[k], rb.q_rad[k])
                if not self._publish_and_wait(rs, self.command_timeout_s) and not self._stop.is_set():
                    self.n_missed_commands += 1
        finally:
            if self.joystick is not None:
                self.joystick.finish()
            with self._cv:
                self._cv.notify_all()

    def send(self, twist: np.ndarray, status: SafetyStatus) -> None:
        with self._cv:
            self.twists.append(np.asarray(twist, dtype=float).copy())
            self.statuses.append(status)
            self._answered()

    def close(self, timeout_s: float = 10.0) -> None:
        self._stop.set()
        with self._cv:
            self._cv.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=timeout_s)

    def counters(self) -> dict:
        return {"robot_missed_commands": self.n_missed_commands, "robot_commands": len(self.twists)}
