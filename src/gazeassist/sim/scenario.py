"""Scenarios of the simulated eating task: TOML files shipped in ``gazeassist/sim/scenarios``.

A scenario fixes the scene (table, plate, nominal morsel positions, optional obstacle), the
arm's start pose, the user's head and world camera, and the ranges things are randomised
over. It holds no random state: :class:`~gazeassist.sim.world.EatingWorld` draws the
per-trial morsel positions and head sway from its seed.

Every key has a default (the values of ``default.toml``), so a scenario file only states
what differs. Unknown keys, values of the wrong shape, morsels off the plate or out of the
arm's reach and an obstacle inside the table raise :class:`GazeassistError` naming the file
and the key (``column`` = ``"section.key"``).

Geometry is in the robot base frame, metres: z up, the table top at z = 0 (the arm's base
stands on it; the table top is 0.75 m above the floor).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.sim import mico
from gazeassist.sim.eyetracker import TrackerParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

#: Folder of the scenario files shipped with the package.
SCENARIO_DIR = Path(__file__).with_name("scenarios")
#: Obstacle kinds: ``safe``, or ``precarious`` (knocked over within a hidden margin).
OBSTACLE_KINDS = ("safe", "precarious")
#: Knock-over clearance given to a safe scenario's obstacle made precarious, m.
DEFAULT_HIDDEN_MARGIN_M = 0.05
#: Room a goal needs around the fork tip, m (tines and morsel).
_GOAL_CLEARANCE_M = 0.005
#: Height of the table top above the floor, m (the seed's setup).
TABLE_HEIGHT_M = 0.75

#: Keys of one ``[[obstacles]]`` table (a scene with several boxes) and their defaults.
_BOX_DEFAULTS: dict[str, Any] = {"center_m": None, "size_m": [0.06, 0.06, 0.12], "kind": "safe", "hidden_margin_m": 0.0}

# Defaults, section -> key -> value. A file may override any of them and nothing else.
_DEFAULTS: dict[str, dict[str, Any]] = {
    "scenario": {"name": "default", "description": ""},
    "table": {"size_m": [1.2, 1.3, 0.04], "center_xy_m": [0.0, -0.35]},
    "plate": {"center_xy_m": [0.0, -0.45], "radius_m": 0.12, "height_m": 0.02},
    "morsels": {
        "nominal_xy_m": [[-0.05, -0.42], [0.05, -0.40], [0.0, -0.52]],
        "radius_m": 0.015,
        "randomize": True,
        "placement_radius_m": 0.08,
        "min_separation_m": 0.045,
        "goal_height_m": 0.04,
        "goal_yaw_deg": 135.0,
        # per-morsel heading offsets of the goal, deg (empty: every goal has goal_yaw_deg);
        # with offsets the goals differ in orientation as well as position
        "goal_yaw_offsets_deg": [],
    },
    "obstacle": {"enabled": False, "center_m": [0.0, -0.25, 0.06], "size_m": [0.06, 0.06, 0.12],
                 "kind": "safe", "hidden_margin_m": 0.0},
    "robot": {"start_q_deg": [351.1, 230.0, 83.3, 230.5, 102.7, 290.6]},
    "head": {
        "position_m": [0.2, -1.0, 0.45],
        "look_at_m": [-0.05, -0.35, 0.17],
        "sway_m": 0.01,
        "sway_deg": 1.5,
        "sway_timescale_s": 2.0,
        # head turns away from the plate and back per second (VOR while the eyes hold a
        # target; sim/scene_camera.py); 0 = none, so the shipped scenarios are unchanged
        "turn_rate_hz": 0.0,
    },
    "camera": {
        "width_px": 1280,
        "height_px": 720,
        "fx_px": 830.0,
        "fy_px": 830.0,
        "cx_px": 640.0,
        "cy_px": 360.0,
        "dist": [-0.12, 0.03, 0.0, 0.0, 0.0],
    },
    # The eye tracker's typical errors (one knob per error; sessions are drawn around
    # them by sample_tracker, and a zero turns that error off): see sim/eyetracker.py.
    "tracker": {
        "rotation_offset_deg": 0.4,
        "shift_px": 6.0,
        "eye_offset_m": [0.008, 0.024, 0.0],
        "calibration_depth_m": 1.0,
        "drift_deg_per_min": 1.0,
        "max_drift_deg": 3.0,
        "noise_deg": 0.7,
    },
}


def obstacle_name(index: int) -> str:
    """Keypoint and geom name of a scene's ``index``-th obstacle (0-based): ``obstacle``, ``obstacle_2``, ..."""
    return "obstacle" if index == 0 else f"obstacle_{index + 1}"


@dataclass(frozen=True, eq=False)
class ObstacleBox:
    """One obstacle of a scene (base frame, metres).

    Attributes
    ----------
    name: keypoint and geom name (:func:`obstacle_name`: ``obstacle``, ``obstacle_2``, ...).
    center_m, size_m: (3,) box centre and full size.
    kind: ``safe`` or ``precarious`` (known to the simulated user, not to assistance).
    hidden_margin_m: a precarious box's knock-over clearance, m (0 for safe).
    """

    name: str
    center_m: np.ndarray
    size_m: np.ndarray
    kind: str
    hidden_margin_m: float = 0.0

    def __post_init__(self) -> None:
        for key in ("center_m", "size_m"):
            a = np.array(getattr(self, key), dtype=np.float64)
            a.flags.writeable = False
            object.__setattr__(self, key, a)
        object.__setattr__(self, "hidden_margin_m", float(self.hidden_margin_m))


@dataclass(frozen=True, eq=False)
class Scenario:
    """One eating-task scene (base frame, metres; angles as named).

    Attributes
    ----------
    name, description: identification.
    source: the file it was read from (``None`` when built in code).
    table_size_m: (3,) table top box: length x, depth y, thickness (top at z = 0).
    table_center_xy_m: (2,) table top centre.
    plate_center_m: (3,) plate centre on the table (z = 0).
    plate_radius_m, plate_height_m: plate cylinder.
    morsel_nominal_m: (3, 3) nominal morsel centres (resting on the plate).
    morsel_radius_m: morsel sphere radius.
    randomize_morsels: draw morsel positions per trial (uniform within
        ``placement_radius_m`` of the plate centre, at least ``min_separation_m`` apart).
    placement_radius_m, min_separation_m: randomisation ranges.
    goal_height_m: the goal puts the fork tip this far above the morsel centre.
    goal_yaw_deg: heading of the fork-down goal frame (its x axis, about world z).
    goal_yaw_offsets_deg: per-morsel offsets of that heading, deg (empty: none); morsel
        ``j``'s goal is turned by ``goal_yaw_offsets_deg[j]`` about the vertical, so the
        goals differ in orientation and the rotation the user makes carries goal information.
    obstacle_center_m, obstacle_size_m: (3,) box centre and full size, or ``None``.
    obstacle_kind: ``safe`` (touching it only stops the arm) or ``precarious`` (something
        is balanced on it: contact, or any part of the arm passing within
        ``obstacle_hidden_margin_m`` of the box, knocks it over). The robot's model of the
        obstacle is the box alone; the kind and the hidden margin are known to the
        simulated user, not to assistance.
    obstacle_hidden_margin_m: the knock-over clearance of a precarious obstacle, m (0 for safe).
    extra_obstacles: further boxes beside the first (named ``obstacle_2``, ...), each with
        its own kind and hidden margin; :attr:`obstacles` lists every box. A TOML file
        declares several boxes as ``[[obstacles]]`` tables (``center_m``, ``size_m``,
        ``kind``, ``hidden_margin_m``) instead of one ``[obstacle]``.
    start_q_deg: (6,) start ("ready") joint angles of a trial, Kinova angles, degrees.
    head_position_m: (3,) nominal world-camera centre (the user's eyes).
    head_look_at_m: (3,) point the camera looks at in the nominal pose.
    head_sway_m, head_sway_deg: standard deviation of the smooth random head translation
        (per axis) and rotation (per axis).
    head_sway_timescale_s: correlation time of the sway.
    head_turn_rate_hz: mean head turns away from the plate and back per second (``[head]
        turn_rate_hz``, 0 = none); the trial then writes the head orientation as gaze
        columns ``head_qx .. head_qw`` and the truth column ``head_turning``.
    camera_width_px, camera_height_px, camera_K, camera_dist: world-camera intrinsics.
    tracker: the eye tracker's typical errors ([tracker]: ``rotation_offset_deg``,
        ``shift_px``, ``eye_offset_m``, ``calibration_depth_m``, ``drift_deg_per_min``,
        ``max_drift_deg``, ``noise_deg``); :func:`~gazeassist.sim.eyetracker.sample_tracker`
        draws each session around them.
    """

    name: str
    description: str
    source: Path | None
    table_size_m: np.ndarray
    table_center_xy_m: np.ndarray
    plate_center_m: np.ndarray
    plate_radius_m: float
    plate_height_m: float
    morsel_nominal_m: np.ndarray
    morsel_radius_m: float
    randomize_morsels: bool
    placement_radius_m: float
    min_separation_m: float
    goal_height_m: float
    goal_yaw_deg: float
    obstacle_center_m: np.ndarray | None
    obstacle_size_m: np.ndarray | None
    obstacle_kind: str | None
    obstacle_hidden_margin_m: float
    start_q_deg: np.ndarray
    head_position_m: np.ndarray
    head_look_at_m: np.ndarray
    head_sway_m: float
    head_sway_deg: float
    head_sway_timescale_s: float
    camera_width_px: int
    camera_height_px: int
    camera_K: np.ndarray
    camera_dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    tracker: TrackerParams = field(default_factory=TrackerParams)
    head_turn_rate_hz: float = 0.0
    goal_yaw_offsets_deg: tuple[float, ...] = ()
    extra_obstacles: tuple[ObstacleBox, ...] = ()

    def __post_init__(self) -> None:
        # Frozen means frozen: the arrays are read-only views, so a world cannot change the
        # scenario another world shares.
        for name, value in vars(self).items():
            if isinstance(value, np.ndarray):
                value = value.copy()
                value.flags.writeable = False
                object.__setattr__(self, name, value)

    @property
    def has_obstacle(self) -> bool:
        return self.obstacle_center_m is not None

    @property
    def obstacles(self) -> list[ObstacleBox]:
        """Every obstacle box, the first (``obstacle``, the ``obstacle_*`` fields) first; empty without one."""
        if not self.has_obstacle:
            return []
        first = ObstacleBox("obstacle", self.obstacle_center_m, self.obstacle_size_m, str(self.obstacle_kind),
                            self.obstacle_hidden_margin_m)
        return [first, *self.extra_obstacles]

    @property
    def start_q_rad(self) -> np.ndarray:
        return np.deg2rad(self.start_q_deg)

    def goal_rotation(self, morsel_index: int | None = None) -> Rotation:
        """Orientation of a goal: fork (tool z) pointing straight down, heading ``goal_yaw_deg``
        (plus the morsel's offset when ``goal_yaw_offsets_deg`` gives one; ``None``: the shared heading)."""
        down = Rotation.from_matrix(np.diag([1.0, -1.0, -1.0]))
        yaw = self.goal_yaw_deg
        if morsel_index is not None and self.goal_yaw_offsets_deg:
            yaw += float(self.goal_yaw_offsets_deg[morsel_index])
        return Rotation.from_euler("z", yaw, degrees=True) * down

    def goal_position(self, morsel_center_m: np.ndarray) -> np.ndarray:
        """Fork-tip goal above a morsel centre, m."""
        return np.asarray(morsel_center_m, dtype=np.float64) + np.array([0.0, 0.0, self.goal_height_m])


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise GazeassistError("scenario file not found", file=p)
        return p
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if not shipped.exists():
        raise GazeassistError(
            f"unknown scenario '{name_or_path}' (shipped: {', '.join(list_scenarios())}; or give a .toml path)"
        )
    return shipped


def load_scenario(name_or_path: str | Path = "default") -> Scenario:
    """Read and check a scenario: a shipped name (``default``, ``obstacle``, ``stuck``) or a TOML path.

    Raises
    ------
    GazeassistError
        Unknown section or key, wrong value type/shape, morsels off the plate or out of
        reach, obstacle inside the table or off it; the message names file and key.
    """
    path = _resolve(name_or_path)
    try:
        with open(path, "rb") as fh:
            raw = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise GazeassistError(f"not valid TOML: {exc}", file=path) from None
    return scenario_from_dict(raw, source=path)


def scenario_from_dict(raw: dict[str, Any], *, source: Path | None = None) -> Scenario:
    """Build and check a :class:`Scenario` from parsed TOML (see :func:`load_scenario`)."""
    cfg = {sec: dict(vals) for sec, vals in _DEFAULTS.items()}
    raw = dict(raw)
    boxes_raw = raw.pop("obstacles", None)
    if boxes_raw is not None and "obstacle" in raw:
        raise GazeassistError("give either one [obstacle] or several [[obstacles]], not both", file=source, column="obstacles")
    for sec, vals in raw.items():
        if sec not in _DEFAULTS:
            raise GazeassistError(
                f"unknown section [{sec}] (known: {', '.join(_DEFAULTS)})", file=source, column=sec
            )
        if not isinstance(vals, dict):
            raise GazeassistError(f"[{sec}] must be a table of keys", file=source, column=sec)
        for key, val in vals.items():
            if key not in _DEFAULTS[sec]:
                raise GazeassistError(
                    f"unknown key '{key}' in [{sec}] (known: {', '.join(_DEFAULTS[sec])})",
                    file=source,
                    column=f"{sec}.{key}",
                )
            cfg[sec][key] = val
    # An [obstacle] section in a file switches the obstacle on unless it says otherwise.
    if "obstacle" in raw and "enabled" not in raw["obstacle"]:
        cfg["obstacle"]["enabled"] = True

    def num(sec: str, key: str, *, positive: bool = False, nonneg: bool = False) -> float:
        v = cfg[sec][key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise GazeassistError(f"must be a number, got {v!r}", file=source, column=f"{sec}.{key}")
        if positive and v <= 0:
            raise GazeassistError(f"must be positive, got {v}", file=source, column=f"{sec}.{key}")
        if nonneg and v < 0:
            raise GazeassistError(f"must not be negative, got {v}", file=source, column=f"{sec}.{key}")
        return float(v)

    def vec(sec: str, key: str, shape: tuple[int, ...]) -> np.ndarray:
        v = cfg[sec][key]
        try:
            a = np.asarray(v, dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != shape or not np.all(np.isfinite(a)):
            raise GazeassistError(
                f"must be {'x'.join(map(str, shape))} numbers, got {v!r}", file=source, column=f"{sec}.{key}"
            )
        return a

    def flag(sec: str, key: str) -> bool:
        v = cfg[sec][key]
        if not isinstance(v, bool):
            raise GazeassistError(f"must be true or false, got {v!r}", file=source, column=f"{sec}.{key}")
        return v

    def text(sec: str, key: str) -> str:
        v = cfg[sec][key]
        if not isinstance(v, str):
            raise GazeassistError(f"must be a string, got {v!r}", file=source, column=f"{sec}.{key}")
        return v

    table_size = vec("table", "size_m", (3,))
    if np.any(table_size <= 0):
        raise GazeassistError("table sizes must be positive", file=source, column="table.size_m")
    table_c = vec("table", "center_xy_m", (2,))
    plate_xy = vec("plate", "center_xy_m", (2,))
    plate_r = num("plate", "radius_m", positive=True)
    plate_h = num("plate", "height_m", positive=True)
    half = table_size[:2] / 2
    if np.any(np.abs(plate_xy - table_c) + plate_r > half + 1e-9):
        raise GazeassistError("the plate is not on the table", file=source, column="plate.center_xy_m")
    morsel_r = num("morsels", "radius_m", positive=True)
    nominal_xy = vec("morsels", "nominal_xy_m", (3, 2))
    for j, xy in enumerate(nominal_xy):
        if np.linalg.norm(xy - plate_xy) + morsel_r > plate_r + 1e-9:
            raise GazeassistError(
                f"morsel {j} at {xy.tolist()} is not on the plate (centre {plate_xy.tolist()}, radius {plate_r} m)",
                file=source,
                column="morsels.nominal_xy_m",
            )
    placement_r = num("morsels", "placement_radius_m", nonneg=True)
    if placement_r + morsel_r > plate_r + 1e-9:
        raise GazeassistError(
            f"placement radius {placement_r} m plus morsel radius exceeds the plate radius {plate_r} m",
            file=source,
            column="morsels.placement_radius_m",
        )
    min_sep = num("morsels", "min_separation_m", nonneg=True)
    randomize = flag("morsels", "randomize")
    if randomize and min_sep > placement_r * np.sqrt(3) * 0.9:
        raise GazeassistError(
            f"{min_sep} m separation cannot be met for 3 morsels within {placement_r} m",
            file=source,
            column="morsels.min_separation_m",
        )
    morsel_z = plate_h + morsel_r
    nominal = np.column_stack([nominal_xy, np.full(3, morsel_z)])

    if boxes_raw is not None:
        box_cfgs = _box_tables(boxes_raw, source)
    elif flag("obstacle", "enabled"):
        box_cfgs = [("obstacle", {k: cfg["obstacle"][k] for k in _BOX_DEFAULTS})]
    else:
        box_cfgs = []
    boxes = [_check_box(obstacle_name(i), key, vals, source, table_c=table_c, half=half, plate_xy=plate_xy, plate_r=plate_r)
             for i, (key, vals) in enumerate(box_cfgs)]
    _check_boxes_apart(boxes, [key for key, _ in box_cfgs], source)

    start_q = vec("robot", "start_q_deg", (6,))
    lim = np.rad2deg(mico.JOINT_LIMITS_RAD)
    for i in range(6):
        if not (lim[i, 0] <= start_q[i] <= lim[i, 1]):
            raise GazeassistError(
                f"joint_{i + 1} start angle {start_q[i]} deg is outside its limits {lim[i].tolist()} deg",
                file=source,
                column="robot.start_q_deg",
            )
    tip, _ = mico.tool_pose_fk(np.deg2rad(start_q))
    if tip[2] <= 0:
        raise GazeassistError("the start pose puts the fork into the table", file=source, column="robot.start_q_deg")

    head_p = vec("head", "position_m", (3,))
    look = vec("head", "look_at_m", (3,))
    if np.linalg.norm(look - head_p) < 0.05:
        raise GazeassistError("head look-at point coincides with the head", file=source, column="head.look_at_m")
    K = np.array(
        [
            [num("camera", "fx_px", positive=True), 0.0, num("camera", "cx_px")],
            [0.0, num("camera", "fy_px", positive=True), num("camera", "cy_px")],
            [0.0, 0.0, 1.0],
        ]
    )
    dist = np.asarray(cfg["camera"]["dist"], dtype=np.float64).ravel()
    if dist.size not in (0, 4, 5, 8) or not np.all(np.isfinite(dist)):
        raise GazeassistError("camera.dist takes 0, 4, 5 or 8 numbers", file=source, column="camera.dist")
    eye_offset = vec("tracker", "eye_offset_m", (3,))
    if np.linalg.norm(eye_offset) > 0.1:
        raise GazeassistError("the eye is more than 10 cm from the scene camera", file=source, column="tracker.eye_offset_m")
    tracker = TrackerParams(
        offset_deg=num("tracker", "rotation_offset_deg", nonneg=True),
        shift_px=num("tracker", "shift_px", nonneg=True),
        eye_offset_m=tuple(eye_offset.tolist()),
        calibration_depth_m=num("tracker", "calibration_depth_m", positive=True),
        drift_deg_per_min=num("tracker", "drift_deg_per_min", nonneg=True),
        max_drift_deg=num("tracker", "max_drift_deg", nonneg=True),
        noise_deg=num("tracker", "noise_deg", nonneg=True),
    )
    w = num("camera", "width_px", positive=True)
    h = num("camera", "height_px", positive=True)

    sc = Scenario(
        name=text("scenario", "name"),
        description=text("scenario", "description"),
        source=source,
        table_size_m=table_size,
        table_center_xy_m=table_c,
        plate_center_m=np.array([plate_xy[0], plate_xy[1], 0.0]),
        plate_radius_m=plate_r,
        plate_height_m=plate_h,
        morsel_nominal_m=nominal,
        morsel_radius_m=morsel_r,
        randomize_morsels=randomize,
        placement_radius_m=placement_r,
        min_separation_m=min_sep,
        goal_height_m=num("morsels", "goal_height_m", positive=True),
        goal_yaw_deg=num("morsels", "goal_yaw_deg"),
        goal_yaw_offsets_deg=_yaw_offsets(cfg["morsels"]["goal_yaw_offsets_deg"], len(nominal), source),
        **_obstacle_fields(boxes),
        start_q_deg=start_q,
        head_position_m=head_p,
        head_look_at_m=look,
        head_sway_m=num("head", "sway_m", nonneg=True),
        head_sway_deg=num("head", "sway_deg", nonneg=True),
        head_sway_timescale_s=num("head", "sway_timescale_s", positive=True),
        head_turn_rate_hz=num("head", "turn_rate_hz", nonneg=True),
        camera_width_px=int(w),
        camera_height_px=int(h),
        camera_K=K,
        camera_dist=dist,
        tracker=tracker,
    )
    _check_reach(sc, source)
    _check_obstacle_clear_of_goals(sc, source)
    return sc


def _box_tables(boxes_raw, source: Path | None) -> list[tuple[str, dict]]:
    """The ``[[obstacles]]`` tables, checked for shape and unknown keys: (key prefix, values with defaults)."""
    if not isinstance(boxes_raw, list) or not boxes_raw or not all(isinstance(b, dict) for b in boxes_raw):
        raise GazeassistError("[[obstacles]] must be one or more tables of keys", file=source, column="obstacles")
    out = []
    for i, b in enumerate(boxes_raw):
        key = f"obstacles[{i}]"
        for k in b:
            if k not in _BOX_DEFAULTS:
                raise GazeassistError(f"unknown key '{k}' in [[obstacles]] (known: {', '.join(_BOX_DEFAULTS)})",
                                      file=source, column=f"{key}.{k}")
        if "center_m" not in b:
            raise GazeassistError("an obstacle needs center_m", file=source, column=f"{key}.center_m")
        out.append((key, {**_BOX_DEFAULTS, **b}))
    return out


def _check_box(name: str, key: str, vals: dict, source: Path | None, *, table_c: np.ndarray, half: np.ndarray,
               plate_xy: np.ndarray, plate_r: float) -> ObstacleBox:
    """One obstacle's values checked (kind, hidden margin, box on the table beside the plate); errors name ``key.field``."""
    def err(msg: str, field_: str) -> GazeassistError:
        return GazeassistError(msg, file=source, column=f"{key}.{field_}")

    kind = vals["kind"]
    if not isinstance(kind, str) or kind not in OBSTACLE_KINDS:
        raise err(f"must be one of {', '.join(OBSTACLE_KINDS)}, got {kind!r}", "kind")
    margin = vals["hidden_margin_m"]
    if isinstance(margin, bool) or not isinstance(margin, (int, float)) or not np.isfinite(margin):
        raise err(f"must be a number, got {margin!r}", "hidden_margin_m")
    if margin < 0:
        raise err(f"must not be negative, got {margin}", "hidden_margin_m")
    if kind == "safe" and margin > 0:
        raise err("a safe obstacle has no hidden margin (set kind = \"precarious\")", "hidden_margin_m")
    if kind == "precarious" and margin <= 0:
        raise err("a precarious obstacle needs hidden_margin_m > 0 (its knock-over clearance)", "hidden_margin_m")
    arrays = {}
    for f in ("center_m", "size_m"):
        try:
            a = np.asarray(vals[f], dtype=np.float64)
        except (TypeError, ValueError):
            a = None
        if a is None or a.shape != (3,) or not np.all(np.isfinite(a)):
            raise err(f"must be 3 numbers, got {vals[f]!r}", f)
        arrays[f] = a
    c, size = arrays["center_m"], arrays["size_m"]
    if np.any(size <= 0):
        raise err("obstacle sizes must be positive", "size_m")
    bottom = c[2] - size[2] / 2
    if bottom < -1e-9:
        raise err(f"obstacle reaches {bottom:.3f} m below the table top (z = 0): it is inside the table", "center_m")
    if np.any(np.abs(c[:2] - table_c) > half):
        raise err("obstacle centre is off the table", "center_m")
    # The obstacle stands on the table beside the plate, never on it: its footprint
    # must not overlap the plate's circle (closest point of the box to the centre).
    closest = np.clip(plate_xy, c[:2] - size[:2] / 2, c[:2] + size[:2] / 2)
    if np.linalg.norm(closest - plate_xy) < plate_r:
        raise err("obstacle overlaps the plate", "center_m")
    return ObstacleBox(name, c, size, kind, float(margin))


def _check_boxes_apart(boxes: list[ObstacleBox], keys: list[str], source: Path | None) -> None:
    """No two obstacle boxes may overlap (each is its own object on the table)."""
    for i in range(len(boxes)):
        for j in range(i):
            a, b = boxes[i], boxes[j]
            if np.all(np.abs(a.center_m - b.center_m) < (a.size_m + b.size_m) / 2):
                raise GazeassistError(f"obstacle overlaps {keys[j]}", file=source, column=f"{keys[i]}.center_m")


def _obstacle_fields(boxes: list[ObstacleBox]) -> dict[str, Any]:
    """The :class:`Scenario` fields that hold ``boxes``: the first in the ``obstacle_*`` fields
    (``None`` / 0 without a box), the others in ``extra_obstacles``."""
    first = boxes[0] if boxes else None
    return {"obstacle_center_m": None if first is None else first.center_m.copy(),
            "obstacle_size_m": None if first is None else first.size_m.copy(),
            "obstacle_kind": None if first is None else first.kind,
            "obstacle_hidden_margin_m": 0.0 if first is None else first.hidden_margin_m,
            "extra_obstacles": tuple(boxes[1:])}


def with_obstacles(sc: Scenario, boxes: list[ObstacleBox]) -> Scenario:
    """The same scene with ``boxes`` as its obstacles (renamed in order: ``obstacle``, ``obstacle_2``, ...).

    Checked as a scenario file's would be (boxes apart, goals clear of every box grown by
    its hidden margin). An empty list removes every obstacle.
    """
    import dataclasses

    boxes = [dataclasses.replace(b, name=obstacle_name(i)) for i, b in enumerate(boxes)]
    out = dataclasses.replace(sc, **_obstacle_fields(boxes))
    _check_boxes_apart(boxes, [b.name for b in boxes], sc.source)
    _check_obstacle_clear_of_goals(out, sc.source)
    return out


def with_obstacle_kind(sc: Scenario, kind: str, hidden_margin_m: float | None = None) -> Scenario:
    """The same scene with the obstacle made ``safe`` or ``precarious`` (studies pair the two).

    ``hidden_margin_m`` defaults to the scenario's own (precarious) margin, or
    :data:`DEFAULT_HIDDEN_MARGIN_M` when the scenario's obstacle is safe.
    """
    import dataclasses

    if not sc.has_obstacle:
        raise GazeassistError(f"scenario '{sc.name}' has no obstacle", file=sc.source, column="obstacle.enabled")
    if kind not in OBSTACLE_KINDS:
        raise GazeassistError(f"obstacle kind must be one of {', '.join(OBSTACLE_KINDS)}, got '{kind}'", column="obstacle.kind")
    if kind == "safe":
        margin = 0.0
    else:
        margin = hidden_margin_m if hidden_margin_m is not None else (sc.obstacle_hidden_margin_m or DEFAULT_HIDDEN_MARGIN_M)
    out = dataclasses.replace(sc, obstacle_kind=kind, obstacle_hidden_margin_m=float(margin))
    _check_obstacle_clear_of_goals(out, sc.source)
    return out


def _check_obstacle_clear_of_goals(sc: Scenario, source: Path | None) -> None:
    """No goal the scenario can produce may lie in (or, precarious, within the hidden margin of) the obstacle.

    The fork tip must reach a goal with room for the tines and hand, so the box grown by
    the hidden margin plus :data:`_GOAL_CLEARANCE_M` must not contain any goal position.
    """
    boxes = sc.obstacles
    for i, box in enumerate(boxes):
        lo = box.center_m - box.size_m / 2 - box.hidden_margin_m - _GOAL_CLEARANCE_M
        hi = box.center_m + box.size_m / 2 + box.hidden_margin_m + _GOAL_CLEARANCE_M
        for key, p in reach_check_points(sc):
            goal = sc.goal_position(p)
            if np.all(goal >= lo) and np.all(goal <= hi):
                raise GazeassistError(
                    f"the obstacle{'' if len(boxes) == 1 else ' ' + box.name} (grown by its {box.hidden_margin_m:g} m "
                    f"hidden margin) overlaps the goal above the morsel at {np.round(p[:2], 3).tolist()} m",
                    file=source,
                    column="obstacle.center_m" if not sc.extra_obstacles else f"obstacles[{i}].center_m",
                )


def reach_check_points(sc: Scenario) -> list[tuple[str, np.ndarray]]:
    """(key, morsel centre) pairs whose goals must be reachable: nominal morsels, and the
    rim of the placement disc when positions are randomised."""
    pts = [("morsels.nominal_xy_m", p) for p in sc.morsel_nominal_m]
    if sc.randomize_morsels and sc.placement_radius_m > 0:
        z = sc.morsel_nominal_m[0, 2]
        for ang in np.deg2rad([0.0, 90.0, 180.0, 270.0]):
            xy = sc.plate_center_m[:2] + sc.placement_radius_m * np.array([np.cos(ang), np.sin(ang)])
            pts.append(("morsels.placement_radius_m", np.array([xy[0], xy[1], z])))
    return pts


def _yaw_offsets(value, n_morsels: int, source: Path | None) -> tuple[float, ...]:
    """``goal_yaw_offsets_deg``: empty, or one finite number per morsel."""
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError):
        raise GazeassistError("must be a list of numbers (degrees)", file=source, column="morsels.goal_yaw_offsets_deg") from None
    if out and (len(out) != n_morsels or not all(np.isfinite(out))):
        raise GazeassistError(f"needs one finite number per morsel ({n_morsels}), got {list(value)}", file=source,
                              column="morsels.goal_yaw_offsets_deg")
    return out


def _check_reach(sc: Scenario, source: Path | None) -> None:
    """Every goal the scenario can produce must be reachable by the arm.

    Reachability is a property of the arm, not of the start pose, so IK is seeded from the
    scenario's start pose and from the default (elbow-up) start pose; a goal is out of
    reach when neither converges.
    """
    rotations = [sc.goal_rotation()] + [sc.goal_rotation(j) for j in range(len(sc.goal_yaw_offsets_deg))]
    for R in rotations:
        _check_reach_at(sc, source, R)


def _check_reach_at(sc: Scenario, source: Path | None, R: Rotation) -> None:
    """:func:`_check_reach` for one goal orientation."""
    seeds = [sc.start_q_rad, np.deg2rad(_DEFAULTS["robot"]["start_q_deg"])]
    centre = sc.plate_center_m + [0, 0, sc.morsel_nominal_m[0, 2]]
    # Solve the plate centre first; nearby goals then converge in a few iterations.
    for q0 in list(seeds):
        q_c, ok_c = mico.solve_ik(sc.goal_position(centre), R, q0)
        if ok_c:
            seeds.insert(0, q_c)
            break
    # IK is local: when the near seeds fail, a fixed spread of configurations is tried
    # before a goal is called unreachable (a rejected scenario costs a second, a valid
    # one a few milliseconds).
    spread = np.random.default_rng(2024).uniform(
        np.deg2rad([0, 60, 30, 0, 0, 0]), np.deg2rad([360, 300, 330, 360, 360, 360]), size=(12, 6)
    )
    for key, p in reach_check_points(sc):
        goal = sc.goal_position(p)
        if not any(mico.solve_ik(goal, R, q0)[1] for q0 in seeds) and not any(
            mico.solve_ik(goal, R, q0)[1] for q0 in spread
        ):
            raise GazeassistError(
                f"a morsel at {np.round(p[:2], 3).tolist()} m is out of the arm's reach with the fork pointing down "
                f"(goal {np.round(goal, 3).tolist()} m)",
                file=source,
                column=key,
            )
