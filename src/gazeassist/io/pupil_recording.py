"""Pupil Capture / Player raw recording folders -> :class:`~gazeassist.io.recording.Recording`.

A recording folder (meta_version 2.0-2.3) holds:

- ``info.player.json``: ``meta_version``, ``recording_uuid``, ``start_time_system_s``,
  ``start_time_synced_s``, ``duration_s``, ``recording_software_version`` ...;
- ``<topic>.pldata``: a stream of msgpack pairs ``(topic, payload)`` where ``payload`` is
  the msgpack bytes of one datum (a map), with ``<topic>_timestamps.npy`` (float64, Pupil
  time) beside it. ``gaze.pldata`` holds topics ``gaze.3d.01.``, ``gaze.3d.0.``,
  ``gaze.3d.1.``, ``gaze.2d.*``; ``pupil.pldata`` holds ``pupil.0.2d``, ``pupil.0.3d`` ...;
- ``world.intrinsics`` (msgpack camera, read by :func:`~gazeassist.io.camera_files.load_camera`),
  ``world_timestamps.npy``;
- ``offline_data/gaze-mappings/<mapper>-<id>.pldata`` when gaze was mapped offline in Player;
  ``offline_data/fixations.pldata`` and ``offline_data/blinks.pldata`` when Player's
  fixation and blink detectors ran.

Times stay Pupil time (``start_time_synced_s`` is the recording start on that clock).
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import msgpack
import numpy as np
import pandas as pd

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples
from gazeassist.io.camera_files import load_camera
from gazeassist.io.recording import Recording
from gazeassist.io.vendor_csv import lost_if_infinite, norm_to_pixels, sort_dedupe
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, PUPIL_CORE_DEFAULT_NAME

INFO_FILE = "info.player.json"
SUPPORTED_META_VERSIONS = ("2.0", "2.1", "2.2", "2.3")


def is_pupil_recording(path: Path) -> bool:
    """A folder with ``info.player.json``."""
    return (Path(path) / INFO_FILE).is_file()


def read_info(folder: str | Path) -> dict:
    """Parse and check ``info.player.json`` (meta_version 2.0-2.3)."""
    folder = Path(folder)
    path = folder / INFO_FILE
    if not path.is_file():
        if (folder / "info.csv").is_file():
            raise GazeassistError(
                "this is an old-style Pupil recording (info.csv, meta_version 1.x); open it once in "
                "Pupil Player to upgrade it to info.player.json",
                file=folder / "info.csv",
            )
        raise GazeassistError(f"not a Pupil recording: no {INFO_FILE}", file=folder)
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise GazeassistError(f"not valid JSON ({exc})", file=path) from None
    if not isinstance(info, dict):
        raise GazeassistError("info.player.json must hold a JSON object", file=path)
    version = str(info.get("meta_version", ""))
    if not version:
        raise GazeassistError("no 'meta_version'", file=path, column="meta_version")
    if not any(version == v or version.startswith(v + ".") for v in SUPPORTED_META_VERSIONS):
        if version.startswith("2."):
            warnings.warn(f"{path}: meta_version {version} is newer than 2.3; reading it as 2.3", DataWarning, stacklevel=3)
        else:
            raise GazeassistError(f"unsupported meta_version {version!r} (supported: 2.0-2.3)", file=path, column="meta_version")
    return info


def read_pldata(path: str | Path) -> tuple[list[str], list[dict], np.ndarray | None, int]:
    """Read one ``.pldata`` file and its ``_timestamps.npy``.

    Returns
    -------
    topics: (n,) topic of each readable datum.
    data: (n,) the datums (dicts).
    timestamps_s: (n,) from the ``.npy`` file (aligned with ``data``), or ``None`` when the
        file is missing or its length does not match the readable items.
    n_skipped: items that were malformed (not a (topic, payload) pair, or a payload that
        is not a msgpack map); counted in a :class:`DataWarning` with the first item number.
    """
    path = Path(path)
    if not path.is_file():
        raise GazeassistError("pldata file not found", file=path)
    raw = path.read_bytes()
    unpacker = msgpack.Unpacker(raw=False, use_list=True, strict_map_key=False)
    unpacker.feed(raw)
    topics: list[str] = []
    data: list[dict] = []
    kept_index: list[int] = []
    first_bad: tuple[int, str] | None = None
    n_items = 0
    try:
        for item in unpacker:
            i = n_items
            n_items += 1
            problem = None
            if not (isinstance(item, (list, tuple)) and len(item) == 2 and isinstance(item[0], str)):
                problem = "not a (topic, payload) pair"
            else:
                payload = item[1]
                try:
                    datum = msgpack.unpackb(payload, raw=False, strict_map_key=False) if isinstance(payload, (bytes, bytearray)) else payload
                except Exception as exc:  # msgpack raises several unrelated types
                    datum, problem = None, f"payload is not msgpack ({type(exc).__name__})"
                if problem is None and not isinstance(datum, dict):
                    problem = "payload is not a map"
            if problem is not None:
                first_bad = first_bad or (i + 1, problem)
                continue
            topics.append(item[0])
            data.append(datum)
            kept_index.append(i)
    except Exception as exc:  # msgpack raises several unrelated types (TypeError for a map keyed by a map ...)
        first_bad = first_bad or (n_items + 1, f"unreadable msgpack ({type(exc).__name__}: {exc}); rest of file ignored")
        n_items += 1  # the item that could not be read counts as skipped
    n_skipped = n_items - len(data)
    truncated = unpacker.tell() < len(raw)
    if truncated:
        warnings.warn(
            f"{path}: file ends inside a datum after {n_items} items ({len(raw) - unpacker.tell()} trailing bytes "
            "ignored; a recording that was cut off?)",
            DataWarning,
            stacklevel=2,
        )
    if n_skipped:
        warnings.warn(f"{path}: skipped {n_skipped} of {n_items} items (first: item {first_bad[0]}: {first_bad[1]})", DataWarning, stacklevel=2)
    ts_path = path.with_name(path.stem + "_timestamps.npy")
    ts = None
    if ts_path.is_file():
        arr = load_timestamps_npy(ts_path)
        if len(arr) == n_items or (truncated and len(arr) > n_items):
            # A cut-off pldata keeps its first items; their timestamps are the first ones.
            ts = arr[np.asarray(kept_index, dtype=int)]
        else:
            warnings.warn(
                f"{ts_path}: {len(arr)} timestamps for {n_items} items; using each datum's own 'timestamp'",
                DataWarning,
                stacklevel=2,
            )
    return topics, data, ts, n_skipped


def load_timestamps_npy(path: Path) -> np.ndarray:
    """A ``*timestamps.npy`` file as (n,) float64 seconds; unreadable files raise
    :class:`GazeassistError` naming the file (never pickled objects: not loaded)."""
    try:
        return np.load(path, allow_pickle=False).astype(np.float64).ravel()
    except (ValueError, TypeError, OSError, EOFError) as exc:
        raise GazeassistError(f"cannot read timestamps ({type(exc).__name__}: {exc})", file=path) from None


def _float(v, default: float = np.nan) -> float:
    """A datum field as a float; ``default`` when it is absent, not a number or overflows."""
    try:
        return float(v)
    except (TypeError, ValueError, OverflowError):
        return default


def _pair(v) -> tuple[float, float]:
    """A ``norm_pos``-like [x, y] as floats; NaN, NaN unless it is a pair of numbers."""
    if isinstance(v, (list, tuple)) and len(v) == 2:
        return _float(v[0]), _float(v[1])
    return np.nan, np.nan


def gaze_from_data(topics, data, timestamps_s, resolution: tuple[int, int], path: Path) -> GazeSamples:
    """Pupil gaze datums -> :class:`GazeSamples` (same extras as the Player export reader).

    Datums without a usable ``norm_pos``, ``confidence`` or time are skipped and counted.
    """
    n = len(data)
    t = np.full(n, np.nan)
    nx = np.full(n, np.nan)
    ny = np.full(n, np.nan)
    conf = np.full(n, np.nan)
    gp3 = np.full((n, 3), np.nan)
    ec = {e: np.full((n, 3), np.nan) for e in (0, 1)}
    gn = {e: np.full((n, 3), np.nan) for e in (0, 1)}
    eyes = np.empty(n, dtype=object)
    first_bad = None
    bad = np.zeros(n, dtype=bool)
    for i, (topic, d) in enumerate(zip(topics, data)):
        try:
            t[i] = float(timestamps_s[i]) if timestamps_s is not None else float(d["timestamp"])
            nx[i], ny[i] = (float(v) for v in d["norm_pos"])
            conf[i] = float(d["confidence"])
        except (KeyError, TypeError, ValueError) as exc:
            bad[i] = True
            first_bad = first_bad or (i + 1, f"missing or malformed field {exc}")
            continue
        if not (np.isfinite(t[i]) and 0.0 <= conf[i] <= 1.0):
            bad[i] = True
            first_bad = first_bad or (i + 1, f"bad timestamp or confidence ({t[i]}, {conf[i]})")
            continue
        eye_ids = _topic_eyes(topic)
        eyes[i] = eye_ids
        if "gaze_point_3d" in d:
            gp3[i] = _vec3(d["gaze_point_3d"])
        if "eye_centers_3d" in d:  # binocular: maps keyed by eye id
            for e in (0, 1):
                ec[e][i] = _vec3(_get_eye(d["eye_centers_3d"], e))
                gn[e][i] = _vec3(_get_eye(d.get("gaze_normals_3d", {}), e))
        elif "eye_center_3d" in d and len(eye_ids) == 1:  # monocular
            e = int(eye_ids)
            ec[e][i] = _vec3(d["eye_center_3d"])
            gn[e][i] = _vec3(d.get("gaze_normal_3d"))
    if bad.any():
        warnings.warn(f"{path}: skipped {int(bad.sum())} of {n} gaze datums (first: item {first_bad[0]}: {first_bad[1]})", DataWarning, stacklevel=3)
    if bad.all():
        raise GazeassistError("no usable gaze datums", file=path)
    x, y = norm_to_pixels(nx, ny, *resolution, origin="bottom-left")
    x, y = lost_if_infinite(x, y, path)
    extra = {"eyes": eyes}
    for a, axis in enumerate("xyz"):
        extra[f"gaze_point_3d_{axis}_mm"] = gp3[:, a]
    for e in (0, 1):
        for a, axis in enumerate("xyz"):
            extra[f"eye_center{e}_3d_{axis}_mm"] = ec[e][:, a]
    for e in (0, 1):
        for a, axis in enumerate("xyz"):
            extra[f"gaze_normal{e}_{axis}"] = gn[e][:, a]
    keep = np.flatnonzero(~bad)
    order = keep[sort_dedupe(t[keep], conf[keep], path)]
    return GazeSamples(t[order], x[order], y[order], conf[order], {k: v[order] for k, v in extra.items()})


def _topic_eyes(topic: str) -> str:
    """'gaze.3d.01.' -> '01'; 'gaze.2d.1.' -> '1'."""
    parts = [p for p in str(topic).split(".") if p]
    return parts[2] if len(parts) >= 3 and parts[2].isdigit() else ""


def _pupil_topic_eye(topic: str):
    """'pupil.0.3d' -> 0; NaN when the topic names no eye."""
    parts = str(topic).split(".")
    return int(parts[1]) if len(parts) > 1 and parts[1].isdigit() else np.nan


def _get_eye(m, e: int):
    if not isinstance(m, dict):
        return None
    return m.get(e, m.get(str(e)))


def _vec3(v) -> np.ndarray:
    try:
        a = np.asarray(v, dtype=np.float64).ravel()
    except (TypeError, ValueError):
        return np.full(3, np.nan)
    return a if a.shape == (3,) else np.full(3, np.nan)


def pupil_from_data(topics, data, timestamps_s, path: str | Path = "pupil.pldata") -> pd.DataFrame:
    """Pupil datums -> long table ``timestamp_s, eye_id, method, confidence, norm_pos_x,
    norm_pos_y, diameter_px, diameter_3d_mm, model_confidence, circle_3d_normal_{x,y,z},
    theta_rad, phi_rad`` (NaN where a detector does not report a field)."""
    rows = []
    n_bad, first_bad = 0, None
    for i, (topic, d) in enumerate(zip(topics, data)):
        try:
            t = float(timestamps_s[i]) if timestamps_s is not None else float(d["timestamp"])
        except (KeyError, TypeError, ValueError):
            n_bad += 1
            first_bad = first_bad or i + 1
            continue
        norm = _pair(d.get("norm_pos"))
        circle = d.get("circle_3d") or {}
        normal = circle.get("normal") if isinstance(circle, dict) else None
        normal = _vec3(normal)
        rows.append(
            {
                "timestamp_s": t,
                "eye_id": d.get("id", _pupil_topic_eye(topic)),
                "method": d.get("method", topic.rsplit(".", 1)[-1]),
                "confidence": d.get("confidence", np.nan),
                "norm_pos_x": norm[0],
                "norm_pos_y": norm[1],
                "diameter_px": d.get("diameter", np.nan),
                "diameter_3d_mm": d.get("diameter_3d", np.nan),
                "model_confidence": d.get("model_confidence", np.nan),
                "circle_3d_normal_x": normal[0],
                "circle_3d_normal_y": normal[1],
                "circle_3d_normal_z": normal[2],
                "theta_rad": d.get("theta", np.nan),
                "phi_rad": d.get("phi", np.nan),
            }
        )
    if n_bad:
        warnings.warn(f"{path}: skipped {n_bad} of {len(data)} pupil datums without a timestamp (first: item {first_bad})", DataWarning, stacklevel=3)
    df = pd.DataFrame(rows)
    return df.sort_values("timestamp_s", kind="stable").reset_index(drop=True) if len(df) else df


def fixations_from_data(data, resolution: tuple[int, int], path: Path) -> Fixations:
    """Pupil Player fixation datums (``offline_data/fixations.pldata``) -> :class:`Fixations`.

    A datum has ``timestamp`` (start, s), ``duration`` (ms), ``norm_pos``, ``dispersion``
    (deg), ``confidence``, ``id``; malformed ones are skipped and counted.
    """
    rows, bad, first = [], 0, None
    for i, d in enumerate(data):
        try:
            start = float(d["timestamp"])
            dur_s = float(d["duration"]) / 1000.0
            nx, ny = (float(v) for v in d["norm_pos"])
        except (KeyError, TypeError, ValueError) as exc:
            bad += 1
            first = first or (i + 1, f"missing or malformed field {exc}")
            continue
        if not (np.isfinite(start) and np.isfinite(dur_s) and dur_s >= 0):
            bad += 1
            first = first or (i + 1, f"non-finite start or negative duration ({start}, {dur_s} s)")
            continue
        rows.append((start, start + dur_s, nx, ny, dur_s, _float(d.get("dispersion")), _float(d.get("confidence")), _float(d.get("id"), float(i))))
    if bad:
        warnings.warn(f"{path}: skipped {bad} of {len(data)} fixation datums (first: item {first[0]}: {first[1]})", DataWarning, stacklevel=3)
    if not rows:
        return Fixations.empty()
    a = np.array(sorted(rows))
    x, y = norm_to_pixels(a[:, 2], a[:, 3], *resolution, origin="bottom-left")
    return Fixations(a[:, 0], a[:, 1], x, y, {"duration_s": a[:, 4], "dispersion_deg": a[:, 5], "confidence": a[:, 6], "fixation_id": a[:, 7]})


def blinks_from_data(data, path: Path) -> pd.DataFrame:
    """Pupil Player blink datums (``offline_data/blinks.pldata``: ``start_timestamp``,
    ``end_timestamp``, ``confidence``) -> table ``start_s, end_s, duration_s, confidence``."""
    rows, bad = [], 0
    for d in data:
        try:
            rows.append((float(d["start_timestamp"]), float(d["end_timestamp"]), float(d.get("confidence", np.nan))))
        except (KeyError, TypeError, ValueError):
            bad += 1
    if bad:
        warnings.warn(f"{path}: skipped {bad} of {len(data)} blink datums without start/end timestamps", DataWarning, stacklevel=3)
    df = pd.DataFrame(sorted(rows), columns=["start_s", "end_s", "confidence"])
    df.insert(2, "duration_s", df["end_s"] - df["start_s"])
    return df


def offline_gaze_files(folder: str | Path) -> list[Path]:
    """Offline gaze mappings made in Pupil Player (``offline_data/gaze-mappings/*.pldata``)."""
    d = Path(folder) / "offline_data" / "gaze-mappings"
    return sorted(d.glob("*.pldata")) if d.is_dir() else []


def read_pupil_recording(
    folder: str | Path,
    *,
    camera: CameraModel | None = None,
    gaze_source: str = "auto",
) -> Recording:
    """Read a Pupil raw recording folder.

    Parameters
    ----------
    folder: the recording folder (holding ``info.player.json``).
    camera: world-camera intrinsics; by default ``world.intrinsics`` of the recording (one
        resolution), else :data:`PUPIL_CORE_DEFAULT_CAMERA` (warned).
    gaze_source: ``"recorded"`` (``gaze.pldata``), ``"offline"`` (the offline mapping made
        in Player; the only one, else an error listing them), the stem of one offline
        mapping file, or ``"auto"``: recorded gaze when it holds data, else offline.

    Returns
    -------
    A :class:`Recording` (gaze, camera, pupil table, world timestamps, and Player's offline
    fixations and blinks when present; meta from ``info.player.json``). Times are Pupil time, seconds.
    An unreadable ``world_timestamps.npy`` is a :class:`DataWarning` naming it, and
    ``world_timestamps_s`` is ``None``; the gaze is read all the same.
    """
    folder = Path(folder)
    info = read_info(folder)
    camera_source = "given"
    if camera is None:
        intr = folder / "world.intrinsics"
        if intr.is_file():
            camera, camera_source = load_camera(intr), str(intr)
        else:
            warnings.warn(f"{folder}: no world.intrinsics; assuming the {PUPIL_CORE_DEFAULT_NAME}", DataWarning, stacklevel=2)
            camera, camera_source = PUPIL_CORE_DEFAULT_CAMERA, PUPIL_CORE_DEFAULT_NAME
    gaze_path = _choose_gaze_file(folder, gaze_source)
    topics, data, ts, _ = read_pldata(gaze_path)
    if not data:
        raise GazeassistError("no gaze data in this recording", file=gaze_path)
    gaze = gaze_from_data(topics, data, ts, camera.resolution, gaze_path)
    pupil = None
    if (folder / "pupil.pldata").is_file():
        pt, pd_, pts, _ = read_pldata(folder / "pupil.pldata")
        pupil = pupil_from_data(pt, pd_, pts, folder / "pupil.pldata")
    fixations = blinks = None
    fix_path = folder / "offline_data" / "fixations.pldata"
    if fix_path.is_file():
        fixations = fixations_from_data(read_pldata(fix_path)[1], camera.resolution, fix_path)
    blink_path = folder / "offline_data" / "blinks.pldata"
    if blink_path.is_file():
        blinks = blinks_from_data(read_pldata(blink_path)[1], blink_path)
    world_ts = None
    world_path = folder / "world_timestamps.npy"
    if world_path.is_file():
        # World frame times only place video frames; the gaze is complete without them, so a
        # damaged file costs the frame times (warned, naming the file), not the recording.
        try:
            world_ts = load_timestamps_npy(world_path)
        except GazeassistError as exc:
            warnings.warn(f"{exc}; world timestamps are left out (gaze is read)", DataWarning, stacklevel=2)
    meta = {
        "clock": "pupil time (s)",
        "gaze_file": str(gaze_path),
        **{k: info[k] for k in ("meta_version", "recording_uuid", "recording_name", "start_time_system_s", "start_time_synced_s", "duration_s", "recording_software_name", "recording_software_version") if k in info},
    }
    return Recording(
        source=folder,
        format="pupil_recording",
        gaze=gaze,
        camera=camera,
        camera_source=camera_source,
        fixations=fixations,
        blinks=blinks,
        pupil=pupil,
        world_timestamps_s=world_ts,
        meta=meta,
    )


def _choose_gaze_file(folder: Path, gaze_source: str) -> Path:
    recorded = folder / "gaze.pldata"
    offline = offline_gaze_files(folder)
    if gaze_source == "recorded":
        return recorded
    if gaze_source == "offline" or (gaze_source == "auto" and not (recorded.is_file() and recorded.stat().st_size > 0)):
        if not offline:
            if gaze_source == "auto":
                raise GazeassistError("recording has neither gaze.pldata nor an offline gaze mapping", file=folder)
            raise GazeassistError("no offline gaze mapping (offline_data/gaze-mappings/*.pldata)", file=folder)
        if len(offline) > 1:
            raise GazeassistError(
                f"several offline gaze mappings: {[p.stem for p in offline]}; pass one of them as gaze_source", file=folder
            )
        return offline[0]
    if gaze_source == "auto":
        return recorded
    for p in offline:
        if p.stem == gaze_source:
            return p
    raise GazeassistError(
        f"unknown gaze_source {gaze_source!r}: use 'auto', 'recorded', 'offline' or one of {[p.stem for p in offline]}",
        file=folder,
    )
