"""The one online assistance loop: inputs in any interleaving, one safe twist per control step.

:class:`AssistLoop` composes, per control step ``step(t_s)``:

1. *gaze* (:class:`~gazeassist.loop.gaze_pipeline.GazePipeline`): every gaze sample older
   than ``gaze_latency_s`` (what a tracker pipeline with that latency has delivered by
   then) goes through the streaming detector (fitted on the first ``calibration_s`` of
   gaze), the streaming labeler and the gaze goal model's stream;
2. *joystick belief* (:class:`~gazeassist.intent.joystick.JoystickGoalBelief`) fed the
   user's twist D(u) at the arm's pose; *fusion*
   (:class:`~gazeassist.intent.fusion.FusedGoalBelief`: divides by the prior; a stale gaze
   term decays to the prior);
3. *concern and β per obstacle* (:mod:`gazeassist.intent.concern`,
   :class:`~gazeassist.assist.obstacle.MarginBeta`), from the fixations labeled in 1 and
   the tool's distance to each obstacle box;
4. *assistance*: hindsight optimisation or policy blending on the belief acted on,
   translation and rotation each weighted by how much the goals the belief keeps agree
   on its direction (``agreement``, the default; or scaled by the belief's
   :func:`confidence`: a belief no more certain than the prior gives exactly the user's
   input), never opposing the user's command (:func:`yield_to_user`), plus the obstacle
   term where the arm is within the margin Δ(β);
5. *the safety envelope* (:class:`~gazeassist.loop.safety.SafetyEnvelope`).

Clocks (in one place, here). Gaze and keypoints carry the tracker's clock; joystick,
robot state and steps the loop's clock (wall clock live, simulated time in the study).
``tracker_clock="shared"`` (study, simulation, replay): the two are one clock.
``"offset"`` (live): each gaze push may carry its receipt time on the loop clock; the
offset tracker − loop is the running maximum of ``t_sample − t_received`` (the
least-delayed sample), reset when the tracker's clock jumps (e.g. backwards).

Configure with :class:`LoopConfig` (a dataclass; :meth:`LoopConfig.from_toml` reads one
from a ``[loop]`` table). The study's conditions are presets of it
(:mod:`gazeassist.loop.presets`).
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.assist.modal import twist_from_input
from gazeassist.base.errors import GazeassistError
from gazeassist.loop.gaze_pipeline import FITS, GazePipeline, make_executor
from gazeassist.loop.interfaces import GazeSample, JoystickInput, KeypointObservation, RobotState, SafetyStatus, StepOutput
from gazeassist.loop.log import BELIEF_NAMES, LoopLog
from gazeassist.loop.safety import SafetyEnvelope, SafetyLimits

#: Latency of the gaze pipeline the loop assumes, s (the simulator delivers gaze in 80 ms
#: chunks, about a real Pupil pipeline's delay, so everything older has arrived).
GAZE_LATENCY_S = 0.08
#: α of the default constant gaze model (demo, ``gazeassist infer`` without a model file).
#: The study fits its own on held-out training users; such fits (teleoperation trials of
#: users from seed 10001, thesis-level gaze) chose α = 2.9-3.3, hence 3.
DEFAULT_ALPHA = 3.0
#: Streaming labeler settings: the labeling layer's default (the self-fitting HMM with its
#: own none state). On the design users (seed 0, 3 users x 2 teleoperation trials) it
#: labelled 93.4 % of fixations right against 90.5 % with an added 3° none threshold and
#: 84.5 % for fixed-weight Viterbi + 3°; morsel-label precision 85-86 % for all three.
DEFAULT_LABELER_PARAMS: dict = {}
ARBITRATIONS = ("hindsight", "blend", "none")
CONCERNS = ("none", "fixed", "distance", "gaze", "learned", "gaze+distance")
CONFIDENCES = ("none", "entropy", "margin", "agreement")
TRACKER_CLOCKS = ("shared", "offset")
_IDENTITY = Rotation.identity()


def default_gaze_model():
    """The gaze goal model used when none is given: constant emissions, α = :data:`DEFAULT_ALPHA`."""
    from gazeassist.intent.gaze_constant import ConstantGazeGoalModel

    return ConstantGazeGoalModel(alpha=DEFAULT_ALPHA)


def _ee_from_tool() -> Rotation:
    from gazeassist.base.mico_kinematics import fork_tip_in_ee

    return Rotation.from_matrix(fork_tip_in_ee()[:3, :3]).inv()


_TOOL_TO_EE: list[Rotation] = []


def ee_rotation_from_tool(tool_quat_xyzw) -> Rotation:
    """The Mico's end-effector frame from its tool (fork) frame: ``tool * (hand -> tool)^-1``."""
    if not _TOOL_TO_EE:
        _TOOL_TO_EE.append(_ee_from_tool())
    return Rotation.from_quat(tool_quat_xyzw) * _TOOL_TO_EE[0]


def user_twist(axes, mode: int, ee_rotation: Rotation | None) -> np.ndarray:
    """(6,) the user's modal twist D(u) (m/s, rad/s, base frame).

    Mode 0 translates in the base frame; modes 1 and 2 turn in the end-effector frame
    ``ee_rotation`` (ada_teleoperation's ``UserInputMapper``), in the base frame while it is
    not known (``None``: no robot state yet) — still the mode's motion, never another
    mode's. A stick at rest is zero.
    """
    a = np.asarray(axes, dtype=float)
    if not np.any(a):
        return np.zeros(6)
    if int(mode) == 0 or ee_rotation is None:
        return twist_from_input(a, int(mode), _IDENTITY)
    return twist_from_input(a, int(mode), ee_rotation)


def yield_to_user(assisted: np.ndarray, user: np.ndarray) -> np.ndarray:
    """The assisted twist without the part of the assistance that opposes the user's command.

    Per part (translation m/s, rotation rad/s): the correction c = a − D(u) loses its
    component along D(u) when that component is negative, so the user's commanded motion
    is never slowed or reversed by the goal assistance (it may still be bent sideways and
    added to in the directions the user does not command, e.g. the axes of the other joystick
    modes). A part the user does not command (zero) is left as it is. Returns a new array.
    """
    a = np.array(assisted, dtype=float).reshape(6)
    for lo in (0, 3):
        uu = user[lo:lo + 3]
        n2 = float(uu @ uu)
        if n2 > 0.0:
            along = float((a[lo:lo + 3] - uu) @ uu) / n2
            if along < 0.0:
                a[lo:lo + 3] -= along * uu
    return a


def _box_distance(x: float, y: float, z: float, c: tuple, h: tuple) -> float:
    """Signed distance of one point to an axis-aligned box (centre c, half sizes h), m;
    :meth:`BoxObstacle.signed_distance` for a single point, in plain floats (hot path)."""
    qx, qy, qz = abs(x - c[0]) - h[0], abs(y - c[1]) - h[1], abs(z - c[2]) - h[2]
    ox, oy, oz = max(qx, 0.0), max(qy, 0.0), max(qz, 0.0)
    return math.sqrt(ox * ox + oy * oy + oz * oz) + min(max(qx, qy, qz), 0.0)


def confidence(belief: np.ndarray, prior: np.ndarray, kind: str) -> float:
    """Weight in [0, 1] of assistance for a belief: 0 when it is no more certain than the prior.

    ``entropy``: 1 − H(b) / H(prior) (the prior's entropy; log n for a uniform prior);
    ``margin``: (lead of the top goal over the runner-up − the prior's lead) / (1 − the
    prior's lead); ``none``: 1 (the assistance's own arbitration only).
    """
    if kind == "none" or len(belief) < 2:
        return 1.0
    b = np.asarray(belief, dtype=float)
    if kind == "entropy":
        h0 = float(-(prior * np.log(prior)).sum())
        bb = b[b > 0]
        h = float(-(bb * np.log(bb)).sum())
        return float(min(max(1.0 - h / h0, 0.0), 1.0)) if h0 > 0 else 1.0
    top2 = np.partition(b, -2)[-2:]
    p2 = np.partition(prior, -2)[-2:]
    lead0 = float(p2[1] - p2[0])
    return float(min(max((float(top2[1] - top2[0]) - lead0) / (1.0 - lead0), 0.0), 1.0)) if lead0 < 1 else 1.0


@dataclass(frozen=True)
class ObstacleConfig:
    """The obstacle term (concern → β → margin Δ(β) → push), shared by every obstacle.

    concern: ``none`` (no obstacle term), ``fixed`` (β = ``beta0``), ``distance``
        (:class:`~gazeassist.intent.concern.DistanceConcern`), ``gaze``
        (:class:`~gazeassist.intent.concern.WindowShareConcern` on the labeled fixations),
        ``learned`` (a fitted ``LearnedConcern``, given to the loop), ``gaze+distance``
        (the larger of the two).
    margin_m, form, margin_exponent, margin_range_m: the cost
        (:class:`~gazeassist.assist.obstacle.ObstacleCost`).
    beta0, gamma, beta_min, beta_max: :class:`~gazeassist.assist.obstacle.MarginBeta`.
    gain_m_s: push speed per unit β, m/s.
    window_s, baseline_share, min_expected_s, soft_labels: the gaze concern's settings.
    distance_reference_m: the distance concern's r = 0 distance, m.
    open_fixation: the window score (``gaze``, ``gaze+distance``) also counts the fixation in
        progress (:meth:`~gazeassist.loop.gaze_pipeline.GazePipeline.open_fixation`), so
        concern rises during a long look, not only after the detector closes it.
    """

    concern: str = "none"
    margin_m: float = 0.04
    form: str = "hinge"
    margin_exponent: float = 0.5
    margin_range_m: tuple[float, float] = (0.02, 0.09)
    beta0: float = 0.1
    gamma: float = 1.05
    beta_min: float = 0.05
    beta_max: float = 1.5
    gain_m_s: float = 0.2
    window_s: float = 3.0
    baseline_share: float | str = 0.05
    min_expected_s: float = 0.25
    distance_reference_m: float = 0.15
    soft_labels: bool = False
    open_fixation: bool = True

    def __post_init__(self) -> None:
        if self.concern not in CONCERNS:
            raise GazeassistError(f"unknown concern '{self.concern}' (known: {', '.join(CONCERNS)})", column="concern")

    @property
    def gaze_based(self) -> bool:
        return self.concern in ("gaze", "learned", "gaze+distance")


@dataclass(frozen=True)
class LoopConfig:
    """How one :class:`AssistLoop` is composed.

    Attributes
    ----------
    sources: belief sources, ``joystick`` and/or ``gaze`` (a missing one's belief is the prior).
    belief: the belief acted on: ``joystick``, ``gaze`` or ``fused``.
    arbitration: ``hindsight`` (Javdani et al.), ``blend`` (policy blending) or ``none``
        (teleoperation: D(u), plus the obstacle term if any).
    confidence: scale assistance by the belief's confidence (:func:`confidence`):
        ``entropy``, ``margin`` or ``none``; or ``agreement`` (the default): weight translation
        and rotation assistance each by how much the goals the belief keeps agree on its
        direction (:func:`~gazeassist.assist.shared_autonomy.action_agreement`: a flat belief
        over goals in different directions stands down, goals that agree, e.g. on the
        fork's orientation, are assisted whatever the belief).
    confidence_full: the confidence from which assistance is full; below it the weight is
        confidence / confidence_full (1: the weight is the confidence itself). Either way a
        belief no more certain than the prior gives exactly the user's input.
    yield_to_user: goal assistance never opposes the user's command (:func:`yield_to_user`:
        the part of the correction against D(u) is dropped; the obstacle term is not).
    assist_at_rest: goal assistance may move the arm while the stick is at rest (off:
        assistance amplifies the user's motion, never starts one; the default for a robot).
    obstacle_at_rest: the obstacle term may move the arm while the stick is at rest.
    control_hz: the control rate (the watchdog's and the acceleration limit's period), Hz.
    gaze_latency_s: only gaze samples older than this are processed at a step, s.
    detector, calibration_s: the streaming detector and the seconds of gaze it is fitted on.
    fits: ``inline`` (deterministic: study, replay), ``background`` (a worker process:
        live) or ``thread`` (:mod:`gazeassist.loop.gaze_pipeline`).
    tracker_clock: ``shared`` or ``offset`` (module docstring).
    labeler_params, joystick_params, fusion_params, assistance_params: keyword arguments
        of the streaming labeler, the joystick belief, the fusion and the assistance.
    obstacle: the obstacle term.
    safety: the envelope's limits (the shipped ``safety.toml`` when ``None``).
    keep_log: keep every step's beliefs and fixations in :attr:`AssistLoop.log` (the
        study and replays read them; a long live session may turn it off).
    """

    sources: tuple[str, ...] = ("joystick", "gaze")
    belief: str = "fused"
    arbitration: str = "hindsight"
    confidence: str = "agreement"
    confidence_full: float = 1.0
    yield_to_user: bool = True
    assist_at_rest: bool = False
    obstacle_at_rest: bool = False
    control_hz: float = 100.0
    gaze_latency_s: float = GAZE_LATENCY_S
    detector: str = "ibmm"
    calibration_s: float = 1.5
    fits: str = "inline"
    tracker_clock: str = "shared"
    labeler_params: dict = field(default_factory=dict)
    joystick_params: dict = field(default_factory=dict)
    fusion_params: dict = field(default_factory=dict)
    assistance_params: dict = field(default_factory=dict)
    obstacle: ObstacleConfig = field(default_factory=ObstacleConfig)
    safety: SafetyLimits | None = None
    keep_log: bool = True

    def __post_init__(self) -> None:
        bad = [s for s in self.sources if s not in ("joystick", "gaze")]
        if bad or not self.sources:
            raise GazeassistError(f"sources must be joystick and/or gaze, got {list(self.sources)}", column="sources")
        for name, value, known in (("belief", self.belief, BELIEF_NAMES), ("arbitration", self.arbitration, ARBITRATIONS),
                                   ("confidence", self.confidence, CONFIDENCES), ("fits", self.fits, FITS),
                                   ("tracker_clock", self.tracker_clock, TRACKER_CLOCKS)):
            if value not in known:
                raise GazeassistError(f"unknown {name} '{value}' (known: {', '.join(known)})", column=name)
        if not 0 < self.confidence_full <= 1:
            raise GazeassistError(f"confidence_full must be in (0, 1], got {self.confidence_full}", column="confidence_full")
        if not self.control_hz > 0 or not self.gaze_latency_s >= 0 or not self.calibration_s > 0:
            raise GazeassistError("control_hz and calibration_s must be positive, gaze_latency_s >= 0", column="control_hz")

    @classmethod
    def from_toml(cls, path: str | Path, **overrides) -> "LoopConfig":
        """A config from a TOML file's ``[loop]`` table (``[loop.obstacle]``, ``[loop.safety] file = ...``)."""
        p = Path(path)
        try:
            data = tomllib.loads(p.read_text()).get("loop", {})
        except (OSError, tomllib.TOMLDecodeError) as e:
            raise GazeassistError(f"cannot read loop config: {e}", file=p) from None
        known = {f.name for f in fields(cls)}
        kw = {}
        for k, v in data.items():
            if k not in known:
                raise GazeassistError(f"unknown loop setting '{k}' (known: {', '.join(sorted(known))})", file=p, column=k)
            if k == "obstacle":
                v = ObstacleConfig(**{kk: tuple(vv) if isinstance(vv, list) else vv for kk, vv in v.items()})
            elif k == "safety":
                v = SafetyLimits.load(v.get("file"), **{kk: vv for kk, vv in v.items() if kk != "file"}) if isinstance(v, dict) else SafetyLimits.load(v)
            elif k == "sources":
                v = tuple(v)
            kw[k] = v
        return replace(cls(**kw), **overrides)


class AssistLoop:
    """The online composition (module docstring).

    Parameters
    ----------
    goals: the candidate goals (:class:`~gazeassist.base.goals.GoalSet`).
    camera: the world camera of the gaze pixels (needed with the gaze source or a gaze concern).
    keypoint_names: the scene keypoints the labeler chooses among (the goals' keypoints among them).
    config: the composition (:class:`LoopConfig`).
    gaze_model: a fitted gaze goal model; :func:`default_gaze_model` when ``None``.
    obstacles: obstacle boxes (:class:`~gazeassist.base.obstacles.BoxObstacle`), or later
        with :meth:`set_obstacles`.
    arm: the arm's geometry for obstacle clearances (``arm_samples()`` and
        ``arm_sample_with_jacobian(k)``, :class:`~gazeassist.loop.interfaces.ArmGeometry`);
        without it the tool point alone is kept clear.
    learned_concern: a fitted ``LearnedConcern`` (concern ``learned``).
    """

    def __init__(self, goals, camera=None, keypoint_names: Sequence[str] = (), config: LoopConfig | None = None, *,
                 gaze_model=None, obstacles: Sequence = (), arm=None, learned_concern=None) -> None:
        from gazeassist.intent.fusion import FusedGoalBelief

        self.config = cfg = config if config is not None else LoopConfig()
        self.goals = goals
        self.goal_names = tuple(goals.names)
        self.n = len(self.goal_names)
        self.camera = camera
        self.keypoint_names = [str(k) for k in keypoint_names]
        self.prior = np.full(self.n, 1.0 / self.n)
        self.sources = tuple(cfg.sources)
        self._gaze_on = "gaze" in self.sources
        self._needs_fixations = self._gaze_on or cfg.obstacle.gaze_based
        if self._needs_fixations:
            missing = [k for k in goals.keypoints if k not in self.keypoint_names]
            if missing and self._gaze_on:
                raise GazeassistError(f"goal keypoint(s) {missing} are not among the scene keypoints "
                                      f"({', '.join(self.keypoint_names)})", column="keypoint")
            if camera is None:
                raise GazeassistError("the gaze source and a gaze concern need the world camera", column="camera")
        if cfg.obstacle.concern == "learned" and learned_concern is None:
            raise GazeassistError("concern 'learned' needs a fitted LearnedConcern", column="concern")
        self.learned_concern = learned_concern
        self._joy = None
        if "joystick" in self.sources:
            from gazeassist.intent.joystick import JoystickGoalBelief

            self._joy = JoystickGoalBelief(goals, **cfg.joystick_params)
        self._fused = FusedGoalBelief(self.n, **cfg.fusion_params)
        self.gaze_model = (gaze_model if gaze_model is not None else default_gaze_model()) if self._needs_fixations else None
        self._executor = make_executor(cfg.fits)
        self.gaze: GazePipeline | None = None
        if self._needs_fixations:
            self.gaze = GazePipeline(goals, camera, self.keypoint_names, self.gaze_model, detector=cfg.detector,
                                     calibration_s=cfg.calibration_s,
                                     labeler_params={**DEFAULT_LABELER_PARAMS, **cfg.labeler_params}, executor=self._executor)
        self.assistance = None
        if cfg.arbitration != "none":
            from gazeassist.assist.shared_autonomy import HindsightAssistance, PolicyBlending

            self.assistance = (HindsightAssistance if cfg.arbitration == "hindsight" else PolicyBlending)(goals, **cfg.assistance_params)
        self.arm = arm
        self.period_s = 1.0 / float(cfg.control_hz)
        self.safety = SafetyEnvelope(cfg.safety, period_s=self.period_s)
        self.limits = self.safety.limits
        self.log = LoopLog(list(self.goal_names))
        self._joy_input: JoystickInput | None = None
        self._joy_seen_s = -math.inf  # loop clock of the newest input or liveness report
        self._joy_alive = True
        self._robot: RobotState | None = None
        self._ee_R: Rotation | None = None
        self._clock_offset_s: float | None = 0.0 if cfg.tracker_clock == "shared" else None
        self.counters = {"steps": 0, "bad_joystick": 0, "bad_robot": 0, "bad_gaze": 0, "bad_keypoints": 0,
                         "tracker_clock_resets": 0}
        self.set_obstacles(obstacles)

    # ------------------------------------------------------------------ scene
    def set_obstacles(self, obstacles: Sequence) -> None:
        """The obstacle boxes (restarts their concern and β)."""
        from gazeassist.assist.obstacle import MarginBeta, ObstacleCost
        from gazeassist.intent.concern import DistanceConcern, MaxConcern, WindowShareConcern

        oc = self.config.obstacle
        self.obstacles = list(obstacles) if oc.concern != "none" else []
        self._obs = []
        for box in self.obstacles:
            cost = ObstacleCost(box, margin_m=oc.margin_m, form=oc.form, margin_exponent=oc.margin_exponent,
                                beta_ref=oc.beta0, margin_range_m=tuple(oc.margin_range_m))
            beta = MarginBeta(beta0=oc.beta0, gamma=oc.gamma, beta_min=oc.beta_min, beta_max=oc.beta_max)
            window = WindowShareConcern(obstacle=box.name, window_s=oc.window_s, baseline_share=oc.baseline_share,
                                        soft=oc.soft_labels, min_expected_s=oc.min_expected_s)
            if oc.concern == "gaze":
                stream = window.stream()
            elif oc.concern == "gaze+distance":
                stream = MaxConcern(window, DistanceConcern(reference_m=oc.distance_reference_m)).stream()
            elif oc.concern == "learned":
                stream = self.learned_concern.stream()
            else:
                stream = DistanceConcern(reference_m=oc.distance_reference_m).stream()
            self._obs.append({"box": box, "cost": cost, "beta": beta, "stream": stream,
                              "c": tuple(float(v) for v in box.center_m), "h": tuple(float(v) / 2 for v in box.size_m)})

    # ------------------------------------------------------------------ inputs
    def push_gaze(self, t_s, x_px=None, y_px=None, confidence=None, *, received_s: float | None = None) -> None:
        """Gaze as it arrives (tracker clock): a :class:`GazeSample`, a sequence of them, or arrays.

        ``received_s``: loop-clock receipt time (``tracker_clock="offset"``).
        """
        if isinstance(t_s, GazeSample):
            t_s, x_px, y_px, confidence = t_s.t_s, t_s.x_px, t_s.y_px, t_s.confidence
        elif x_px is None and isinstance(t_s, (list, tuple)):
            if not t_s:
                return
            a = np.array([(g.t_s, g.x_px, g.y_px, g.confidence) for g in t_s], dtype=float)
            t_s, x_px, y_px, confidence = a[:, 0], a[:, 1], a[:, 2], a[:, 3]
        if self.gaze is None:
            return
        t = np.asarray(t_s, dtype=float).reshape(-1)
        if self.config.tracker_clock == "offset" and received_s is not None and len(t) and math.isfinite(float(received_s)):
            last = self.gaze.last_sample_t_s
            newest = float(np.nanmax(t)) if np.isfinite(t).any() else math.nan
            if math.isfinite(newest):
                if last is not None and newest < last - 1.0:
                    # the tracker's clock jumped backwards: a new clock, a new offset, new streams
                    self.counters["tracker_clock_resets"] += 1
                    self._reset_gaze()
                    self._clock_offset_s = None
                off = newest - float(received_s)
                self._clock_offset_s = off if self._clock_offset_s is None else max(self._clock_offset_s, off)
        n_before = self.gaze.n_rejected_samples
        self.gaze.add_gaze(t, x_px, y_px, confidence)
        self.counters["bad_gaze"] += self.gaze.n_rejected_samples - n_before

    def push_keypoints(self, obs: KeypointObservation | Sequence[KeypointObservation]) -> None:
        """Keypoints seen in world frames (tracker clock)."""
        if self.gaze is None:
            return
        for o in ([obs] if isinstance(obs, KeypointObservation) else obs):
            self.push_keypoint_rows(np.full(len(o.names), o.t_s), o.names, o.x_px, o.y_px)

    def push_keypoint_rows(self, t_s, name, x_px, y_px) -> None:
        """Keypoint detections as long-format rows (time order), tracker clock."""
        if self.gaze is not None:
            kp = self.gaze.keypoints
            n0 = kp.n_rejected
            kp.add(t_s, name, x_px, y_px)
            self.counters["bad_keypoints"] += kp.n_rejected - n0

    def push_joystick(self, inp: JoystickInput) -> None:
        """The stick's state (loop clock); it holds until the next one. Bad values are a stick at rest."""
        axes = np.asarray(inp.axes, dtype=float).reshape(-1)
        al = axes.tolist()
        ok = len(al) == 2 and math.isfinite(al[0]) and math.isfinite(al[1]) and math.isfinite(float(inp.t_s))
        mode = inp.mode
        if not ok or int(mode) not in (0, 1, 2):
            self.counters["bad_joystick"] += 1
            inp = JoystickInput(float(inp.t_s) if math.isfinite(float(inp.t_s)) else self._joy_seen_s, np.zeros(2),
                                int(mode) if int(mode) in (0, 1, 2) else 0, bool(inp.done), tuple(inp.buttons))
            axes = inp.axes
        if ok and (abs(al[0]) > 1.0 or abs(al[1]) > 1.0):
            inp = replace(inp, axes=np.clip(axes, -1.0, 1.0))
        self._joy_input = inp
        if math.isfinite(float(inp.t_s)):
            self._joy_seen_s = max(self._joy_seen_s, float(inp.t_s))

    def push_joystick_alive(self, alive: bool, t_s: float) -> None:
        """The joystick source's own liveness at ``t_s`` (loop clock): a stick held steady stays live."""
        self._joy_alive = bool(alive)
        if alive and math.isfinite(float(t_s)):
            self._joy_seen_s = max(self._joy_seen_s, float(t_s))

    def push_robot(self, state: RobotState) -> None:
        """The arm's state (loop clock, base frame). A state with NaN/inf is dropped (counted)."""
        p = np.asarray(state.position_m, dtype=float).reshape(-1)
        q = np.asarray(state.rotation_xyzw, dtype=float).reshape(-1)
        e = np.asarray(state.ee_rotation_xyzw, dtype=float).reshape(-1)
        ok = p.shape == (3,) and q.shape == (4,) and e.shape == (4,) and math.isfinite(float(state.t_s))
        if ok:
            pl, ql, el = p.tolist(), q.tolist(), e.tolist()
            # abs(x) < bound is False for NaN too
            ok = (all(abs(x) < 1e3 for x in pl) and all(abs(x) < 1e3 for x in ql + el)
                  and sum(x * x for x in ql) > 1e-12 and sum(x * x for x in el) > 1e-12)
        if not ok:
            self.counters["bad_robot"] += 1
            return
        self._robot = state
        self._ee_R = None  # built at the next step that needs it

    def estop(self, reason: str = "api", t_s: float = float("nan")) -> None:
        """Latch the emergency stop (:meth:`SafetyEnvelope.estop`)."""
        self.safety.estop(reason, t_s)

    def reset_estop(self, t_s: float = float("nan")) -> None:
        self.safety.reset_estop(t_s)

    def _reset_gaze(self) -> None:
        cfg = self.config
        self.gaze = GazePipeline(self.goals, self.camera, self.keypoint_names, self.gaze_model, detector=cfg.detector,
                                 calibration_s=cfg.calibration_s, labeler_params={**DEFAULT_LABELER_PARAMS, **cfg.labeler_params},
                                 executor=self._executor)
        self._fused.reset()

    # ------------------------------------------------------------------ clocks
    def tracker_time(self, t_s: float) -> float:
        """The tracker clock at loop time ``t_s`` (NaN while the offset is unknown)."""
        off = self._clock_offset_s
        return float(t_s) + off if off is not None else math.nan

    @property
    def fit_pending(self) -> bool:
        """A background fit is running (detector calibration or labeler refit)."""
        return self.gaze is not None and self.gaze.fit_pending

    def close(self) -> None:
        """Stop the background fit worker (if any)."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)
            self._executor = None

    def safety_counters(self) -> dict[str, int]:
        """How often each safety reason fired, the steps, and the loop's bad-input counts."""
        return {**self.safety.counters.as_dict(), **{k: v for k, v in self.counters.items() if k != "steps"}}

    # ------------------------------------------------------------------ the step
    def beliefs(self, t_s: float, position_m, rotation_xyzw, u: np.ndarray) -> tuple[dict[str, np.ndarray], list[dict]]:
        """The three beliefs at ``t_s`` after the user's twist ``u``, and the fixations closed now."""
        new: list[dict] = []
        if self.gaze is not None:
            tt = self.tracker_time(t_s)
            if tt == tt:
                new = self.gaze.advance(tt - self.config.gaze_latency_s)
            if self._gaze_on:
                for f in new:
                    self._fused.push_gaze(f["end_s"], f["belief"])
        if self._gaze_on:
            p_gaze = self.gaze.stream.belief(self.tracker_time(t_s)) if self._clock_offset_s is not None else self.prior.copy()
        else:
            p_gaze = self.prior.copy()
        if self._joy is not None:
            p_joy = np.asarray(self._joy.update(t_s, position_m, rotation_xyzw, u), dtype=float).copy()
        else:
            p_joy = self.prior.copy()
        # the fusion's staleness runs on the gaze evidence's (tracker) clock
        p_fused = self._fused.update(self.tracker_time(t_s) if self._clock_offset_s is not None else t_s, p_joy) \
            if self._gaze_on else p_joy.copy()
        return {"joystick": p_joy, "gaze": p_gaze, "fused": p_fused}, new

    def step(self, t_s: float) -> StepOutput:
        """One control step at loop time ``t_s`` (s): beliefs, concern, assistance, safety."""
        cfg = self.config
        t = float(t_s)
        self.counters["steps"] += 1
        rs = self._robot
        if rs is not None:
            pos, quat = rs.position_m, rs.rotation_xyzw
        else:
            pos, quat = np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0])
        inp = self._joy_input
        axes = inp.axes if inp is not None else np.zeros(2)
        mode = int(inp.mode) if inp is not None else 0
        at_rest = not (axes[0] or axes[1])
        if at_rest:
            u = np.zeros(6)
        else:
            if mode != 0 and self._ee_R is None and rs is not None:
                # built only when a mode turns in the hand's frame (a scipy Rotation costs ~10 µs)
                self._ee_R = Rotation.from_quat(rs.ee_rotation_xyzw)
            u = user_twist(axes, mode, self._ee_R if mode != 0 else _IDENTITY)
        if not math.isfinite(t):
            out = self._finish(t, {k: self.prior.copy() for k in BELIEF_NAMES}, [], u, np.zeros(6), 0.0, {}, {}, pos)
            return out
        beliefs, new = self.beliefs(t, pos, quat, u)
        if cfg.keep_log:
            self.log.times_s.append(t)
            for k in BELIEF_NAMES:
                self.log.beliefs[k].append(beliefs[k])
            self.log.fixations += [{k: v for k, v in f.items() if k != "belief"} for f in new]
        # ---- assistance on the belief acted on, scaled by its confidence
        b = beliefs[cfg.belief]
        scale = 0.0
        if self.assistance is None or (at_rest and not cfg.assist_at_rest):
            a = u.copy()
        else:
            if cfg.confidence == "agreement":
                a, scale = self._agreement_action(pos, quat, u, b)
            else:
                scale = confidence(b, self.prior, cfg.confidence)
                if cfg.confidence_full < 1.0:
                    scale = min(scale / cfg.confidence_full, 1.0)
                if scale > 0.0:
                    full = np.asarray(self.assistance.action(pos, quat, u, b), dtype=float).reshape(6)
                    a = full if scale == 1.0 else u + scale * (full - u)
                else:
                    a = u.copy()
        if cfg.yield_to_user and scale > 0.0 and not at_rest:
            a = yield_to_user(a, u)
        # ---- concern, beta and the obstacle term per obstacle (never yields: it keeps the arm off the obstacle)
        concern, betas = {}, {}
        if self._obs:
            a = self._obstacles(t, pos, new, at_rest, a, concern, betas)
        return self._finish(t, beliefs, new, u, a, scale, concern, betas, pos)

    def _agreement_action(self, pos, quat, u: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
        """Assistance weighted per part by the goals' agreement under the belief
        (:func:`~gazeassist.assist.shared_autonomy.action_agreement`): translation by κ_t,
        rotation by κ_r (each over ``confidence_full``, at most 1). Returns the twist and the
        larger weight (what the status reports: how much assistance acts at all)."""
        full, kt, kr = self.assistance.action_and_agreement(pos, quat, u, b)
        cf = self.config.confidence_full
        wt, wr = min(kt / cf, 1.0), min(kr / cf, 1.0)
        a = np.asarray(full, dtype=float).reshape(6).copy()
        if wt < 1.0:
            a[:3] = u[:3] + wt * (a[:3] - u[:3])
        if wr < 1.0:
            a[3:] = u[3:] + wr * (a[3:] - u[3:])
        return a, max(wt, wr)

    def _obstacles(self, t: float, pos, new: list[dict], at_rest: bool, a: np.ndarray, concern: dict, betas: dict) -> np.ndarray:
        from gazeassist.assist.obstacle import obstacle_twist
        from gazeassist.base.obstacles import ArmSamples

        oc = self.config.obstacle
        arm = self.arm.arm_samples() if self.arm is not None else None
        px, py, pz = float(pos[0]), float(pos[1]), float(pos[2])
        # the fixation in progress (window scores only: the learned one was fitted on closed fixations)
        use_open = oc.open_fixation and oc.concern in ("gaze", "gaze+distance") and self.gaze is not None
        open_fx = self.gaze.open_fixation() if use_open else None
        for o in self._obs:
            box, stream = o["box"], o["stream"]
            for f in new:
                stream.push_fixation(f["start_s"], f["end_s"], f["label"], f["p"].get(box.name))
            if use_open:
                if open_fx is None:
                    stream.set_open()
                else:
                    stream.set_open(open_fx["start_s"], open_fx["end_s"], open_fx["label"], open_fx["p"].get(box.name))
            tip_d = _box_distance(px, py, pz, o["c"], o["h"])
            if oc.concern == "fixed":
                r, beta = math.nan, o["beta"].beta
            else:
                r = float(stream.score(self.tracker_time(t) if oc.gaze_based and self._clock_offset_s is not None else t, tip_d))
                beta = o["beta"].update(r)
            concern[box.name], betas[box.name] = r, beta
            clearance, k = o["cost"].clearance(arm) if arm is not None else (tip_d, 0)
            o["clearance_m"], o["tip_distance_m"] = clearance, tip_d
            if clearance < o["cost"].margin_at(beta) and (not at_rest or self.config.obstacle_at_rest):
                sample = self.arm.arm_sample_with_jacobian(k) if self.arm is not None else ArmSamples.tip_only(pos)
                a = a + obstacle_twist(o["cost"], sample, beta, gain_m_s=oc.gain_m_s)
        return a

    def obstacle_state(self) -> dict[str, dict[str, float]]:
        """Per obstacle, the last step's clearance and tool distance, m."""
        return {o["box"].name: {"clearance_m": o.get("clearance_m", math.inf), "tip_distance_m": o.get("tip_distance_m", math.inf)}
                for o in self._obs}

    def _finish(self, t, beliefs, new, u, a, scale, concern, betas, pos) -> StepOutput:
        lim = self.limits
        rs = self._robot
        joystick_ok = self._joy_alive and math.isfinite(t) and (t - self._joy_seen_s) <= lim.joystick_timeout_s
        robot_ok = rs is not None and math.isfinite(t) and (t - float(rs.t_s)) <= lim.robot_timeout_s
        twist, status = self.safety.apply(a, t, position_m=pos if rs is not None else None, joystick_ok=joystick_ok,
                                          robot_ok=robot_ok, assistance_scale=scale)
        return StepOutput(t, self.goal_names, beliefs, u, np.asarray(a, dtype=float), twist, status, concern, betas,
                          tuple({k: v for k, v in f.items() if k != "belief"} for f in new))
