"""Goal beliefs the way a live system computes them, step by step: one tracker, online and offline.

:class:`GoalBeliefTracker` composes, per control step,

- the *streaming* fixation detector (:class:`gazeassist.events.StreamingDetector`, fitted
  on the first ``calibration_s`` of the trial's own gaze, which is then replayed through
  it, as the live pipeline's ``DetectorStage`` does) and the *streaming* labeler
  (:class:`gazeassist.labeling.StreamingLabeler`), on gaze samples older than
  ``gaze_latency_s`` (what a tracker pipeline with that latency has delivered by then);
- the gaze goal model's stream (:meth:`GazeGoalModel.stream`), fed each labeled fixation
  with the labeler's keypoint probabilities;
- the joystick goal belief (:class:`gazeassist.intent.joystick.JoystickGoalBelief`), fed
  the user's twist D(u) at the arm's pose;
- the fusion (:class:`gazeassist.intent.fusion.FusedGoalBelief`: divides by the prior;
  a stale gaze term decays to the prior).

Closed-loop policies (:mod:`gazeassist.study.goal_policies`) run it inside the trial;
:func:`replay_beliefs` runs the *same object* over a trial's logs afterwards (so
teleoperation trials and recorded sessions are scored by the same machinery). With the
same inputs the two give identical beliefs (tested).

The user's twist is rebuilt from the logs as the policies build it: the modal mapping
D(u) of the joystick axes and mode, turning in the end-effector frame, which is the tool
frame of the robot log times the Mico's fixed hand-to-fork transform.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from gazeassist.assist.modal import twist_from_input
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples, JoystickLog, KeypointTracks, RobotLog

#: Belief names a tracker reports.
BELIEF_NAMES = ("joystick", "gaze", "fused")
#: Latency of the gaze pipeline the closed loop sees, seconds (the simulator delivers gaze
#: in 80 ms chunks, about a real Pupil pipeline's delay, so everything older has arrived).
GAZE_LATENCY_S = 0.08


def _ee_to_tool() -> Rotation:
    from gazeassist.sim.mico import fork_tip_in_ee

    return Rotation.from_matrix(fork_tip_in_ee()[:3, :3])


_TOOL_TO_EE: Rotation | None = None
_IDENTITY = Rotation.identity()


def user_twist(axes: np.ndarray, mode: int, tool_quat_xyzw: np.ndarray) -> np.ndarray:
    """(6,) the user's modal twist D(u) (m/s, rad/s, base frame) at a tool orientation.

    Mode 0 translates in the base frame; modes 1 and 2 turn in the end-effector frame,
    ``tool * (hand -> tool)^-1`` for the Mico's fork.
    """
    global _TOOL_TO_EE
    a = np.asarray(axes, dtype=float)
    if not np.any(a):
        return np.zeros(6)
    if int(mode) == 0:
        return twist_from_input(a, 0, _IDENTITY)
    if _TOOL_TO_EE is None:
        _TOOL_TO_EE = _ee_to_tool().inv()
    return twist_from_input(a, int(mode), Rotation.from_quat(tool_quat_xyzw) * _TOOL_TO_EE)


def default_gaze_model():
    """The gaze goal model used when none is given: constant emissions, α = :data:`DEFAULT_ALPHA`."""
    from gazeassist.intent.gaze_constant import ConstantGazeGoalModel

    return ConstantGazeGoalModel(alpha=DEFAULT_ALPHA)


#: Streaming labeler settings of the tracker: the labeling layer's default (the
#: self-fitting HMM with its own none state). On the design users (seed 0, 3 users x 2
#: teleoperation trials) it labelled 93.4 % of fixations right against 90.5 % with an added
#: 3° none threshold and 84.5 % for fixed-weight Viterbi + 3°; morsel-label precision
#: 85-86 % for all three. The study reports on other seeds.
DEFAULT_LABELER_PARAMS: dict = {}

#: α of the default constant gaze model (demo, ``gazeassist infer`` without a model file).
#: The study fits its own on held-out training users; such fits (teleoperation trials of
#: users from seed 10001, thesis-level gaze) chose α = 2.9-3.3, hence 3.
DEFAULT_ALPHA = 3.0


class _KeypointStore:
    """Keypoint detections arriving in time order; the frames inside a fixation, by name."""

    def __init__(self, names: Sequence[str], frame_tolerance_s: float = 1.0 / 30.0) -> None:
        self.names = list(names)
        self._t: dict[str, list[float]] = {n: [] for n in self.names}
        self._xy: dict[str, list[tuple[float, float]]] = {n: [] for n in self.names}
        self._arrays: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.tolerance_s = float(frame_tolerance_s)

    def add(self, t: Sequence[float], name: Sequence[str], x: Sequence[float], y: Sequence[float]) -> None:
        for ti, ni, xi, yi in zip(t, name, x, y):
            ni = str(ni)
            if ni in self._t and xi == xi and yi == yi:
                self._t[ni].append(float(ti))
                self._xy[ni].append((float(xi), float(yi)))
        self._arrays.clear()

    def _array(self, n: str) -> tuple[np.ndarray, np.ndarray]:
        a = self._arrays.get(n)
        if a is None:
            a = self._arrays[n] = (np.asarray(self._t[n], dtype=float), np.asarray(self._xy[n], dtype=float).reshape(-1, 2))
        return a

    def during(self, start_s: float, end_s: float, now_s: float) -> dict[str, np.ndarray]:
        """name -> (f, 2) pixels of the frames in [start, end] (else the nearest within tolerance of the middle)."""
        out = {}
        mid = 0.5 * (start_s + end_s)
        for n in self.names:
            t, xy = self._array(n)
            if not len(t):
                continue
            a = int(np.searchsorted(t, start_s, side="left"))
            b = int(np.searchsorted(t, end_s, side="right"))
            if b > a:
                out[n] = xy[a:b]
                continue
            j = int(np.argmin(np.abs(t - mid)))
            if abs(t[j] - mid) <= self.tolerance_s and t[j] <= now_s:
                out[n] = xy[j:j + 1]
        return out


@dataclass
class TrackerLog:
    """Per-step beliefs and the labeled fixations a tracker produced."""

    goal_names: list[str]
    times_s: list[float] = field(default_factory=list)
    beliefs: dict[str, list[np.ndarray]] = field(default_factory=lambda: {k: [] for k in BELIEF_NAMES})
    fixations: list[dict] = field(default_factory=list)

    def frame(self, which: str) -> pd.DataFrame:
        """The canonical belief table of one belief: ``timestamp_s`` + ``p_<goal>``."""
        b = np.asarray(self.beliefs[which], dtype=float).reshape(-1, len(self.goal_names))
        d = {"timestamp_s": np.asarray(self.times_s, dtype=float)}
        d.update({f"p_{g}": b[:, i] for i, g in enumerate(self.goal_names)})
        return pd.DataFrame(d)

    def labeled_fixations(self, keypoint_names: Sequence[str]) -> Fixations:
        """The labeled fixations (``label`` and ``p_<keypoint>`` extras)."""
        f = self.fixations
        col = (lambda k: np.array([r[k] for r in f], dtype=float))
        extra = {"label": np.array([r["label"] for r in f], dtype=object).astype(str)}
        for n in keypoint_names:
            extra[f"p_{n}"] = np.array([r["p"].get(n, 0.0) for r in f], dtype=float)
        extra["duration_s"] = col("end_s") - col("start_s") if f else np.zeros(0)
        return Fixations(col("start_s"), col("end_s"), col("x_px"), col("y_px"), extra)


class GoalBeliefTracker:
    """Joystick, gaze and fused goal beliefs, one control step at a time.

    Parameters
    ----------
    goals: the candidate goals (:class:`~gazeassist.base.goals.GoalSet`).
    camera: world camera of the gaze pixels (for detection and labeling).
    keypoint_names: the scene keypoints the labeler chooses among (the goals' keypoints among them).
    sources: ``"joystick"`` and/or ``"gaze"``; a missing source's belief is the prior.
    gaze_model: a fitted gaze goal model; :func:`default_gaze_model` when ``None``.
    detector: streaming detector method (``gazeassist.events``).
    calibration_s: seconds of the trial's first gaze the detector is fitted on.
    gaze_latency_s: only gaze samples older than this are processed at a step, seconds.
    labeler_params: keyword arguments of :class:`~gazeassist.labeling.StreamingLabeler`
        (over :data:`DEFAULT_LABELER_PARAMS`).
    joystick_params: keyword arguments of :class:`~gazeassist.intent.joystick.JoystickGoalBelief`.
    fusion_params: keyword arguments of :class:`~gazeassist.intent.fusion.FusedGoalBelief`.
    """

    def __init__(self, goals, camera, keypoint_names: Sequence[str], *, sources: Sequence[str] = ("joystick", "gaze"),
                 gaze_model=None, detector: str = "ibmm", calibration_s: float = 1.5,
                 gaze_latency_s: float = GAZE_LATENCY_S, labeler_params: dict | None = None,
                 joystick_params: dict | None = None, fusion_params: dict | None = None) -> None:
        from gazeassist.intent.fusion import FusedGoalBelief

        bad = [s for s in sources if s not in ("joystick", "gaze")]
        if bad or not sources:
            raise GazeassistError(f"sources must be joystick and/or gaze, got {list(sources)}", column="sources")
        self.goals = goals
        self.goal_names = list(goals.names)
        self.n = len(self.goal_names)
        self.sources = tuple(sources)
        self.camera = camera
        self.keypoint_names = [str(k) for k in keypoint_names]
        missing = [k for k in goals.keypoints if k not in self.keypoint_names]
        if missing and "gaze" in self.sources:
            raise GazeassistError(f"goal keypoint(s) {missing} are not among the scene keypoints "
                                  f"({', '.join(self.keypoint_names)})", column="keypoint")
        self.prior = np.full(self.n, 1.0 / self.n)
        self.log = TrackerLog(self.goal_names)
        self._joy = None
        if "joystick" in self.sources:
            from gazeassist.intent.joystick import JoystickGoalBelief

            self._joy = JoystickGoalBelief(goals, **(joystick_params or {}))
        self._gaze_on = "gaze" in self.sources
        self._fused = FusedGoalBelief(self.n, **(fusion_params or {}))
        if self._gaze_on:
            from gazeassist.labeling import StreamingLabeler

            self.gaze_model = gaze_model if gaze_model is not None else default_gaze_model()
            self._stream = self.gaze_model.stream(goals)
            self._labeler = StreamingLabeler(camera, self.keypoint_names, **{**DEFAULT_LABELER_PARAMS, **(labeler_params or {})})
            self._kp = _KeypointStore(self.keypoint_names)
        self.detector_name = detector
        self.calibration_s = float(calibration_s)
        self.latency_s = float(gaze_latency_s)
        self._g_t: list[np.ndarray] = []
        self._g_x: list[np.ndarray] = []
        self._g_y: list[np.ndarray] = []
        self._g_c: list[np.ndarray] = []
        self._chunk = 0  # next chunk to process
        self._pos = 0  # next sample inside it
        self._sd = None
        self._calib: list[tuple[float, float, float, float]] = []
        self._recent: list[tuple[float, float, float]] = []  # (t, x, y) kept to cut fixations from
        self.n_calibration_failures = 0
        self._fed_chunks = 0  # gaze chunks and keypoint rows of a running trial's streams taken so far
        self._fed_kp_rows = 0

    # ------------------------------------------------------------------ inputs
    def add_gaze(self, t_s, x_px, y_px, confidence) -> None:
        """Gaze samples as they arrive (in time order; any chunking)."""
        if not self._gaze_on:
            return
        self._g_t.append(np.asarray(t_s, dtype=float))
        self._g_x.append(np.asarray(x_px, dtype=float))
        self._g_y.append(np.asarray(y_px, dtype=float))
        self._g_c.append(np.asarray(confidence, dtype=float))

    def add_keypoints(self, t_s, name, x_px, y_px) -> None:
        """Keypoint detections as they arrive (long format rows, time order)."""
        if self._gaze_on:
            self._kp.add(t_s, name, x_px, y_px)

    def feed(self, streams) -> None:
        """Take what a running trial's :class:`~gazeassist.sim.trial.TrialStreams` gained since the last call.

        The closed-loop policies call this every control step, so the tracker sees gaze
        chunks and keypoint rows as they arrive and nothing before.
        """
        while self._fed_chunks < len(streams.gaze_t):
            k = self._fed_chunks
            self.add_gaze(streams.gaze_t[k], streams.gaze_x[k], streams.gaze_y[k], streams.gaze_conf[k])
            self._fed_chunks += 1
        n = len(streams.kp_t)
        if n > self._fed_kp_rows:
            a = self._fed_kp_rows
            self.add_keypoints(streams.kp_t[a:n], streams.kp_name[a:n], streams.kp_x[a:n], streams.kp_y[a:n])
            self._fed_kp_rows = n

    # ------------------------------------------------------------------ gaze pipeline
    def _fixations_closed(self, t: float, x: float, y: float, c: float) -> Fixations | None:
        if self._sd is None:
            self._calib.append((t, x, y, c))
            if t - self._calib[0][0] < self.calibration_s:
                return None
            return self._calibrate()
        return self._sd.push(t, x, y, c)

    def _calibrate(self) -> Fixations | None:
        from gazeassist.events import StreamingDetector, make_detector

        b = np.array(self._calib, dtype=float)
        gaze = GazeSamples(b[:, 0], b[:, 1], b[:, 2], b[:, 3])
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                det = make_detector(self.detector_name).fit(gaze, self.camera)
        except GazeassistError:
            # too little usable gaze yet: keep buffering and try again a second later
            self.n_calibration_failures += 1
            self.calibration_s += 1.0
            return None
        self._sd = StreamingDetector(det, self.camera)
        closed = [self._sd.push(*row) for row in self._calib]
        self._calib = []
        closed = [f for f in closed if len(f)]
        if not closed:
            return None
        if len(closed) == 1:
            return closed[0]
        return Fixations(np.concatenate([f.start_s for f in closed]), np.concatenate([f.end_s for f in closed]),
                         np.concatenate([f.x_px for f in closed]), np.concatenate([f.y_px for f in closed]))

    def _label(self, fix: Fixations, now_s: float) -> None:
        from gazeassist.labeling import FixationRecord

        g = np.asarray(self._recent, dtype=float).reshape(-1, 3)
        for i in range(len(fix)):
            s, e = float(fix.start_s[i]), float(fix.end_s[i])
            sel = (g[:, 0] >= s) & (g[:, 0] <= e)
            rec = FixationRecord(s, e, g[sel, 1:3], self._kp.during(s, e, now_s), float(fix.x_px[i]), float(fix.y_px[i]))
            res = self._labeler.push_fixation(rec)
            probs = {n: float(p) for n, p in zip(self.keypoint_names, res.probabilities)}
            b = self._stream.push(s, e, res.label, probs)
            self._fused.push_gaze(e, b)
            self.log.fixations.append({"start_s": s, "end_s": e, "x_px": float(fix.x_px[i]), "y_px": float(fix.y_px[i]),
                                       "label": res.label, "p": probs})

    def _process_gaze(self, t_s: float) -> None:
        limit = t_s - self.latency_s
        while self._chunk < len(self._g_t):
            ts = self._g_t[self._chunk]
            xs, ys, cs = self._g_x[self._chunk], self._g_y[self._chunk], self._g_c[self._chunk]
            while self._pos < len(ts):
                t = float(ts[self._pos])
                if not t < limit:
                    return
                x, y, c = float(xs[self._pos]), float(ys[self._pos]), float(cs[self._pos])
                self._pos += 1
                self._recent.append((t, x, y))
                fix = self._fixations_closed(t, x, y, c)
                if fix is not None and len(fix):
                    self._label(fix, t)
                    # keep the gaze of the last ~2 fixations' worth (max fixation 1 s, cut pieces)
                    cut = float(fix.end_s[-1]) - 0.05
                    k = 0
                    while k < len(self._recent) and self._recent[k][0] < cut:
                        k += 1
                    del self._recent[:k]
            self._chunk += 1
            self._pos = 0

    # ------------------------------------------------------------------ the step
    def step(self, t_s: float, position_m: np.ndarray, rotation_xyzw: np.ndarray, twist: np.ndarray) -> dict[str, np.ndarray]:
        """Beliefs at control step ``t_s`` (name -> (n_goals,)), after the user's twist D(u).

        Parameters
        ----------
        t_s: time, seconds.
        position_m: (3,) fork-tip position, base frame.
        rotation_xyzw: (4,) tool orientation, base frame.
        twist: (6,) the user's twist D(u) at this step (m/s, rad/s).
        """
        if self._gaze_on:
            self._process_gaze(float(t_s))
            p_gaze = self._stream.belief(float(t_s))
        else:
            p_gaze = self.prior.copy()
        if self._joy is not None:
            p_joy = np.asarray(self._joy.update(float(t_s), position_m, rotation_xyzw, twist), dtype=float).copy()
        else:
            p_joy = self.prior.copy()
        p_fused = self._fused.update(float(t_s), p_joy) if self._gaze_on else p_joy.copy()
        out = {"joystick": p_joy, "gaze": p_gaze, "fused": p_fused}
        self.log.times_s.append(float(t_s))
        for k in BELIEF_NAMES:
            self.log.beliefs[k].append(out[k])
        return out


def control_steps(joystick: JoystickLog, robot: RobotLog) -> np.ndarray:
    """Row indices of the control steps at which a policy acted (before "done"; not the final log row)."""
    n = min(len(joystick.timestamp_s), len(robot.timestamp_s))
    if n and not np.allclose(joystick.timestamp_s[:n], robot.timestamp_s[:n], atol=1e-6):
        raise GazeassistError("joystick and robot logs are not on the same control steps", column="timestamp_s")
    rows = np.arange(max(n - 1, 0)) if n > 1 else np.arange(n)
    done = joystick.extra.get("done")
    if done is not None:
        rows = rows[np.asarray(done)[rows] == 0]
    return rows


def replay_beliefs(
    goals,
    *,
    joystick: JoystickLog | None,
    robot: RobotLog | None,
    gaze: GazeSamples | None = None,
    keypoints: KeypointTracks | None = None,
    camera=None,
    keypoint_names: Sequence[str] | None = None,
    sources: Sequence[str] = ("joystick", "gaze"),
    gaze_model=None,
    times_s: np.ndarray | None = None,
    **tracker_params,
) -> TrackerLog:
    """Run a :class:`GoalBeliefTracker` over a trial's logs, one row per control step.

    Control steps are the robot log's rows (before "done" when the joystick log says so);
    with no joystick source and no logs, ``times_s`` gives the steps.
    """
    if "joystick" in sources and (joystick is None or robot is None):
        raise GazeassistError("the joystick belief needs the joystick and robot logs", column="joystick")
    if "gaze" in sources and (gaze is None or keypoints is None or camera is None):
        raise GazeassistError("the gaze belief needs gaze, keypoints and the camera", column="gaze")
    names = list(keypoint_names) if keypoint_names is not None else sorted({str(n) for n in keypoints.name}) if keypoints is not None else []
    tr = GoalBeliefTracker(goals, camera, names, sources=sources, gaze_model=gaze_model, **tracker_params)
    if "gaze" in sources:
        tr.add_gaze(gaze.timestamp_s, gaze.x_px, gaze.y_px, gaze.confidence)
        tr.add_keypoints(keypoints.timestamp_s, keypoints.name, keypoints.x_px, keypoints.y_px)
    if joystick is not None and robot is not None:
        rows = control_steps(joystick, robot)
        for k in rows:
            u = user_twist((joystick.axis_0[k], joystick.axis_1[k]), int(joystick.mode[k]), robot.ee_quat_xyzw[k])
            tr.step(float(robot.timestamp_s[k]), robot.ee_pos_m[k], robot.ee_quat_xyzw[k], u)
    else:
        if times_s is None:
            raise GazeassistError("no robot log: give the control-step times", column="timestamp_s")
        for t in np.asarray(times_s, dtype=float):
            tr.step(float(t), np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(6))
    return tr.log


def replay_trial(result, *, sources: Sequence[str] = ("joystick", "gaze"), gaze_model=None, **tracker_params) -> TrackerLog:
    """:func:`replay_beliefs` on a :class:`~gazeassist.sim.trial.TrialResult` (its goals and world keypoints)."""
    if result.goals is None:
        raise GazeassistError("trial has no goals", column="goals")
    names = _keypoint_names(result)
    return replay_beliefs(result.goals, joystick=result.joystick, robot=result.robot, gaze=result.gaze,
                          keypoints=result.keypoints, camera=result.camera, keypoint_names=names, sources=sources,
                          gaze_model=gaze_model, **tracker_params)


def _keypoint_names(result) -> list[str]:
    """The scene's keypoints in world order when known (trial.json), else those seen in keypoints."""
    names = result.info.get("keypoint_names") if isinstance(result.info, dict) else None
    if names:
        return [str(n) for n in names]
    seen = {str(n) for n in result.keypoints.name}
    order = ["joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "end_effector", "fork_tip"]
    out = [n for n in order if n in seen]
    out += sorted(n for n in seen if n not in out)
    for k in (result.goals.keypoints if result.goals is not None else []):
        if k not in out:
            out.append(k)
    return out


def as_gaze_goal_trial(result, log: TrackerLog, keypoint_names: Sequence[str], *, user_id: str | None = None):
    """A :class:`~gazeassist.intent.gaze_features.GazeGoalTrial` of a trial with the tracker's labeled fixations."""
    from gazeassist.intent.gaze_features import GazeGoalTrial

    info = result.info
    changes = [(float(c["t_s"]), str(c["goal"])) for c in info.get("goal_changes", [])]
    start = float(result.robot.timestamp_s[0]) if len(result.robot.timestamp_s) else 0.0
    end = float(info["completion_time_s"]) if info.get("completion_time_s") is not None else float(info["duration_s"])
    return GazeGoalTrial(log.labeled_fixations(keypoint_names), result.goals, str(info["goal"]), changes,
                         duration_s=end, start_s=start, trial_id=str(info.get("trial_id", "trial")),
                         user_id=user_id or str(info["user"]["user_id"]))

