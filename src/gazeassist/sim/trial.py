"""One simulated trial: world + user + gaze + eye tracker -> canonical streams and files.

Rates follow the seed's setup: control at 100 Hz (the world steps, the user acts, the
joystick and robot are logged), world-camera keypoints at 30 Hz, gaze at 120 Hz.

A control *policy* maps the user's joystick input (and the state) to the twist the arm
executes. Teleoperation (:class:`TeleopPolicy`) is the modal mapping itself; shared
autonomy plugs in as another policy with the same two methods, and it sees the
in-process streams (:class:`TrialStreams`: gaze and keypoints so far) for a closed loop.

Outputs (:class:`TrialResult`), in memory and, with :meth:`TrialResult.save`, as files:
``gaze.csv``, ``keypoints.csv``, ``camera.json``, ``joystick.csv``, ``robot.csv``,
``ground_truth.csv`` (per gaze sample: what it really looked at and the true event),
``fixations_truth.csv`` (the planned dwells), ``goals.json`` (the candidate goals, see
:mod:`gazeassist.io.goals`) and ``trial.json`` (scenario, user, seed, goal, outcome).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Protocol

from scipy.spatial.transform import Rotation

import numpy as np
import pandas as pd

from gazeassist.base.jsonable import json_default
from gazeassist.assist.modal import twist_from_input
from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.types import GazeSamples, JoystickLog, KeypointTracks, RobotLog
from gazeassist.events.head import HEAD_COLUMNS
from gazeassist.io.camera_files import load_camera, save_camera
from gazeassist.io.goals import read_goals, write_goals
from gazeassist.io.canonical import (
    read_gaze,
    read_joystick,
    read_keypoints,
    read_robot,
    read_table,
    write_gaze,
    write_joystick,
    write_keypoints,
    write_robot,
    write_table,
)
from gazeassist.io.canonical_names import FILE_NAMES
from gazeassist.sim.eyetracker import EyeTracker, TrackerParams
from gazeassist.sim.gaze_generators import make_gaze_model
from gazeassist.sim.gaze_model import GazeContext, GazeScene, ObjectExtent
from gazeassist.sim.scenario import Scenario, load_scenario
from gazeassist.sim.user import SimulatedUser, UserInput, UserParams
from gazeassist.sim.world import EatingWorld, keypoint_parts

_IDENTITY = Rotation.identity()

#: Canonical file names of a trial folder.
TRIAL_FILES = {k: FILE_NAMES[k] for k in ("gaze", "keypoints", "camera", "joystick", "robot", "ground_truth", "fixations_truth", "trial", "goals")}


class ControlState:
    """The arm's state at a control step, handed to the policy.

    Attributes
    ----------
    t_s: time, seconds.
    q_rad: (6,) joint angles, radians.
    tool_pos_m: (3,) fork-tip position, base frame, metres.
    ee_rotation: end-effector (DH frame 6) orientation, base frame: the frame the modal
        joystick's rotations turn in (the world's, built once per arm configuration).
    tool_rotation: tool orientation (z axis = fork direction), base frame; the fork is
        rigid on the hand, so it is ``ee_rotation * ee_to_tool``.
    """

    def __init__(self, t_s: float, q_rad: np.ndarray, tool_pos_m: np.ndarray, world, ee_to_tool: Rotation) -> None:
        self.t_s = t_s
        self.q_rad = q_rad
        self.tool_pos_m = tool_pos_m
        self._world = world
        self._ee_to_tool = ee_to_tool

    @property
    def ee_rotation(self) -> Rotation:
        return self._world.ee_rotation()

    @property
    def tool_rotation(self) -> Rotation:
        return self.ee_rotation * self._ee_to_tool


class ControlPolicy(Protocol):
    """Maps user input and state to the executed twist (teleoperation, shared autonomy...)."""

    name: str

    def reset(self, world: EatingWorld, *, goal_names: list[str], rng: np.random.Generator) -> None:
        """Start of a trial: the world in its start state, the candidate goals."""

    def twist(self, user_input: UserInput, state: ControlState, world: EatingWorld, streams: "TrialStreams") -> np.ndarray:
        """(6,) base-frame fork-tip twist [vx, vy, vz, wx, wy, wz] (m/s, rad/s) to execute now."""


class TeleopPolicy:
    """Plain modal teleoperation: the twist is the joystick mapping D(u)."""

    name = "teleoperation"

    def reset(self, world, *, goal_names, rng) -> None:  # noqa: D102 - nothing to reset
        pass

    def twist(self, user_input: UserInput, state: ControlState, world, streams) -> np.ndarray:  # noqa: D102
        if not np.any(user_input.axes):
            return np.zeros(6)  # stick at rest: no motion, whatever the mode
        # mode 0 translates in the base frame and does not use the hand's rotation, which
        # is the costliest quantity of a step; modes 1 and 2 rotate in the hand's frame
        R = _IDENTITY if user_input.mode == 0 else state.ee_rotation
        return twist_from_input(user_input.axes, user_input.mode, R)


@dataclass(frozen=True)
class TrialConfig:
    """What one trial is.

    Attributes
    ----------
    user: the simulated participant.
    tracker: the eye-tracker error model for the session; ``None`` = the scenario's
        typical tracker (its ``[tracker]`` section).
    seed: seeds the world (morsels, head sway), the user, gaze, tracker and keypoint noise.
    scenario: a :class:`Scenario`, a shipped scenario name or a TOML path.
    goal: the morsel wanted at the start; ``None`` draws one from the seed.
    control_hz, keypoint_hz, gaze_hz: rates, Hz.
    keypoint_noise_px: s.d. of keypoint detection noise, pixels.
    keypoint_dropout: probability that a visible keypoint is not detected in a frame.
        Visibility is the world's (:meth:`EatingWorld.keypoints_image`): inside the image
        and not hidden behind another part of the arm; hidden keypoints have no row.
    spear_s: length of the autonomous spearing motion after "done", seconds.
    gaze_chunk_steps: gaze is generated and measured every this many control steps
        (the closed loop sees it with at most this latency; 8 steps = 80 ms, about a
        real Pupil pipeline's).
    trial_id: name used in logs.
    """

    user: UserParams = field(default_factory=UserParams)
    tracker: TrackerParams | None = None
    seed: int = 0
    scenario: Scenario | str | Path = "default"
    goal: str | None = None
    control_hz: float = 100.0
    keypoint_hz: float = 30.0
    gaze_hz: float = 120.0
    keypoint_noise_px: float = 1.5
    keypoint_dropout: float = 0.02
    spear_s: float = 1.2
    gaze_chunk_steps: int = 8
    trial_id: str = "trial_0"


class TrialStreams:
    """The streams of a running trial, growing as it runs (for closed-loop policies).

    Attributes hold lists of per-step arrays; :meth:`gaze` and :meth:`keypoints` give the
    canonical containers of everything so far.
    """

    def __init__(self) -> None:
        self.gaze_t: list[np.ndarray] = []
        self.gaze_x: list[np.ndarray] = []
        self.gaze_y: list[np.ndarray] = []
        self.gaze_conf: list[np.ndarray] = []
        # extra gaze columns per chunk (the head orientation ``head_qx .. head_qw`` when
        # the scenario turns the head); empty otherwise
        self.gaze_extra: dict[str, list[np.ndarray]] = {}
        self.kp_t: list[float] = []
        self.kp_name: list[str] = []
        self.kp_x: list[float] = []
        self.kp_y: list[float] = []

    def gaze(self) -> GazeSamples:
        """All gaze samples so far."""
        cat = (lambda xs: np.concatenate(xs) if xs else np.zeros(0))
        extra = {k: cat(v) for k, v in self.gaze_extra.items()}
        return GazeSamples(cat(self.gaze_t), cat(self.gaze_x), cat(self.gaze_y), cat(self.gaze_conf), extra)

    def keypoints(self) -> KeypointTracks:
        """All keypoint detections so far."""
        return KeypointTracks(np.array(self.kp_t, dtype=float), np.array(self.kp_name, dtype=object),
                              np.array(self.kp_x, dtype=float), np.array(self.kp_y, dtype=float))


@dataclass
class TrialResult:
    """Everything one trial produced.

    Attributes
    ----------
    gaze: measured gaze (120 Hz, world-camera pixels).
    keypoints: detected keypoints (30 Hz, visible rows only).
    camera: the world camera.
    joystick: joystick log (100 Hz); extras ``done``, ``mode_button``, ``phase``.
    robot: robot log (100 Hz); extras ``collision``, ``stuck``, ``manipulability``.
    ground_truth: per gaze sample ``timestamp_s, target, event, true_x_px, true_y_px,
        fixation_id``; the tracker's systematic error ``offset_az_deg, offset_el_deg``
        (all parts together), its parallax part ``parallax_az_deg, parallax_el_deg``, the
        image-plane shift in force ``shift_x_px, shift_y_px`` (shift + drift), the
        looked-at point's distance from the world camera ``depth_m`` and ``low_confidence``;
        with head turns (scenario ``[head] turn_rate_hz > 0``) also ``head_turning`` (1 while
        the head turns: a fixation then is VOR), and the gaze has the head orientation
        columns ``head_qx .. head_qw`` (camera -> base, x y z w; :mod:`gazeassist.events.head`).
    fixations_truth: planned dwells ``fixation_id, target, start_s, end_s, reason, phase, mode``.
    info: trial summary (what ``trial.json`` holds).
    goals: the candidate goals (the morsels' spearing poses), written as ``goals.json``.
        ``None`` only for results built by hand without goals (then no file is written).
    """

    gaze: GazeSamples
    keypoints: KeypointTracks
    camera: CameraModel
    joystick: JoystickLog
    robot: RobotLog
    ground_truth: pd.DataFrame
    fixations_truth: pd.DataFrame
    info: dict
    goals: GoalSet | None = None

    def save(self, folder: str | Path) -> Path:
        """Write the canonical files into ``folder`` (created); returns the folder."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        write_gaze(self.gaze, folder / TRIAL_FILES["gaze"])
        write_keypoints(self.keypoints, folder / TRIAL_FILES["keypoints"])
        save_camera(self.camera, folder / TRIAL_FILES["camera"])
        write_joystick(self.joystick, folder / TRIAL_FILES["joystick"])
        write_robot(self.robot, folder / TRIAL_FILES["robot"])
        write_table(self.ground_truth, folder / TRIAL_FILES["ground_truth"])
        write_table(self.fixations_truth, folder / TRIAL_FILES["fixations_truth"])
        if self.goals is not None:
            write_goals(self.goals, folder / TRIAL_FILES["goals"])
        (folder / TRIAL_FILES["trial"]).write_text(json.dumps(self.info, indent=2, default=json_default))
        return folder


def load_trial(folder: str | Path) -> TrialResult:
    """Read a trial folder written by :meth:`TrialResult.save` back with the io readers.

    Goals come from ``goals.json``. Folders written before goals.json existed still load:
    their goals are rebuilt from ``trial.json`` (``morsels_m``, the goal positions, and the
    scenario's goal orientation, one pose per morsel, as :meth:`EatingWorld.goal_set`
    makes them) with a :class:`DataWarning` saying so; when that is impossible (no
    ``morsels_m``, or a scenario that no longer loads) a :class:`GazeassistError` names
    the missing file.
    """
    folder = Path(folder)
    info_path = folder / TRIAL_FILES["trial"]
    if not info_path.exists():
        raise GazeassistError("not a trial folder (no trial.json)", file=info_path)

    with warnings.catch_warnings():
        # lost samples are part of a simulated recording; trial.json counts them
        warnings.simplefilter("ignore", DataWarning)
        gaze = read_gaze(folder / TRIAL_FILES["gaze"])
    info = json.loads(info_path.read_text())
    goals_path = folder / TRIAL_FILES["goals"]
    goals = read_goals(goals_path) if goals_path.exists() else _goals_from_info(info, goals_path)
    return TrialResult(
        gaze=gaze,
        keypoints=read_keypoints(folder / TRIAL_FILES["keypoints"]),
        camera=load_camera(folder / TRIAL_FILES["camera"]),
        joystick=read_joystick(folder / TRIAL_FILES["joystick"]),
        robot=read_robot(folder / TRIAL_FILES["robot"]),
        ground_truth=read_table(folder / TRIAL_FILES["ground_truth"], ("timestamp_s", "target", "event")),
        fixations_truth=read_table(folder / TRIAL_FILES["fixations_truth"], ("fixation_id", "target", "start_s", "end_s")),
        info=info,
        goals=goals,
    )


def _goals_from_info(info: dict, goals_path: Path) -> GoalSet:
    """Goals of an old trial folder (no goals.json) from its trial.json; see :func:`load_trial`."""
    import warnings

    morsels = info.get("morsels_m")
    if not isinstance(morsels, dict) or not morsels:
        raise GazeassistError("no goals.json, and trial.json has no 'morsels_m' to rebuild the goals from", file=goals_path)
    try:
        rotation = load_scenario(info.get("scenario", "default")).goal_rotation()
    except GazeassistError as exc:
        raise GazeassistError(
            f"no goals.json, and the goal orientation cannot be rebuilt: scenario '{info.get('scenario')}' does not load ({exc})",
            file=goals_path,
        ) from None
    warnings.warn(
        f"{goals_path}: no goals.json (a folder from an older gazeassist); goals rebuilt from trial.json "
        f"({len(morsels)} morsels, scenario '{info.get('scenario')}' goal orientation)",
        DataWarning,
        stacklevel=3,
    )
    q = rotation.as_quat()
    return GoalSet([Goal(name, np.asarray(p, dtype=float), q, keypoint=name) for name, p in morsels.items()], source=goals_path)


#: How far along the fork, from its tip toward the hand, gaze on the fork lands, m: its
#: working end (tines and the last few centimetres of shaft), where the morsel will be.
FORK_LOOKED_AT_M = 0.05


def gaze_scene(world: EatingWorld) -> GazeScene:
    """Object sizes and surfaces for the gaze model, from the world's geometry.

    Each keypoint's extent is the radius of its own part (:data:`KEYPOINT_PARTS`: the
    link capsules at a joint, the hand, the morsel sphere, the obstacle box's mean
    half-size); the fork tip extends :data:`FORK_LOOKED_AT_M` toward the hand with the
    fork's radius.
    """
    import mujoco

    m = world.model
    sc = world.scenario

    def radius(geom: str) -> float:
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
        if g < 0:
            return 0.0
        size = m.geom_size[g]
        if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX):
            return float(np.mean(size))
        return float(size[0])

    extents = {}
    for name in world.keypoint_names:
        if name == "fork_tip":
            extents[name] = ObjectExtent(radius("fork"), FORK_LOOKED_AT_M, "end_effector")
        else:
            parts = keypoint_parts(name)
            extents[name] = ObjectExtent(max(radius(g) for g in parts) if parts else 0.0)
    plate_top = np.asarray(sc.plate_center_m, dtype=float) + np.array([0.0, 0.0, sc.plate_height_m])
    return GazeScene(extents, plate_top, float(sc.plate_radius_m), 0.0)


def _scenario(s: Scenario | str | Path) -> Scenario:
    return s if isinstance(s, Scenario) else load_scenario(s)


def run_trial(
    config: TrialConfig,
    *,
    policy: ControlPolicy | None = None,
    on_step: Callable[[float, TrialStreams], None] | None = None,
    input_override: Callable[[float, UserInput], UserInput] | None = None,
) -> TrialResult:
    """Simulate one trial.

    Parameters
    ----------
    config: the trial.
    policy: maps user input to the executed twist; teleoperation by default.
    on_step: called after every control step with (time_s, streams), for live consumers.
    input_override: called at every control step before "done" with (time_s, the
        simulated user's input); the :class:`UserInput` it returns is what the policy, the
        joystick log and the end of the trial use (a person driving the simulated arm:
        ``simulate --realtime``). Its ``done`` ends the trial (the simulated user's own
        "done" then counts only if it is passed through); the simulated user still acts
        every step, so its gaze goes on. ``None`` (default): the simulated user drives.

    Returns
    -------
    TrialResult
    """
    policy = policy or TeleopPolicy()
    scenario = _scenario(config.scenario)
    ss = np.random.SeedSequence(int(config.seed))
    rng_user, rng_gaze, rng_tracker, rng_kp, rng_goal, rng_policy = (np.random.default_rng(s) for s in ss.spawn(6))
    world = EatingWorld(scenario, seed=int(config.seed))
    morsels = list(world.morsel_names)
    goal = config.goal if config.goal is not None else morsels[int(rng_goal.integers(len(morsels)))]
    if goal not in morsels:
        raise GazeassistError(f"goal '{goal}' is not a morsel of scenario '{scenario.name}' ({', '.join(morsels)})", column="goal")
    user = SimulatedUser(config.user, rng_user, goal, morsels)
    gaze_model = make_gaze_model(config.user, rng_gaze, rate_hz=config.gaze_hz, scene=gaze_scene(world))
    camera = world.camera
    tracker_params = config.tracker if config.tracker is not None else scenario.tracker
    tracker = EyeTracker(camera, tracker_params, rng_tracker)
    policy.reset(world, goal_names=morsels, rng=rng_policy)
    streams = TrialStreams()

    dt = 1.0 / config.control_hz
    kp_dt = 1.0 / config.keypoint_hz
    next_kp_t = 0.0
    n_kp_dropped = 0

    def obstacle_context() -> dict:
        # what the user knows of the obstacle (its kind) and sees (the arm's clearance to it)
        if world.obstacle_kind is None:
            return {}
        if len(world.obstacle_names) == 1:
            return {"obstacle_precarious": world.obstacle_kind == "precarious" and not world.knocked_over,
                    "obstacle_clearance_m": world.obstacle_clearance()}
        # several boxes: the user knows which one is precarious (until it falls)
        near, kinds = world.obstacle_clearances(), world.obstacle_kinds
        return {"obstacles": tuple((n, kinds[n] == "precarious" and not world.knocked_over_by[n], near[n])
                                   for n in world.obstacle_names)}

    def context(t: float, stuck_joint: str | None) -> GazeContext:
        centre, _ = world.head_pose(t)
        return GazeContext(t, np.asarray(centre, dtype=float), world.keypoints_world(), user.phase, user.mode,
                           user.goal, stuck_joint, **obstacle_context(), resume_at_s=user.resume_at_s)

    t0 = world.time_s
    gaze_model.reset(context(t0, None), planning_s=config.user.planning_pause_s)

    # logs, appended per step
    js_t, js_ax, js_mode, js_done, js_btn, js_phase = [], [], [], [], [], []
    rb_t, rb_q, rb_pos, rb_quat, rb_coll, rb_stuck, rb_manip = [], [], [], [], [], [], []

    # the fork is rigid on the hand, so the tool frame follows from the hand's
    _, tool_rot0 = world.tool_pose()
    ee_to_tool = world.ee_rotation().inv() * tool_rot0

    def log_robot(t: float, info, pos) -> None:
        rb_t.append(t)
        rb_q.append(world.q_rad)
        rb_pos.append(pos)
        rb_quat.append(world.tool_quaternion_xyzw())
        rb_coll.append(int(bool(info.collision)) if info is not None else 0)
        rb_stuck.append(int(bool(info.stuck)) if info is not None else 0)
        rb_manip.append(float(info.manipulability) if info is not None else np.nan)

    def detect_keypoints(t: float) -> None:
        nonlocal n_kp_dropped
        # the world's visibility: in the image and not hidden by another part of the arm
        names, px, visible = world.keypoint_pixels(t)
        # one draw per keypoint and frame, visible or not, so the noise of one keypoint
        # does not depend on whether another was seen
        dropped = rng_kp.random(len(names)) < config.keypoint_dropout
        xy = px + rng_kp.normal(0.0, config.keypoint_noise_px, (len(names), 2))
        n_kp_dropped += int(np.count_nonzero(visible & dropped))
        for i in np.flatnonzero(visible & ~dropped):
            streams.kp_t.append(t)
            streams.kp_name.append(names[i])
            streams.kp_x.append(float(xy[i, 0]))
            streams.kp_y.append(float(xy[i, 1]))

    info = None
    success = False
    done_error = (np.nan, np.nan)
    spear_until = None
    collisions = 0
    stuck_steps = 0
    last_stuck_joint: str | None = None
    gt = {k: [] for k in ("timestamp_s", "target", "event", "true_x_px", "true_y_px", "fixation_id",
                          "offset_az_deg", "offset_el_deg", "parallax_az_deg", "parallax_el_deg",
                          "shift_x_px", "shift_y_px", "depth_m", "low_confidence")}
    head_turns = world.head_camera.turn_rate_hz > 0
    if head_turns:
        gt["head_turning"] = []

    def gaze_chunk(stuck_joint: str | None) -> None:
        """Gaze samples up to the current time, measured by the tracker."""
        t_now = world.time_s
        centre, R = world.head_camera.pose_matrix(t_now)
        batch = gaze_model.advance(GazeContext(t_now, centre, world.keypoints_world(), user.phase, user.mode,
                                               user.goal, stuck_joint, **obstacle_context(), resume_at_s=user.resume_at_s))
        if not len(batch.timestamp_s):
            return
        if head_turns:
            # a head turn moves up to ~190 deg/s: every sample needs its own head pose
            centres, rots = world.head_camera.poses(batch.timestamp_s)
            rays = np.einsum("ni,nij->nj", batch.point_m - centres, rots.as_matrix())  # R^T (p - c)
            quat = rots.as_quat()
            for j, col in enumerate(HEAD_COLUMNS):
                streams.gaze_extra.setdefault(col, []).append(quat[:, j])
            gt["head_turning"].append(world.head_camera.turning(batch.timestamp_s).astype(int))
        else:
            # head pose at the chunk's end for all its samples: the sway moves ~1 deg/s, so
            # 80 ms of it is below the tracker's noise
            rays = (batch.point_m - centre) @ R
        depth = np.linalg.norm(rays, axis=1)
        rays /= depth[:, None]
        out = tracker.measure(batch.timestamp_s, rays, depth)
        streams.gaze_t.append(batch.timestamp_s)
        streams.gaze_x.append(out.x_px)
        streams.gaze_y.append(out.y_px)
        streams.gaze_conf.append(out.confidence)
        gt["timestamp_s"].append(batch.timestamp_s)
        gt["target"].append(batch.target.astype(str))
        gt["event"].append(np.where(out.blink, "blink", batch.event.astype(str)))
        gt["true_x_px"].append(out.true_x_px)
        gt["true_y_px"].append(out.true_y_px)
        gt["fixation_id"].append(batch.fixation_id)
        gt["offset_az_deg"].append(out.offset_deg[:, 0])
        gt["offset_el_deg"].append(out.offset_deg[:, 1])
        gt["parallax_az_deg"].append(out.parallax_deg[:, 0])
        gt["parallax_el_deg"].append(out.parallax_deg[:, 1])
        gt["shift_x_px"].append(out.shift_px[:, 0])
        gt["shift_y_px"].append(out.shift_px[:, 1])
        gt["depth_m"].append(depth)
        gt["low_confidence"].append(out.low_confidence.astype(int))

    max_steps = int(np.ceil((config.user.patience_s + config.spear_s + 5.0) / dt))
    step = 0
    finished = False  # "done" pressed: the simulated user's, or the override's
    override_done: dict | None = None
    for step in range(max_steps):
        t = world.time_s
        while next_kp_t <= t + 1e-9:
            detect_keypoints(next_kp_t)
            next_kp_t += kp_dt
        pos = world.tool_position()
        state = ControlState(t, world.q_rad, pos, world, ee_to_tool)
        if not finished:
            inp = user.act(t, world, stuck=bool(info.stuck) if info is not None else False)
            if input_override is not None:
                inp = input_override(t, inp)
            if inp.done:
                finished = True
                if input_override is None:
                    success = (not user.gave_up) and bool(world.goal_reached(user.goal))
                    done_error = world.goal_error(user.goal)
                else:
                    # whoever drove: success is having some morsel reached when "done" came
                    reached = [m for m in morsels if world.goal_reached(m)]
                    override_done = {"t_s": float(t), "goal_reached": reached[0] if reached else None}
                    success = bool(reached)
                    done_error = world.goal_error(reached[0] if reached else user.goal)
                spear_until = t + (config.spear_s if success else 0.0)
        else:
            inp = UserInput(t, np.zeros(2), user.mode if input_override is None else js_mode[-1], True)
        if finished:
            if t >= spear_until:
                break
            # the autonomous spear: down onto the morsel, then back up
            vz = -0.04 if spear_until - t > config.spear_s / 2 else 0.04
            twist = np.array([0.0, 0.0, vz, 0.0, 0.0, 0.0])
        else:
            twist = np.asarray(policy.twist(inp, state, world, streams), dtype=float)
        js_t.append(t)
        js_ax.append(np.asarray(inp.axes, dtype=float))
        js_mode.append(inp.mode)
        js_done.append(int(inp.done))
        js_btn.append(int(inp.mode_button))
        js_phase.append(user.phase)
        log_robot(t, info, pos)
        info = world.step(twist, dt)
        collisions += int(bool(info.collision))
        stuck_steps += int(bool(info.stuck))
        if info.stuck:
            last_stuck_joint = info.stuck_joint
        if (step + 1) % config.gaze_chunk_steps == 0:
            gaze_chunk(last_stuck_joint)
            last_stuck_joint = None
        if on_step is not None:
            on_step(world.time_s, streams)
    gaze_chunk(last_stuck_joint)
    t_end = world.time_s
    log_robot(t_end, info, world.tool_position())
    js_t.append(t_end)
    js_ax.append(np.zeros(2))
    js_mode.append(user.mode if input_override is None else (js_mode[-1] if js_mode else user.mode))
    js_done.append(int(user.done if input_override is None else finished))
    js_btn.append(0)
    js_phase.append(user.phase)
    gaze_model.finish(t_end)

    gaze = streams.gaze()
    keypoints = streams.keypoints()
    js_ax_a = np.array(js_ax)
    joystick = JoystickLog(np.array(js_t), js_ax_a[:, 0], js_ax_a[:, 1], np.array(js_mode),
                           {"done": np.array(js_done), "mode_button": np.array(js_btn),
                            "phase": np.array(js_phase, dtype=object)})
    robot = RobotLog(np.array(rb_t), np.array(rb_q), np.array(rb_pos), np.array(rb_quat),
                     {"collision": np.array(rb_coll), "stuck": np.array(rb_stuck),
                      "manipulability": np.array(rb_manip)})
    ground_truth = pd.DataFrame({k: (np.concatenate(v) if v else np.zeros(0)) for k, v in gt.items()})
    fixations_truth = pd.DataFrame([asdict(f) for f in gaze_model.fixations])
    pos_err, ang_err = done_error
    info_d = {
        "trial_id": config.trial_id,
        "scenario": scenario.name,
        "seed": int(config.seed),
        "policy": policy.name,
        "user": config.user.to_dict(),
        "tracker": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(tracker_params).items()},
        "goal": goal,
        "final_goal": user.goal,
        "goal_changes": [{"t_s": t, "goal": g} for t, g in user.goal_changes],
        "morsels_m": {n: np.asarray(world.goal_pose(n)[0]).tolist() for n in morsels},
        # the scene's keypoint vocabulary (the labeler's candidates), also those never
        # visible in this trial: keypoints.csv alone cannot tell it, and an offline
        # labeler choosing among fewer keypoints than the live one gives other labels
        "keypoint_names": list(world.keypoint_names),
        "success": bool(success),
        "gave_up": bool(user.gave_up),
        "completion_time_s": float(user.done_time_s - t0) if user.done_time_s is not None else None,
        "first_move_s": user.first_move_s,
        "duration_s": float(t_end - t0),
        "n_mode_switches": int(user.n_mode_switches),
        "planning_glance": bool(gaze_model.planning_glance),
        "gaze_generator": gaze_model.name,
        "done_pos_error_m": float(pos_err),
        "done_ang_error_rad": float(ang_err),
        "collision_steps": int(collisions),
        "obstacle_kind": world.obstacle_kind,
        "knocked_over": bool(world.knocked_over),
        "knockover_time_s": world.knockover_time_s,
        "min_obstacle_clearance_m": (float(world.min_obstacle_clearance_m)
                                     if np.isfinite(world.min_obstacle_clearance_m) else None),
        "stuck_steps": int(stuck_steps),
        "n_gaze_samples": int(len(gaze)),
        "n_gaze_lost": int(gaze.lost.sum()),
        "n_keypoint_rows": int(len(keypoints)),
        "n_keypoints_dropped": int(n_kp_dropped),
        "rates_hz": {"control": config.control_hz, "keypoints": config.keypoint_hz, "gaze": config.gaze_hz},
    }
    if len(world.obstacle_names) > 1:
        # a scene with several boxes: per box kind, knocked over, its time, smallest clearance
        info_d["obstacles"] = [{"name": n, "kind": world.obstacle_kinds[n], "knocked_over": bool(world.knocked_over_by[n]),
                                "knockover_time_s": world.knockover_times_s[n],
                                "min_clearance_m": (float(world.min_obstacle_clearances_m[n])
                                                    if np.isfinite(world.min_obstacle_clearances_m[n]) else None)}
                               for n in world.obstacle_names]
    if input_override is not None:
        # the simulated user's own completion does not describe an overridden trial
        info_d["input_override"] = True
        info_d["override_done"] = override_done
        info_d["completion_time_s"] = override_done["t_s"] - float(t0) if override_done is not None else None
        info_d["success"] = bool(success)
    return TrialResult(gaze, keypoints, camera, joystick, robot, ground_truth, fixations_truth, info_d, goals=world.goal_set())
