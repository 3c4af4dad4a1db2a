"""The wall-clock runner: adapters in, :class:`~gazeassist.loop.AssistLoop` stepped, twist out, every step logged.

:class:`LiveRunner` is ``gazeassist live``'s control loop (and the ROS bridge's, given a
ROS robot link). One step:

1. *gaze*: the gaze source's new samples (tracker clock) go to the loop with their receipt
   time on the loop clock (``push_gaze(..., received_s=t)``). With a ``gaze_barrier``
   (lockstep runs on a simulated tracker, below) the step first waits, at most
   ``barrier_timeout_s``, until every sample the simulated tracker published has arrived;
2. *joystick*: the newest input (stamped on the loop clock) and the source's own liveness
   (``push_joystick_alive``): the loop's deadman zeroes the twist when the source is lost;
3. *robot*: the newest robot state; *scene*: the keypoints seen since the last step (the
   scene source gets the robot state, for points attached to the arm);
4. ``loop.step(t)`` -> :class:`~gazeassist.loop.interfaces.StepOutput`; its ``twist`` (after
   the safety envelope) goes to the robot link;
5. one line in ``outputs.jsonl`` (``stage`` ``loop``, ``kind`` ``step``, see
   :func:`step_record`), and, when the safety status changes, one ``safety`` line in
   ``events.jsonl``; a console frame when one is due (belief, concern, joystick,
   keypoints, gaze, fixations, health, safety).

Clocks. A robot link with ``lockstep = True`` (the in-process simulated robot, a replayed
trial) drives the steps: the runner steps once per new robot state, at the state's time
(the simulated clock, which the simulated tracker's gaze shares: ``tracker_clock =
"shared"``). The first step waits for the first state; after it, when no state comes for
``state_timeout_s`` the runner steps anyway at the last state's time plus the wall time
since (so ``robot_stale`` fires). Any other link is
free-running: the runner ticks at ``control_hz`` on ``clock`` (``time.monotonic``), the
loop clock; the tracker's offset is the loop's business (``tracker_clock = "offset"``).

Emergency stop. :meth:`LiveRunner.estop` (the API; ``gazeassist live`` maps SIGUSR1 to it)
and the console page's Escape key (an ``input`` message with ``estop``) latch the loop's
stop; :meth:`LiveRunner.reset_estop` (SIGUSR2) releases it. Both are logged
(``estop`` / ``estop_reset`` events) and every step's record and frame carry ``estopped``.
"""

from __future__ import annotations

import gc
import math
import threading
import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from gazeassist.loop.interfaces import TWIST_NAMES, StepOutput

#: Console ``input`` keys the runner handles itself (not a joystick's business).
ESTOP_KEY = "estop"
RESET_ESTOP_KEY = "reset_estop"


@dataclass
class RunnerStats:
    """Counters of a run (all since it started)."""

    steps: int = 0
    zero_twists: int = 0  # steps whose sent twist was zero although the user's was not
    gaze_samples: int = 0
    keypoint_observations: int = 0
    joystick_inputs: int = 0
    robot_states: int = 0
    state_timeouts: int = 0  # lockstep: no robot state within state_timeout_s
    barrier_timeouts: int = 0  # lockstep: the simulated tracker's gaze did not all arrive in time
    late_steps: int = 0  # free-running: a step started more than one period late
    estops: int = 0
    safety_events: int = 0
    reasons: dict = field(default_factory=dict)  # safety reason -> steps


def step_record(out: StepOutput, *, wall_s: float, axes, mode: int, belief: str = "fused") -> dict:
    """The ``outputs.jsonl`` fields of one step.

    ``t_s`` (loop clock), ``p_<goal>`` (the belief acted on, ``belief``), ``beliefs``
    {joystick, gaze, fused: [p per goal]} in ``goals`` order, ``twist_vx .. twist_wz`` (the
    twist sent: after the safety envelope), ``user_twist`` and ``assisted_twist`` (before
    it), ``concern`` / ``beta`` {obstacle: value}, ``safety`` {ok, reasons,
    assistance_scale, estopped}, ``axes`` and ``mode`` (the stick), ``n_fixations`` (closed
    this step), ``wall_s`` (``time.time()``).
    """
    b = out.beliefs.get(belief, out.beliefs.get("fused"))
    rec = {"t_s": float(out.t_s), "wall_s": float(wall_s), "belief": belief, "goals": list(out.goal_names)}
    rec.update({f"p_{g}": float(p) for g, p in zip(out.goal_names, b)})
    rec["beliefs"] = {k: [float(v) for v in np.asarray(p, dtype=float)] for k, p in out.beliefs.items()}
    rec.update({f"twist_{n}": float(v) for n, v in zip(TWIST_NAMES, out.twist)})
    rec["user_twist"] = [float(v) for v in out.user_twist]
    rec["assisted_twist"] = [float(v) for v in out.assisted_twist]
    rec["concern"] = {k: float(v) for k, v in out.concern.items()}
    rec["beta"] = {k: float(v) for k, v in out.beta.items()}
    s = out.safety
    rec["safety"] = {"ok": bool(s.ok), "reasons": list(s.reasons), "assistance_scale": float(s.assistance_scale), "estopped": bool(s.estopped)}
    rec["axes"] = [float(v) for v in np.asarray(axes, dtype=float)]
    rec["mode"] = int(mode)
    rec["n_fixations"] = len(out.fixations)
    return rec


class LiveRunner:
    """Drive one :class:`AssistLoop` from live adapters (module docstring).

    Parameters
    ----------
    loop: the assistance loop.
    robot: the robot link (``read``/``send``/``close``; lockstep links add ``wait_state``).
    gaze, joystick, scene: the sources (each may be None).
    log: a :class:`~gazeassist.live.runtime.log.LiveLog` (outputs.jsonl, events.jsonl).
    frames: :class:`~gazeassist.live.console.tap.ConsoleFrames` for the console, or None.
    console_feed: the feed whose ``input`` messages carry the Escape key (and the keys a
        :class:`~gazeassist.live.sources.joysticks.ConsoleKeysSource` drives with).
    control_hz: free-running step rate, Hz (default: the loop's).
    gaze_barrier: lockstep only: ``() -> bool``, True once all published gaze arrived.
    barrier_timeout_s: the most a step waits for it, s.
    state_timeout_s: lockstep: wall seconds without a robot state before stepping anyway.
    clock: the free-running loop clock (s).
    """

    def __init__(self, loop, robot, *, gaze=None, joystick=None, scene=None, log=None, frames=None, console_feed=None,
                 control_hz: float | None = None, gaze_barrier: Callable[[], bool] | None = None, barrier_timeout_s: float = 2.0,
                 state_timeout_s: float = 0.1, clock: Callable[[], float] = time.monotonic) -> None:
        self.loop = loop
        self.robot = robot
        self.gaze = gaze
        self.joystick = joystick
        self.scene = scene
        self.log = log
        self.frames = frames
        self.console_feed = console_feed
        self.control_hz = float(control_hz if control_hz is not None else loop.config.control_hz)
        self.period_s = 1.0 / self.control_hz
        self.lockstep = bool(getattr(robot, "lockstep", False))
        self.gaze_barrier = gaze_barrier
        self.barrier_timeout_s = float(barrier_timeout_s)
        self.state_timeout_s = float(state_timeout_s)
        self.clock = clock
        self.stats = RunnerStats()
        self.outputs: list[StepOutput] = []  # kept only with keep_outputs
        self.keep_outputs = False
        self._estop_req: list[tuple[str, bool]] = []  # (reason, latch) from any thread
        self._lock = threading.Lock()
        self._t = -math.inf  # loop time of the last step
        self._seq = 0
        self._last_state_t = math.nan
        self._last_state_wall = math.nan
        self._last_reasons: tuple = ()
        self._axes = np.zeros(2)
        self._mode = 0
        self._keypoints: dict = {}
        self._barrier_broken = False
        self._state_t_s = math.nan  # loop clock of the newest robot state reported
        self._joystick_alive = self.joystick is None
        self.finished_reason = ""
        if scene is not None and hasattr(scene, "tracker_clock"):
            scene.tracker_clock = lambda: loop.tracker_time(self._t) if math.isfinite(self._t) else math.nan

    # ------------------------------------------------------------------ clocks and stops
    def now(self) -> float:
        """Loop time of the step in progress (the last step's between steps)."""
        return self._t

    def estop(self, reason: str = "api") -> None:
        """Latch the emergency stop (any thread; takes effect at the next step, logged)."""
        with self._lock:
            self._estop_req.append((str(reason), True))

    def reset_estop(self, reason: str = "api") -> None:
        """Release a latched emergency stop (any thread; logged)."""
        with self._lock:
            self._estop_req.append((str(reason), False))

    def _apply_estops(self, t: float) -> None:
        with self._lock:
            reqs, self._estop_req = self._estop_req, []
        for reason, latch in reqs:
            if latch:
                self.loop.estop(reason, t)
                self.stats.estops += 1
            else:
                self.loop.reset_estop(t)
            self._event("estop" if latch else "estop_reset", reason=reason, t_s=t)

    def _event(self, kind: str, **fields) -> None:
        if self.log is not None:
            self.log.event(kind, **fields)
        if self.frames is not None:
            self.frames.add_event({"kind": kind, **{k: v for k, v in fields.items() if isinstance(v, (int, float, str, bool))}})

    # ------------------------------------------------------------------ one step
    def _console_inputs(self) -> None:
        if self.console_feed is None:
            return
        for msg in self.console_feed.poll_inputs():
            if msg.get(ESTOP_KEY):
                self.estop("console")
            if msg.get(RESET_ESTOP_KEY):
                self.reset_estop("console")
            if self.joystick is not None and hasattr(self.joystick, "offer"):
                self.joystick.offer(msg)

    def _poll_gaze(self) -> list:
        if self.gaze is None:
            return []
        got = list(self.gaze.poll())
        if self.gaze_barrier is None:
            return got
        if self._barrier_broken:
            # re-armed once the tracker has caught up again (after a timeout or a lost tracker)
            self._barrier_broken = not self.gaze_barrier()
            return got
        if not self.gaze_barrier():
            deadline = time.perf_counter() + self.barrier_timeout_s
            while not self.gaze_barrier():
                if time.perf_counter() >= deadline or not getattr(getattr(self.gaze, "session", None), "connected", True):
                    # a tracker gone or lagging never holds the loop up twice: the barrier
                    # stays off until everything published has arrived again
                    self.stats.barrier_timeouts += 1
                    self._barrier_broken = True
                    self._event("gaze_barrier_timeout", t_s=self._t)
                    break
                got += list(self.gaze.poll(0.005) if _takes_timeout(self.gaze) else self.gaze.poll())
        return got

    def step(self, t: float, state=None) -> StepOutput:
        """One control step at loop time ``t`` (module docstring); ``state``: the robot state to use."""
        loop = self.loop
        self._t = t
        self._console_inputs()
        self._apply_estops(t)
        samples = self._poll_gaze()
        if samples:
            loop.push_gaze(samples, received_s=t)
            self.stats.gaze_samples += len(samples)
            if self.frames is not None:
                wall = time.time()
                for s in samples:
                    self.frames.add_gaze(s.t_s, s.x_px, s.y_px, s.confidence, wall)
        if self.joystick is not None:
            inp = self.joystick.poll()
            if inp is not None:
                from gazeassist.loop.interfaces import JoystickInput

                inp = JoystickInput(t, inp.axes, inp.mode, inp.done, inp.buttons)  # stamped on the loop clock
                loop.push_joystick(inp)
                self.stats.joystick_inputs += 1
                self._axes, self._mode = np.asarray(inp.axes, dtype=float), int(inp.mode) if _finite_int(inp.mode) else 0
            self._joystick_alive = bool(self.joystick.alive(t))
            loop.push_joystick_alive(self._joystick_alive, t)
        rs = state if state is not None else self.robot.read()
        if rs is not None:
            if _finite(rs.t_s) is not None:
                self._state_t_s = float(rs.t_s)
            loop.push_robot(rs)
            self.stats.robot_states += state is not None or not self.lockstep
        if self.scene is not None:
            obs = list(self.scene.poll_keypoints(rs))
            if obs:
                loop.push_keypoints(obs)
                self.stats.keypoint_observations += len(obs)
                for o in obs:
                    self._keypoints = {n: [float(x), float(y)] for n, x, y in zip(o.names, o.x_px, o.y_px)}
        out = loop.step(t)
        self.robot.send(out.twist, out.safety)
        if hasattr(self.robot, "observe"):  # a link that publishes the step (the ROS bridge: belief, safety)
            self.robot.observe(out)
        self._record(out)
        return out

    def _record(self, out: StepOutput) -> None:
        st = self.stats
        st.steps += 1
        if np.any(out.user_twist) and not np.any(out.twist):
            st.zero_twists += 1
        for r in out.safety.reasons:
            st.reasons[r] = st.reasons.get(r, 0) + 1
        if self.keep_outputs:
            self.outputs.append(out)
        wall = time.time()
        rec = step_record(out, wall_s=wall, axes=self._axes, mode=self._mode, belief=self.loop.config.belief)
        # the step's view of its inputs (which the safety status answers)
        rec["step"] = st.steps - 1
        rec["joystick_alive"] = self._joystick_alive
        rec["gaze_alive"] = bool(self.gaze.alive) if self.gaze is not None else False
        rec["robot_age_s"] = _finite(out.t_s - self._state_t_s) if math.isfinite(self._state_t_s) else None
        if self.log is not None:
            self.log.output("loop", "step", wall, rec)
        reasons = tuple(out.safety.reasons)
        if reasons != self._last_reasons:
            st.safety_events += 1
            added = [r for r in reasons if r not in self._last_reasons]
            removed = [r for r in self._last_reasons if r not in reasons]
            if self.log is not None:
                self.log.event("safety", t_s=out.t_s, reasons=list(reasons), added=added, removed=removed,
                               estopped=bool(out.safety.estopped))
            self._last_reasons = reasons
        fr = self.frames
        if fr is not None:
            fr.t_s = out.t_s if fr.t_s is None else fr.t_s
            fr.belief = {g: rec[f"p_{g}"] for g in out.goal_names}
            if out.concern or out.beta:
                fr.concern = {k: {"r": _finite(out.concern.get(k)), "beta": _finite(out.beta.get(k))} for k in set(out.concern) | set(out.beta)}
            fr.joystick = {"axes": rec["axes"], "mode": rec["mode"]}
            if self._keypoints:
                fr.keypoints = dict(self._keypoints)
            # the fixation in progress (the page draws it up to now), with its provisional label
            gp = getattr(self.loop, "gaze", None)
            of = gp.open_fixation() if gp is not None else None
            fr.fixation = None if of is None else {"start_s": of["start_s"], "dwell_s": of["dwell_s"], "x_px": _finite(of["x_px"]),
                                                   "y_px": _finite(of["y_px"]), "label": of["label"]}
            for f in out.fixations:
                fr.add_event({"kind": "fixation", "start_s": f.get("start_s"), "end_s": f.get("end_s"), "x_px": _finite(f.get("x_px")),
                              "y_px": _finite(f.get("y_px")), "label": str(f.get("label")), "probs": {k: float(v) for k, v in dict(f.get("p", {})).items()}})
            fr.tick(self.health)

    def health(self) -> dict:
        """Counters for the console and the end of a run: runner, loop safety, sources."""
        d = {k: v for k, v in asdict(self.stats).items() if k != "reasons"}
        d.update({f"safety_{k}": v for k, v in self.loop.safety_counters().items()})
        d["estopped"] = bool(self.loop.safety.estopped) if hasattr(self.loop.safety, "estopped") else None
        d["twist_reasons"] = ",".join(self._last_reasons)
        if self.gaze is not None and hasattr(self.gaze, "session"):
            d.update({k: v for k, v in self.gaze.session.status().items() if isinstance(v, (int, float, bool))})
        if hasattr(self.robot, "counters"):
            d.update(self.robot.counters())
        return d

    # ------------------------------------------------------------------ the run
    def run(self, *, duration_s: float | None = None, stop: threading.Event | None = None) -> RunnerStats:
        """Step until ``duration_s`` (wall) passed, ``stop`` is set, or a lockstep link finished."""
        wall_end = None if duration_s is None else time.perf_counter() + float(duration_s)
        self._event("runner_started", lockstep=self.lockstep, control_hz=self.control_hz)
        # everything imported and built so far lives for the whole session: moved out of the
        # collector's reach, a full collection no longer walks the ~77 000 objects of the
        # imported stack (56-88 ms pauses inside a control step, measured by `bench loop`)
        gc.collect()
        gc.freeze()
        try:
            if self.lockstep:
                self._run_lockstep(wall_end, stop)
            else:
                self._run_free(wall_end, stop)
        finally:
            gc.unfreeze()
            self._event("runner_stopped", reason=self.finished_reason, steps=self.stats.steps, **{f"safety_{k}": v for k, v in self.loop.safety_counters().items()})
        return self.stats

    def _should_stop(self, wall_end, stop) -> bool:
        if stop is not None and stop.is_set():
            self.finished_reason = "stopped"
            return True
        if wall_end is not None and time.perf_counter() >= wall_end:
            self.finished_reason = "duration"
            return True
        return False

    def _run_lockstep(self, wall_end, stop) -> None:
        pace = float(getattr(self.robot, "pace", 1.0))
        while not self._should_stop(wall_end, stop):
            rs, seq = self.robot.wait_state(self._seq, self.state_timeout_s)
            if seq > self._seq:
                self._seq = seq
                t = float(rs.t_s)
                self._last_state_t, self._last_state_wall = t, time.perf_counter()
                if not t > self._t:  # never step backwards (after steps without states)
                    t = self._t + self.period_s
                self.step(t, rs)
                continue
            if not self.robot.alive:
                self.finished_reason = "robot finished"
                return
            if self._seq == 0:
                continue  # the arm has not reported yet (a simulator still building its world): nothing to step for
            # no state in time: step anyway on the wall clock since the last one (robot_stale)
            self.stats.state_timeouts += 1
            base_t = self._last_state_t if math.isfinite(self._last_state_t) else 0.0
            base_w = self._last_state_wall if math.isfinite(self._last_state_wall) else time.perf_counter()
            t = max(base_t + (time.perf_counter() - base_w) * pace, self._t + self.period_s if math.isfinite(self._t) else base_t)
            self.step(t)

    def _run_free(self, wall_end, stop) -> None:
        next_t = self.clock()
        while not self._should_stop(wall_end, stop):
            now = self.clock()
            if now < next_t:
                time.sleep(min(next_t - now, self.period_s))
                continue
            if now - next_t > self.period_s:
                self.stats.late_steps += 1
                next_t = now  # do not burst to catch up: the envelope's watchdog has seen the gap
            self.step(now)
            next_t += self.period_s
            if hasattr(self.robot, "alive") and not self.robot.alive:
                self.finished_reason = "robot finished"
                return


def _finite(v):
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _finite_int(v) -> bool:
    try:
        return math.isfinite(float(v))
    except (TypeError, ValueError):
        return False


def _takes_timeout(src) -> bool:
    import inspect

    try:
        return "timeout_s" in inspect.signature(src.poll).parameters
    except (TypeError, ValueError):
        return False
