"""HARMONIC dataset runs (Newman et al. 2018) -> :class:`~gazeassist.io.recording.Recording`.

A run folder is ``p<NNN>/{run,check,calib}/<NNN>/`` with

- ``stats/run_info.yaml``: run facts (``start_time``, ``end_time`` ...), as a mapping or
  as a list of ``[key, value]`` pairs (the dataset's own tools read it both ways);
- ``text_data/``: ``ada_joy.csv`` (``timestamp, axes_x, axes_y, axes_z, buttons_0,
  buttons_1``), ``joint_positions.csv`` (``timestamp, mico_joint_<k>_pos/_vel/_eff``),
  ``robot_position.csv`` (``timestamp, <link>_x/_y/_z`` for the Mico links down to
  ``mico_fork_tip``), ``assistance_info.csv`` (``timestamp, p_goal_<i>`` ...),
  ``input_info.csv``, ``gaze_positions.csv`` (a Pupil export), ``pupil_eye0/1.csv``,
  ``morsel.yaml`` (``morsel_<i>``: 4x4 pose in the world frame), ``control_mode.txt``;
- ``processed/``: ``world_camera_pose.csv`` (``timestamp, x, y, z, qx, qy, qz, qw``),
  ``fixations.csv``, ``scene_keypoints.csv``.

Since dataset v0.5 ``text_data`` times are relative to ``start_time``; older runs hold
absolute ROS times. This reader puts every stream on one clock: seconds since the run's
``start_time`` (kept in ``meta["start_time_s"]``), deciding per table from the values.

Columns are located by header name, extra columns are kept as extras. Robot orientation
is not in the text data, so :attr:`RobotLog.ee_quat_xyzw` is NaN (warned); the Mico link
positions are kept as extras (``<link>_{x,y,z}_m``).
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation
import yaml

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, JoystickLog, KeypointTracks, RobotLog
from gazeassist.io.recording import Recording
from gazeassist.io.vendor_csv import RowFilter, first_column, read_vendor_csv, require_columns, to_float
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, PUPIL_CORE_DEFAULT_NAME, read_pupil_gaze_csv, read_pupil_positions_csv

#: Times above this (seconds) are absolute epoch times, below it relative to the run start.
_ABSOLUTE_TIME_S = 1e8
JOINTS = tuple(f"mico_joint_{k}" for k in range(1, 7))


def is_harmonic_run(path: Path) -> bool:
    """A folder with ``stats/run_info.yaml``, or a ``text_data/`` holding ``ada_joy.csv`` (run)
    or ``gaze_positions.csv``/``world_cal_positions.csv`` (check and calibration runs)."""
    path = Path(path)
    text = path / "text_data"
    if (path / "stats" / "run_info.yaml").is_file():
        return True
    return text.is_dir() and any((text / n).is_file() for n in ("ada_joy.csv", "gaze_positions.csv", "world_cal_positions.csv"))


#: text_data files this reader turns into canonical data or tables; others are listed in
#: ``meta["unread_files"]`` (body/hand/face pose, Myo EMG/IMU: outside gazeassist's scope).
_READ_FILES = {
    "ada_joy.csv", "joint_positions.csv", "robot_position.csv", "assistance_info.csv", "input_info.csv",
    "gaze_positions.csv", "pupil_eye0.csv", "pupil_eye1.csv", "morsel.yaml", "control_mode.txt",
    "world_cal_positions.csv", "pupil_cal_eye0.csv", "pupil_cal_eye1.csv",
}


# ---------------------------------------------------------------------------- YAML
def load_yaml(path: str | Path):
    """Parse a YAML file safely (PyYAML ``safe_load``); a syntax error names the file."""
    path = Path(path)
    try:
        return yaml.safe_load(path.read_text(encoding="utf-8-sig"))
    except yaml.YAMLError as exc:
        raise GazeassistError(f"not valid YAML ({exc})", file=path) from None
    except UnicodeDecodeError as exc:
        raise GazeassistError(f"not UTF-8 text ({exc.reason} at byte {exc.start})", file=path) from None


# ---------------------------------------------------------------------------- tables
def _read_csv(path: Path) -> pd.DataFrame:
    return read_vendor_csv(path)


def _times(df: pd.DataFrame, path: Path, start_time_s: float | None, rows: RowFilter) -> np.ndarray:
    col = first_column(df, ("timestamp", "time", "timestamp_s", "t"), path, "timestamp")
    return _relative(rows.number(df, col, "missing timestamp"), start_time_s)


def _relative(t: np.ndarray, start_time_s: float | None) -> np.ndarray:
    finite = t[np.isfinite(t)]
    if start_time_s is not None and finite.size and np.nanmedian(finite) > _ABSOLUTE_TIME_S:
        return t - start_time_s
    return t


def read_run_info(folder: Path) -> dict:
    """``stats/run_info.yaml`` as a dict (either layout); empty when absent."""
    p = Path(folder) / "stats" / "run_info.yaml"
    if not p.is_file():
        return {}
    data = load_yaml(p)
    if isinstance(data, list):
        try:
            return {str(r[0]): r[1] for r in data}
        except (TypeError, IndexError, KeyError):
            raise GazeassistError("run_info.yaml: expected a mapping or a list of [key, value] pairs", file=p) from None
    if isinstance(data, dict):
        return data
    raise GazeassistError("run_info.yaml: expected a mapping or a list of [key, value] pairs", file=p)


def read_harmonic_joystick(path: str | Path, start_time_s: float | None = None, mode_table: pd.DataFrame | None = None) -> JoystickLog:
    """``ada_joy.csv`` -> :class:`JoystickLog` (``axis_0 = axes_x``, ``axis_1 = axes_y`` as
    recorded; ``axes_z`` and buttons kept as extras). ``mode`` is taken from ``mode_table``
    (``timestamp_s, mode``; the last mode at or before each sample) or 0 when unknown."""
    path = Path(path)
    df = _read_csv(path)
    require_columns(df, ("axes_x", "axes_y"), path)
    rows = RowFilter(len(df), path)
    t = _times(df, path, start_time_s, rows)
    axes = {col: rows.number(df, col) for col in ("axes_x", "axes_y")}
    keep = rows.finish("joystick rows") if len(df) else np.zeros(0, bool)
    ax0, ax1 = axes["axes_x"], axes["axes_y"]
    over = keep & ((np.abs(ax0) > 1) | (np.abs(ax1) > 1))
    if over.any():
        warnings.warn(f"{path}: {int(over.sum())} joystick rows outside [-1, 1]; clipped", DataWarning, stacklevel=2)
    extra = {}
    for col in df.columns:
        if col in ("axes_z",) or col.startswith("buttons_"):
            extra[col] = to_float(df, col)[0]
    order = np.flatnonzero(keep)[np.argsort(t[keep], kind="stable")]
    t = t[order]
    if mode_table is not None and len(mode_table):
        mt = mode_table["timestamp_s"].to_numpy(float)
        mv = mode_table["mode"].to_numpy(np.int64)
        j = np.searchsorted(mt, t, side="right") - 1
        mode = np.where(j >= 0, mv[np.clip(j, 0, None)], mv[0])
    else:
        mode = np.zeros(len(t), dtype=np.int64)
    return JoystickLog(t, np.clip(ax0[order], -1, 1), np.clip(ax1[order], -1, 1), mode, {k: v[order] for k, v in extra.items()})


def read_mode_table(text_dir: Path, start_time_s: float | None) -> pd.DataFrame | None:
    """The joystick control mode over time, from a ``*mode*`` column of ``input_info.csv`` or
    ``assistance_info.csv``; ``None`` when neither has one."""
    for name in ("input_info.csv", "assistance_info.csv"):
        p = text_dir / name
        if not p.is_file():
            continue
        df = _read_csv(p)
        cols = [c for c in df.columns if "mode" in c.lower()]
        if not cols or len(df) == 0:
            continue
        rows = RowFilter(len(df), p)
        t = _times(df, p, start_time_s, rows)
        v = rows.number(df, cols[0], missing=None)
        rows.flag(~np.isfinite(v) | (v < 0) | (v != np.round(v)), cols[0], "mode must be a non-negative integer")
        keep = rows.finish("mode rows")
        out = pd.DataFrame({"timestamp_s": t[keep], "mode": v[keep].astype(np.int64)})
        return out.sort_values("timestamp_s", kind="stable").reset_index(drop=True)
    return None


def read_harmonic_robot(text_dir: Path, start_time_s: float | None = None) -> RobotLog | None:
    """``joint_positions.csv`` + ``robot_position.csv`` -> :class:`RobotLog`.

    Joint angles ``mico_joint_{1..6}_pos`` (rad) at the joint-state times; the tool tip
    (``mico_fork_tip``, else ``mico_end_effector``) position interpolated onto those times.
    Orientation is not recorded: ``ee_quat_xyzw`` is NaN.
    """
    jp = text_dir / "joint_positions.csv"
    if not jp.is_file():
        return None
    df = _read_csv(jp)
    require_columns(df, tuple(f"{j}_pos" for j in JOINTS), jp)
    rows = RowFilter(len(df), jp)
    t = _times(df, jp, start_time_s, rows)
    q = [rows.number(df, f"{j}_pos", "missing joint angle") for j in JOINTS]
    keep = rows.finish("joint rows") if len(df) else np.zeros(0, bool)
    order = np.flatnonzero(keep)[np.argsort(t[keep], kind="stable")]
    t = t[order]
    q = np.column_stack(q)[order]
    extra = {}
    for j in JOINTS + ("mico_joint_finger_1", "mico_joint_finger_2"):
        for kind, unit in (("vel", "_rad_per_s"), ("eff", "")):
            if f"{j}_{kind}" in df.columns:
                extra[f"{j}_{kind}{unit}"] = to_float(df, f"{j}_{kind}")[0][order]
    for f in ("mico_joint_finger_1", "mico_joint_finger_2"):
        if f"{f}_pos" in df.columns:
            extra[f"{f}_pos_rad"] = to_float(df, f"{f}_pos")[0][order]
    ee = np.full((len(t), 3), np.nan)
    rp = text_dir / "robot_position.csv"
    if rp.is_file():
        pdf = _read_csv(rp)
        prow = RowFilter(len(pdf), rp)
        pt = _times(pdf, rp, start_time_s, prow)
        pkeep = prow.finish("robot position rows") if len(pdf) else np.zeros(0, bool)
        porder = np.flatnonzero(pkeep)[np.argsort(pt[pkeep], kind="stable")]
        pt = pt[porder]
        links = sorted({c[:-2] for c in pdf.columns if c.endswith(("_x", "_y", "_z")) and c.startswith("mico_")})
        tip = "mico_fork_tip" if "mico_fork_tip" in links else ("mico_end_effector" if "mico_end_effector" in links else None)
        for link in links:
            for a, ax in enumerate("xyz"):
                col = f"{link}_{ax}"
                if col in pdf.columns and len(pt):
                    v = to_float(pdf, col)[0][porder]
                    interp = np.interp(t, pt, v, left=np.nan, right=np.nan)
                    extra[f"{link}_{ax}_m"] = interp
                    if link == tip:
                        ee[:, a] = interp
        if tip is None:
            warnings.warn(f"{rp}: no mico_fork_tip or mico_end_effector columns; ee_pos_m is NaN", DataWarning, stacklevel=2)
    quat = np.full((len(t), 4), np.nan)
    return RobotLog(t, q, ee, quat, extra)


def _read_timed_table(path: Path, start_time_s) -> pd.DataFrame:
    """Any text_data table with a ``timestamp`` column, kept as read with ``timestamp_s`` on
    the run clock (rows with an unreadable time are skipped and counted)."""
    df = _read_csv(path)
    if len(df) == 0 or not any(c in df.columns for c in ("timestamp", "time", "timestamp_s", "t")):
        return df
    rows = RowFilter(len(df), path)
    t = _times(df, path, start_time_s, rows)
    keep = rows.finish("rows")
    df = df.drop(columns=[c for c in ("timestamp", "time", "t") if c in df.columns]).assign(timestamp_s=t)
    df = df[["timestamp_s"] + [c for c in df.columns if c != "timestamp_s"]]
    return df[keep].sort_values("timestamp_s", kind="stable").reset_index(drop=True)


def _read_goal_probabilities(path: Path, start_time_s) -> pd.DataFrame:
    df = _read_csv(path)
    rows = RowFilter(len(df), path)
    t = _times(df, path, start_time_s, rows)
    keep = rows.finish("assistance rows") if len(df) else np.zeros(0, bool)
    out = pd.DataFrame({"timestamp_s": t})
    for c in df.columns:
        if c.startswith("p_goal_"):
            out[c] = to_float(df, c)[0]
    for c in df.columns:
        if c not in out.columns and c not in ("timestamp",) and not c.startswith("p_goal_"):
            out[c] = df[c].to_numpy()
    return out[keep].sort_values("timestamp_s", kind="stable").reset_index(drop=True)


def read_morsels(path: str | Path) -> pd.DataFrame:
    """``morsel.yaml`` -> table ``name, x_m, y_m, z_m, qx, qy, qz, qw`` (entries ``morsel*``
    holding a 4x4 pose; ``null`` entries, i.e. morsels not present, are left out)."""
    path = Path(path)
    data = load_yaml(path)
    if not isinstance(data, dict):
        raise GazeassistError("morsel.yaml: expected a mapping of morsel name -> 4x4 pose", file=path)
    rows = []
    for name, pose in data.items():
        if not str(name).startswith("morsel") or pose is None:
            continue
        try:
            T = np.asarray(pose, dtype=float).reshape(4, 4)
        except (TypeError, ValueError):
            raise GazeassistError(f"pose of '{name}' is not a 4x4 matrix", file=path, column=str(name)) from None
        try:
            qx, qy, qz, qw = Rotation.from_matrix(T[:3, :3]).as_quat()
        except (ValueError, np.linalg.LinAlgError) as exc:  # NaN or degenerate rotation block
            raise GazeassistError(f"pose of '{name}' has no valid rotation ({exc})", file=path, column=str(name)) from None
        rows.append({"name": str(name), "x_m": T[0, 3], "y_m": T[1, 3], "z_m": T[2, 3], "qx": qx, "qy": qy, "qz": qz, "qw": qw})
    return pd.DataFrame(rows, columns=["name", "x_m", "y_m", "z_m", "qx", "qy", "qz", "qw"])


def _read_pose_table(path: Path, start_time_s) -> pd.DataFrame:
    df = _read_csv(path)
    require_columns(df, ("x", "y", "z", "qx", "qy", "qz", "qw"), path)
    rows = RowFilter(len(df), path)
    t = _times(df, path, start_time_s, rows)
    vals = {c: rows.number(df, c, missing=None) for c in ("x", "y", "z", "qx", "qy", "qz", "qw")}
    keep = rows.finish("pose rows") if len(df) else np.zeros(0, bool)
    out = pd.DataFrame({"timestamp_s": t, "x_m": vals["x"], "y_m": vals["y"], "z_m": vals["z"], "qx": vals["qx"], "qy": vals["qy"], "qz": vals["qz"], "qw": vals["qw"]})
    return out[keep].sort_values("timestamp_s", kind="stable").reset_index(drop=True)


def _read_processed_fixations(path: Path, start_time_s, resolution) -> Fixations | pd.DataFrame:
    """``processed/fixations.csv``: canonical-like columns become :class:`Fixations`; other
    layouts are kept as a table."""
    df = _read_csv(path)
    cols = set(df.columns)
    if {"start_timestamp", "duration"} <= cols and ({"x_norm", "y_norm"} <= cols or {"norm_pos_x", "norm_pos_y"} <= cols):
        xn, yn = ("x_norm", "y_norm") if "x_norm" in cols else ("norm_pos_x", "norm_pos_y")
        start = _relative(to_float(df, "start_timestamp")[0], start_time_s)
        dur = to_float(df, "duration")[0]
        dur_s = dur / 1000.0 if np.nanmedian(dur) > 5 else dur  # ms in Pupil-style files, s otherwise
        x = to_float(df, xn)[0] * resolution[0]
        y = (1 - to_float(df, yn)[0]) * resolution[1]
        ok = np.isfinite(start) & np.isfinite(dur_s) & np.isfinite(x) & np.isfinite(y)
        if (~ok).any():
            warnings.warn(f"{path}: skipped {int((~ok).sum())} of {len(df)} fixation rows with missing values", DataWarning, stacklevel=2)
        o = np.flatnonzero(ok)[np.argsort(start[ok], kind="stable")]
        return Fixations(start[o], start[o] + dur_s[o], x[o], y[o], {"duration_s": dur_s[o]})
    return df


def _read_scene_keypoints(path: Path, start_time_s) -> KeypointTracks | pd.DataFrame:
    """``processed/scene_keypoints.csv``: long (``timestamp, name, x, y``) or wide
    (``timestamp, <name>_x, <name>_y``) pixel layouts become :class:`KeypointTracks`."""
    df = _read_csv(path)
    if len(df) == 0 or not any(c in df.columns for c in ("timestamp", "timestamp_s", "time")):
        return df
    rows = RowFilter(len(df), path)
    t = _times(df, path, start_time_s, rows)
    keep = rows.finish("keypoint rows")
    xcol = next((c for c in ("x_px", "x") if c in df.columns), None)
    ycol = next((c for c in ("y_px", "y") if c in df.columns), None)
    if "name" in df.columns and xcol and ycol:
        x, y = to_float(df, xcol)[0], to_float(df, ycol)[0]
        ok = keep & np.isfinite(x) & np.isfinite(y)
        o = np.flatnonzero(ok)[np.argsort(t[ok], kind="stable")]
        return KeypointTracks(t[o], df["name"].astype(str).to_numpy()[o], x[o], y[o])
    names = [c[:-2] for c in df.columns if c.endswith("_x") and f"{c[:-2]}_y" in df.columns]
    if not names:
        return df
    ts, ns, xs, ys = [], [], [], []
    for name in names:
        x, y = to_float(df, f"{name}_x")[0], to_float(df, f"{name}_y")[0]
        ok = keep & np.isfinite(x) & np.isfinite(y)  # NaN = not visible in that frame: no row
        ts.append(t[ok]), ns.append(np.full(ok.sum(), name, dtype=object)), xs.append(x[ok]), ys.append(y[ok])
    t_all, n_all, x_all, y_all = (np.concatenate(a) for a in (ts, ns, xs, ys))
    o = np.lexsort((n_all.astype(str), t_all))
    return KeypointTracks(t_all[o], n_all[o], x_all[o], y_all[o])


def read_harmonic_run(folder: str | Path, *, camera: CameraModel | None = None) -> Recording:
    """Read one HARMONIC run folder (``p<NNN>/run/<NNN>/``).

    Parameters
    ----------
    folder: the run folder (holding ``text_data/``).
    camera: the Pupil world camera the gaze was mapped with; by default
        :data:`~gazeassist.io.pupil_export.PUPIL_CORE_DEFAULT_CAMERA` (warned).

    Returns
    -------
    A :class:`Recording` with gaze, pupil table, joystick and robot logs, fixations and
    keypoints when processed, and tables ``goal_probabilities``, ``morsels``,
    ``world_camera_pose``. Times: seconds since the run's ``start_time``.
    """
    folder = Path(folder)
    text = folder / "text_data"
    if not text.is_dir():
        raise GazeassistError("not a HARMONIC run: no text_data/ folder", file=folder)
    info = read_run_info(folder)
    start = info.get("start_time")
    try:
        start_time_s = float(start) if start is not None else None
    except (TypeError, ValueError):
        raise GazeassistError(f"start_time is not a number: {start!r}", file=folder / "stats" / "run_info.yaml", column="start_time") from None
    camera_source = "given"
    if camera is None:
        camera, camera_source = PUPIL_CORE_DEFAULT_CAMERA, PUPIL_CORE_DEFAULT_NAME
        if (text / "gaze_positions.csv").is_file():
            warnings.warn(f"{folder}: HARMONIC carries no world-camera intrinsics; assuming the {PUPIL_CORE_DEFAULT_NAME}", DataWarning, stacklevel=2)
    gaze = None
    if (text / "gaze_positions.csv").is_file():
        g = read_pupil_gaze_csv(text / "gaze_positions.csv", camera.resolution)
        t = _relative(g.timestamp_s, start_time_s)
        gaze = type(g)(t, g.x_px, g.y_px, g.confidence, g.extra)
    pupil_tables = []
    for eye in (0, 1):
        p = text / f"pupil_eye{eye}.csv"
        if p.is_file():
            tab = read_pupil_positions_csv(p)
            tab["timestamp_s"] = _relative(tab["timestamp_s"].to_numpy(float), start_time_s)
            if "eye_id" not in tab.columns:
                tab["eye_id"] = eye
            pupil_tables.append(tab)
    pupil = pd.concat(pupil_tables, ignore_index=True).sort_values("timestamp_s", kind="stable").reset_index(drop=True) if pupil_tables else None
    mode_table = read_mode_table(text, start_time_s)
    joystick = None
    if (text / "ada_joy.csv").is_file():
        if mode_table is None:
            warnings.warn(f"{text}: no control-mode column in input_info.csv or assistance_info.csv; joystick mode set to 0", DataWarning, stacklevel=2)
        joystick = read_harmonic_joystick(text / "ada_joy.csv", start_time_s, mode_table)
    robot = read_harmonic_robot(text, start_time_s)
    if robot is not None and len(robot):
        warnings.warn(f"{text}: HARMONIC records no end-effector orientation; robot ee_quat_xyzw is NaN (compute it from q_rad by forward kinematics)", DataWarning, stacklevel=2)
    tables: dict[str, pd.DataFrame] = {}
    if (text / "assistance_info.csv").is_file():
        tables["goal_probabilities"] = _read_goal_probabilities(text / "assistance_info.csv", start_time_s)
    if (text / "morsel.yaml").is_file():
        tables["morsels"] = read_morsels(text / "morsel.yaml")
    for name, key in (("input_info.csv", "input_info"), ("world_cal_positions.csv", "world_cal_positions"), ("pupil_cal_eye0.csv", "pupil_cal_eye0"), ("pupil_cal_eye1.csv", "pupil_cal_eye1")):
        if (text / name).is_file():
            tables[key] = _read_timed_table(text / name, start_time_s)
    proc = folder / "processed"
    if (proc / "world_camera_pose.csv").is_file():
        tables["world_camera_pose"] = _read_pose_table(proc / "world_camera_pose.csv", start_time_s)
    fixations = keypoints = None
    if (proc / "fixations.csv").is_file():
        f = _read_processed_fixations(proc / "fixations.csv", start_time_s, camera.resolution)
        if isinstance(f, Fixations):
            fixations = f
        else:
            tables["processed_fixations"] = f
    if (proc / "scene_keypoints.csv").is_file():
        k = _read_scene_keypoints(proc / "scene_keypoints.csv", start_time_s)
        if isinstance(k, KeypointTracks):
            keypoints = k
        else:
            tables["scene_keypoints"] = k
    meta = {"clock": "seconds since run start_time", "start_time_s": start_time_s, **{f"run_{k}": v for k, v in info.items() if isinstance(v, (str, int, float, bool))}}
    unread = sorted(p.name for p in text.iterdir() if p.is_file() and p.name not in _READ_FILES)
    if unread:
        meta["unread_files"] = unread
    cm = text / "control_mode.txt"
    if cm.is_file():
        meta["control_mode"] = cm.read_text(encoding="utf-8", errors="replace").strip()
    m = re.search(r"p(\d{3})", str(folder))
    if m:
        meta["participant"] = f"p{m.group(1)}"
    meta["run_kind"] = folder.parent.name if folder.parent.name in ("run", "check", "calib") else ""
    return Recording(
        source=folder,
        format="harmonic",
        gaze=gaze,
        camera=camera if gaze is not None else None,
        camera_source=camera_source if gaze is not None else "",
        fixations=fixations,
        pupil=pupil,
        joystick=joystick,
        robot=robot,
        keypoints=keypoints,
        tables=tables,
        meta=meta,
    )
