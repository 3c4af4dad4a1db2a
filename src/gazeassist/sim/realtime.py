"""A simulated trial at wall-clock pace, shown on the operator console and drivable by a person.

:func:`run_realtime_trial` runs :func:`~gazeassist.sim.trial.run_trial` unchanged, with

- *pacing* (its ``on_step`` hook): after each control step the loop sleeps until that
  step's wall time, ``wall_0 + (t_sim - t_sim_0) / pace``. A step whose work ends after
  its wall time is an *overrun*: counted, with the largest lag, never hidden (the health
  panel shows both), and the loop does not sleep to catch up;
- *human input* (its ``input_override`` hook, :class:`HumanDriver`): the page's keys
  (:meth:`ConsoleFeed.poll_inputs`: ``axes``, ``mode_button``, ``done``) and/or a Linux
  joystick (:class:`~gazeassist.live.sources.joystick.LinuxJoystick`) replace the simulated
  user's stick. ``driver="auto"`` lets the simulated user drive until the first human
  input arrives and the person from then on; ``"human"`` waits for the person from the
  start; ``"sim"`` ignores human input. The simulated user keeps acting underneath, so
  its gaze (the simulated tracker's output) goes on;
- *console frames* (:class:`~gazeassist.live.console.tap.ConsoleFrames`, at most
  ``rate_hz``): every gaze sample as generated (receipt time = the step that produced
  it), fixations and labels of the streaming detector and labeler of the
  :class:`~gazeassist.loop.AssistLoop`, the latest keypoints, the
  joystick, the fused goal belief, concern r and beta when the scenario has an obstacle,
  and health (steps, overruns, lag, console drops, driver). An assisted policy's own
  loop (:class:`~gazeassist.sim.loop_policy.LoopPolicy`: beliefs, concern) is read where it
  is: the policy paid for it. Otherwise (teleoperation) a :class:`DisplayModel` computes them in its own
  process (:class:`DisplayWorker`): its fits (the detector's calibration, the labeler's
  refits, tens of ms each) never delay a control step. The loop only puts each step's
  inputs on a queue and takes the results that are ready.

The result is an ordinary :class:`~gazeassist.sim.trial.TrialResult`: saved as a
canonical folder it replays with ``gazeassist console TRIAL_DIR``.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from gazeassist.sim.trial import TrialConfig, TrialResult, run_trial
from gazeassist.sim.user import UserInput

#: Who drives, see :class:`HumanDriver`.
DRIVERS = ("auto", "human", "sim")
N_MODES = 3
#: The Linux joystick's button that presses "done" (button 0 cycles the mode).
DONE_BUTTON = 1


class HumanDriver:
    """``input_override`` of :func:`run_trial`: a person's stick instead of the simulated user's.

    Parameters
    ----------
    feed: a :class:`~gazeassist.live.console.feed.ConsoleFeed` whose inputs (the page's
        keys) are read each step, or None.
    joystick: a started :class:`~gazeassist.live.sources.joystick.LinuxJoystick` (anything with
        ``drain()``), or None; button :data:`DONE_BUTTON` (1) presses "done".
    driver: ``auto`` (simulated user until the first human input), ``human`` or ``sim``.
    stop: when set, the next step presses "done" (Ctrl-C ends the trial cleanly).
    """

    def __init__(self, feed=None, joystick=None, *, driver: str = "auto", stop: threading.Event | None = None) -> None:
        if driver not in DRIVERS:
            raise ValueError(f"driver must be one of {DRIVERS}, got {driver!r}")
        self.feed = feed
        self.joystick = joystick
        self.driver = driver
        self.stop = stop
        self.human = driver == "human"  # the person drives now
        self.axes = np.zeros(2)
        self.mode: int | None = None
        self.done = False
        self._press = False
        self._js_mode: int | None = None
        self.n_inputs = 0  # human input messages / joystick states read
        self.last: UserInput | None = None  # the input executed at the last step

    def _poll(self) -> None:
        got = False
        if self.feed is not None:
            for msg in self.feed.poll_inputs():
                got = True
                ax = msg.get("axes")
                try:
                    self.axes = np.clip(np.array([float(ax[0]), float(ax[1])]), -1.0, 1.0) if ax is not None else self.axes
                except (TypeError, ValueError, IndexError):
                    self.feed.n_bad_inputs += 1
                    continue
                self._press |= bool(msg.get("mode_button"))
                self.done |= bool(msg.get("done"))
        if self.joystick is not None:
            for st in self.joystick.drain():
                got = True
                self.axes = np.array([st.axis_0, st.axis_1], dtype=float)
                if self._js_mode is not None and st.mode != self._js_mode:
                    self._press = True  # the device cycled its mode: one press here
                self._js_mode = st.mode
                if len(st.buttons) > DONE_BUTTON and st.buttons[DONE_BUTTON]:
                    self.done = True
        if got:
            self.n_inputs += 1
            if self.driver == "auto":
                self.human = True

    def __call__(self, t_s: float, sim: UserInput) -> UserInput:
        self._poll()
        stop = self.stop is not None and self.stop.is_set()
        if self.driver == "sim" or not self.human:
            inp = sim if not stop else UserInput(t_s, np.zeros(2), sim.mode, True, False)
            self.mode = int(inp.mode)
            self.last = inp
            return inp
        if self.mode is None:
            self.mode = int(sim.mode)
        pressed, self._press = self._press, False
        if pressed:
            self.mode = (self.mode + 1) % N_MODES
        done = self.done or stop
        inp = UserInput(t_s, np.zeros(2) if done else self.axes.copy(), self.mode, done, pressed)
        self.last = inp
        return inp


@dataclass
class PaceStats:
    """Real-time pacing of a run: steps, overruns (work ended after the step's wall time), lags."""

    steps: int = 0
    overruns: int = 0
    max_lag_ms: float = 0.0
    lag_ms: float = 0.0  # of the last step (negative: time slept)
    wall_s: float = 0.0


class _DisplayPolicy:
    """Wraps the trial's policy: same name and twists; computes what the console shows."""

    def __init__(self, inner, run: "_Run") -> None:
        self.inner = inner
        self.name = inner.name
        self._run = run

    def reset(self, world, *, goal_names, rng) -> None:
        self.inner.reset(world, goal_names=goal_names, rng=rng)
        self._run.on_reset(world, self.inner)

    def twist(self, user_input, state, world, streams):
        out = self.inner.twist(user_input, state, world, streams)
        self._run.on_twist(user_input, state, world, streams)
        return out

    def __getattr__(self, name):  # the study reads the policy's logs (tracker, log...)
        return getattr(self.inner, name)


class DisplayModel:
    """What the console shows beside a policy that computes none of it (teleoperation).

    An :class:`~gazeassist.loop.AssistLoop` that only observes (arbitration ``none``):
    streaming detector, labeler, gaze goal model, joystick belief, fusion and, with an
    obstacle, the gaze concern and beta (the obstacle study's default settings).
    :meth:`step` takes one control step's new inputs and returns the fused belief, the
    fixations labelled since the last step and the concern. It runs in
    :class:`DisplayWorker`'s process, off the loop.
    """

    def __init__(self, goals, camera, keypoint_names, box=None) -> None:
        from gazeassist.loop import AssistLoop, LoopConfig, ObstacleConfig

        cfg = LoopConfig(arbitration="none", obstacle=ObstacleConfig(concern="gaze" if box is not None else "none"))
        self.loop = AssistLoop(goals, camera, list(keypoint_names), cfg, obstacles=[box] if box is not None else [])
        self.box = box

    def step(self, t_s, position_m, quat_xyzw, axes, mode, gaze_chunks, kp_rows):
        """One control step: ``gaze_chunks`` [(t, x, y, confidence) arrays] and ``kp_rows``
        (t, name, x, y lists) arrived since the last step. Returns (belief {goal: p},
        new fixations [dict], concern {obstacle: {r, beta}} or None)."""
        from gazeassist.loop import JoystickInput
        from gazeassist.loop.replay import robot_state

        loop = self.loop
        for chunk in gaze_chunks:
            loop.push_gaze(*chunk)
        if kp_rows is not None and len(kp_rows[0]):
            loop.push_keypoint_rows(*kp_rows)
        loop.push_joystick(JoystickInput(float(t_s), np.asarray(axes, dtype=float), int(mode)))
        loop.push_robot(robot_state(t_s, position_m, quat_xyzw))
        out = loop.step(float(t_s))
        concern = None
        if self.box is not None:
            n = self.box.name
            concern = {n: {"r": float(out.concern[n]), "beta": float(out.beta[n])}}
        return {g: float(p) for g, p in zip(out.goal_names, out.beliefs["fused"])}, list(out.fixations), concern


def _display_main(q_in, q_out, args) -> None:
    """The display worker's process: steps in, results out (the newest belief and concern
    and every new fixation, sent at most every 20 ms or when fixations closed)."""
    model = DisplayModel(*args)
    q_out.put(("ready",))
    last_sent = 0.0
    pending_fix: list = []
    t = belief = concern = None
    while True:
        msg = q_in.get()
        if msg is None:
            break
        t = msg[0]
        belief, new, concern = model.step(*msg)
        pending_fix += new
        now = time.perf_counter()
        if pending_fix or now - last_sent >= 0.02 or q_in.empty():
            q_out.put(("out", t, belief, pending_fix, concern))
            pending_fix, last_sent = [], now
    q_out.put(("out", t, belief, pending_fix, concern))
    q_out.put(("closed",))


class DisplayWorker:
    """:class:`DisplayModel` in its own process, so its fits (the detector's calibration,
    the labeler's refits: tens of ms each) never hold up the real-time loop, not even
    through the interpreter lock. The loop sends each step's inputs (``step``, a queue put)
    and takes whatever results are ready (``poll``, never waits)."""

    def __init__(self, goals, camera, keypoint_names, box=None) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self._in = ctx.Queue()
        self._out = ctx.Queue()
        self.proc = ctx.Process(target=_display_main, args=(self._in, self._out, (goals, camera, list(keypoint_names), box)),
                                daemon=True, name="gazeassist-console-display")
        self.proc.start()
        self.n_steps = 0
        self.n_results = 0
        self.ready = False

    def step(self, *args) -> None:
        self._in.put(args)
        self.n_steps += 1

    def poll(self) -> list[tuple]:
        """Results ready now: [(step time s, belief, new fixations, concern)]."""
        import queue

        out = []
        while True:
            try:
                msg = self._out.get_nowait()
            except queue.Empty:
                return out
            if msg[0] == "ready":
                self.ready = True
            elif msg[0] == "out":
                self.n_results += 1
                out.append(msg[1:])

    def close(self, timeout_s: float = 120.0) -> list[tuple]:
        """Finish the queued steps and stop; returns their last results.

        Waits for the worker's "closed" (it first works through its backlog, which on a busy
        machine can take many seconds) or for its process to end; ``timeout_s`` only bounds
        a worker that hangs."""
        import queue

        out = []
        self._in.put(None)
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end:
            try:
                msg = self._out.get(timeout=0.2)
            except queue.Empty:
                if not self.proc.is_alive():
                    break
                continue
            if msg[0] == "out":
                out.append(msg[1:])
            elif msg[0] == "closed":
                break
        self.proc.join(timeout_s)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout_s)
        return out


class _Run:
    """State of one paced run: the frames, the display tracker and concern, the pacing."""

    def __init__(self, *, pace: float, feed, driver: HumanDriver, rate_hz: float, dt_s: float) -> None:
        self.pace = float(pace)
        self.dt_s = float(dt_s)
        self.feed = feed
        self.driver = driver
        self.rate_hz = float(rate_hz)
        self.stats = PaceStats()
        self.frames = None
        self.tracker = None  # an assisted policy's own tracker (read in the loop: it paid for it)
        self.worker: DisplayWorker | None = None  # the display model otherwise, off the loop
        self._obstacle_policy = None
        self._n_sent_chunks = 0
        self._n_sent_kp = 0
        self.n_fixations = 0
        self._display_t: float | None = None
        self._t_now = 0.0
        self._n_chunks = 0
        self._n_samples = 0
        self._n_kp = 0
        self._n_fix = 0
        self._wall0: float | None = None
        self._t0: float | None = None
        self._kp_latest: dict = {}

    # ------------------------------------------------------------------ trial start
    def on_reset(self, world, policy) -> None:
        if self.feed is None:
            return
        from gazeassist.live.console.tap import ConsoleFrames

        box = world.obstacle_model()
        hello = {"source": "sim", "resolution": [int(v) for v in world.camera.resolution], "keypoints": list(world.keypoint_names),
                 "goals": list(world.goal_set().names), "obstacles": [b.name for b in world.obstacle_models()], "modes": N_MODES,
                 "drivable": self.driver.driver != "sim", "policy": policy.name, "pace": self.pace}
        self.frames = ConsoleFrames(self.feed, hello, rate_hz=self.rate_hz)
        loop = getattr(policy, "loop", None)
        obstacle_policy = loop is not None and bool(loop.obstacles)
        if obstacle_policy:
            self._obstacle_policy = policy
        if loop is not None and "gaze" in loop.sources:
            self.tracker = loop  # the assisted policy's own loop: the belief it acts on
        if self.tracker is None or (box is not None and not obstacle_policy):
            self.worker = DisplayWorker(world.goal_set(), world.camera, world.keypoint_names, None if obstacle_policy else box)

    # ------------------------------------------------------------------ each control step (before "done")
    def on_twist(self, user_input, state, world, streams) -> None:
        fr = self.frames
        if fr is None:
            return
        fr.joystick = {"axes": [float(user_input.axes[0]), float(user_input.axes[1])], "mode": int(user_input.mode)}
        self._t_now = float(state.t_s)
        tr = self.tracker
        if tr is not None:
            if tr.log.beliefs["fused"]:
                fr.belief = {g: float(p) for g, p in zip(tr.goal_names, tr.log.beliefs["fused"][-1])}
            fx = tr.log.fixations
            while self._n_fix < len(fx):
                self._add_fixation(fx[self._n_fix])
                self._n_fix += 1
        op = self._obstacle_policy
        if op is not None:
            r, beta = op.log["r"][-1], op.log["beta"][-1]
            fr.concern = {op.box.name: {"r": None if r != r else float(r), "beta": None if beta != beta else float(beta)}}
        w = self.worker
        if w is not None:
            chunks = []
            while self._n_sent_chunks < len(streams.gaze_t):
                k = self._n_sent_chunks
                chunks.append((streams.gaze_t[k], streams.gaze_x[k], streams.gaze_y[k], streams.gaze_conf[k]))
                self._n_sent_chunks += 1
            n = len(streams.kp_t)
            a, self._n_sent_kp = self._n_sent_kp, n
            kp = (streams.kp_t[a:n], streams.kp_name[a:n], streams.kp_x[a:n], streams.kp_y[a:n]) if n > a else None
            w.step(state.t_s, np.asarray(state.tool_pos_m, dtype=float), world.tool_quaternion_xyzw(),
                   np.asarray(user_input.axes, dtype=float), int(user_input.mode), chunks, kp)
            self._apply(w.poll())

    def _add_fixation(self, f: dict) -> None:
        self.n_fixations += 1
        self.frames.add_event({"kind": "fixation", "start_s": f["start_s"], "end_s": f["end_s"], "x_px": f["x_px"], "y_px": f["y_px"],
                               "label": f["label"], "probs": dict(f["p"])})

    def _apply(self, results: list[tuple]) -> None:
        """The display worker's results: newest belief and concern, every fixation."""
        fr = self.frames
        for t, belief, fixations, concern in results:
            if t is not None:
                self._display_t = t
            if self.tracker is None and belief is not None:
                fr.belief = belief
            for f in fixations:
                if self.tracker is None:
                    self._add_fixation(f)
            if concern is not None:
                fr.concern = concern

    # ------------------------------------------------------------------ after every step: frames, then pace
    def on_step(self, t_s: float, streams) -> None:
        st = self.stats
        now = time.perf_counter()
        if self._wall0 is None:
            self._wall0, self._t0 = now, t_s - self.dt_s  # the first step's work counts from its start
        fr = self.frames
        if fr is not None:
            wall = time.time()
            while self._n_chunks < len(streams.gaze_t):
                k = self._n_chunks
                self._n_chunks += 1
                for t, x, y, c in zip(streams.gaze_t[k].tolist(), streams.gaze_x[k].tolist(), streams.gaze_y[k].tolist(), streams.gaze_conf[k].tolist()):
                    fr.add_gaze(t, x, y, c, wall)
                self._n_samples += len(streams.gaze_t[k])
            n = len(streams.kp_t)
            for i in range(self._n_kp, n):
                self._kp_latest[streams.kp_name[i]] = (streams.kp_t[i], [streams.kp_x[i], streams.kp_y[i]])
            self._n_kp = n
            if fr.due(now):
                # the newest frame's keypoints only (a hidden keypoint disappears)
                t_new = max((v[0] for v in self._kp_latest.values()), default=None)
                fr.keypoints = {k: v[1] for k, v in self._kp_latest.items() if v[0] >= t_new - 1e-9}
                fr.t_s = t_s
                fr.tick(self.health)
        st.steps += 1
        deadline = self._wall0 + (t_s - self._t0) / self.pace
        now = time.perf_counter()
        st.lag_ms = (now - deadline) * 1000.0
        if now > deadline:
            st.overruns += 1
            st.max_lag_ms = max(st.max_lag_ms, st.lag_ms)
        else:
            time.sleep(deadline - now)
        st.wall_s = time.perf_counter() - self._wall0

    def finish(self, result: TrialResult) -> None:
        """The trial ended: the display worker's last results, the last gaze chunk (measured
        after the last step) and a last frame."""
        fr = self.frames
        if fr is None:
            return
        if self.worker is not None:
            self._apply(self.worker.close())
        g = result.gaze
        wall = time.time()
        for t, x, y, c in zip(g.timestamp_s[self._n_samples:].tolist(), g.x_px[self._n_samples:].tolist(),
                              g.y_px[self._n_samples:].tolist(), g.confidence[self._n_samples:].tolist()):
            fr.add_gaze(t, x, y, c, wall)
        self._n_samples = len(g)
        fr.t_s = float(g.timestamp_s[-1]) if len(g) else fr.t_s
        fr.publish(self.health())

    def health(self) -> dict:
        st, d = self.stats, self.driver
        h = {"steps": st.steps, "overruns": st.overruns, "max_lag_ms": round(st.max_lag_ms, 3), "lag_ms": round(st.lag_ms, 3),
             "pace": self.pace, "driver": "human" if d.human else "sim", "human_inputs": d.n_inputs, "gaze_samples": self.frames.n_samples + len(self.frames.gaze)}
        if self.feed is not None:
            h["bad_inputs"] = self.feed.n_bad_inputs
        h["fixations"] = self.n_fixations
        if self.worker is not None:
            # how far the display worker's newest result trails the simulation, s
            h["display_lag_s"] = None if self._display_t is None else round(self._t_now - self._display_t, 3)
        return h


def run_realtime_trial(config: TrialConfig, *, policy=None, pace: float = 1.0, feed=None, joystick=None, driver: str = "auto",
                       rate_hz: float = 30.0, stop: threading.Event | None = None) -> tuple[TrialResult, PaceStats, HumanDriver]:
    """Run one simulated trial at ``pace`` x wall-clock speed (see the module docstring).

    Parameters
    ----------
    config: the trial.
    policy: the control policy (teleoperation by default).
    pace: simulated seconds per wall second (1 = real time; > 1 faster, e.g. for tests).
    feed: a :class:`~gazeassist.live.console.feed.ConsoleFeed` for frames and the page's
        keys, or None (no console).
    joystick: a started Linux joystick, or None.
    driver: ``auto``, ``human`` or ``sim`` (:class:`HumanDriver`).
    rate_hz: most console frames per second, Hz.
    stop: set it to end the trial ("done" at the next step).

    Returns
    -------
    (result, pacing stats, the driver: who drove and how many human inputs came)
    """
    from gazeassist.sim.trial import TeleopPolicy

    if not pace > 0:
        raise ValueError(f"pace must be positive, got {pace}")
    human = HumanDriver(feed, joystick, driver=driver, stop=stop)
    run = _Run(pace=pace, feed=feed, driver=human, rate_hz=rate_hz, dt_s=1.0 / config.control_hz)
    wrapped = _DisplayPolicy(policy if policy is not None else TeleopPolicy(), run)
    try:
        result = run_trial(config, policy=wrapped, on_step=run.on_step, input_override=human)
    except BaseException:
        if run.worker is not None:
            run.worker.close(timeout_s=1.0)
        raise
    run.finish(result)
    result.info["realtime"] = {"pace": pace, "steps": run.stats.steps, "overruns": run.stats.overruns,
                               "max_lag_ms": run.stats.max_lag_ms, "wall_s": run.stats.wall_s, "driver": driver,
                               "human_inputs": human.n_inputs}
    return result, run.stats, human
