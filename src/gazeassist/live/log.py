"""Append-only, flushed logs of a live session.

Files in the log folder, opened for appending (a restarted session adds to them):

- ``samples.csv``: every message received that decoded to a gaze datum, one line each:
  ``recv_time_s, timestamp_s, topic, x_px, y_px, confidence, norm_x, norm_y, status``
  with ``status`` = ``ok`` (fed to the pipeline), ``duplicate`` or ``out_of_order``;
- ``outputs.jsonl``: every pipeline output (one JSON object a line: ``recv_time_s``,
  ``stage``, ``kind`` and the stage's fields);
- ``pupil.csv`` (when ``pupil.`` topics are subscribed): eye-camera data, one row per
  datum (not fed to the gaze pipeline);
- ``joystick.csv`` (when a joystick is attached): ``timestamp_s, axis_0, axis_1, mode,
  buttons``, readable by :func:`gazeassist.io.read_joystick`;
- ``events.jsonl``: connection events (connected, stale, fresh, disconnected, reconnect
  attempts, clock offset) and every malformed message with its reason and raw bytes (hex).

Each line is written through to the operating system as it is produced (line-buffered
text), so a killed process loses nothing already received; a power cut may lose what the
OS had not yet written, up to its own flush interval. ``fsync_interval_s`` adds an
explicit ``os.fsync`` at most that often for machines where that matters.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from gazeassist.live.protocol import LiveSample

PUPIL_COLUMNS = ("recv_time_s", "timestamp_s", "topic", "eye_id", "method", "confidence", "norm_x", "norm_y", "diameter_px", "diameter_3d_mm")
SAMPLE_COLUMNS = ("recv_time_s", "timestamp_s", "topic", "x_px", "y_px", "confidence", "norm_x", "norm_y", "status")


def _num(v: float) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else repr(float(v))


class LiveLog:
    """The log folder of one live session (created if missing).

    Parameters
    ----------
    folder: where ``samples.csv``, ``outputs.jsonl`` and ``events.jsonl`` go.
    fsync_interval_s: also ``fsync`` the files at most this often (``None``: never).
    """

    def __init__(self, folder: str | Path, *, fsync_interval_s: float | None = None) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.samples_path = self.folder / "samples.csv"
        self.outputs_path = self.folder / "outputs.jsonl"
        self.events_path = self.folder / "events.jsonl"
        new = not self.samples_path.exists() or self.samples_path.stat().st_size == 0
        self._samples = open(self.samples_path, "a", buffering=1, encoding="utf-8", newline="\n")
        if new:
            self._samples.write(",".join(SAMPLE_COLUMNS) + "\n")
        self._outputs = open(self.outputs_path, "a", buffering=1, encoding="utf-8", newline="\n")
        self._events = open(self.events_path, "a", buffering=1, encoding="utf-8", newline="\n")
        self.fsync_interval_s = fsync_interval_s
        self._last_fsync = time.monotonic()
        self.n_samples = 0
        self.n_outputs = 0
        self.n_events = 0
        self.n_joystick = 0
        self._joystick = None
        self.n_pupil = 0
        self._pupil = None

    def sample(self, s: LiveSample, status: str) -> None:
        """Log one received datum with its handling status."""
        topic = s.topic.replace(",", ";")
        self._samples.write(
            f"{s.recv_time_s!r},{s.timestamp_s!r},{topic},{_num(s.x_px)},{_num(s.y_px)},{s.confidence!r},{_num(s.norm_x)},{_num(s.norm_y)},{status}\n"
        )
        self.n_samples += 1
        self._maybe_fsync()

    def output(self, stage: str, kind: str, recv_time_s: float, fields: dict) -> None:
        """Log one pipeline output."""
        self._outputs.write(json.dumps({"recv_time_s": recv_time_s, "stage": stage, "kind": kind, **_jsonable(fields)}) + "\n")
        self.n_outputs += 1
        self._maybe_fsync()

    def pupil(self, row: dict) -> None:
        """Log one pupil (eye-camera) datum to ``pupil.csv``."""
        if self._pupil is None:
            path = self.folder / "pupil.csv"
            new = not path.exists() or path.stat().st_size == 0
            self._pupil = open(path, "a", buffering=1, encoding="utf-8", newline="\n")
            if new:
                self._pupil.write(",".join(PUPIL_COLUMNS) + "\n")
        vals = []
        for c in PUPIL_COLUMNS:
            v = row.get(c, "")
            vals.append(_num(v) if isinstance(v, float) else str(v).replace(",", ";"))
        self._pupil.write(",".join(vals) + "\n")
        self.n_pupil += 1

    def joystick(self, state) -> None:
        """Log one joystick state to ``joystick.csv`` (canonical joystick columns; wall-clock
        ``timestamp_s``, as ``recv_time_s`` in ``samples.csv``)."""
        if self._joystick is None:
            path = self.folder / "joystick.csv"
            new = not path.exists() or path.stat().st_size == 0
            self._joystick = open(path, "a", buffering=1, encoding="utf-8", newline="\n")
            if new:
                self._joystick.write("timestamp_s,axis_0,axis_1,mode,buttons\n")
        buttons = " ".join(str(b) for b in state.buttons)
        self._joystick.write(f"{state.time_s!r},{state.axis_0!r},{state.axis_1!r},{state.mode},{buttons}\n")
        self.n_joystick += 1

    def event(self, kind: str, **fields) -> None:
        """Log a connection or fault event (``time_s`` is added)."""
        self._events.write(json.dumps({"time_s": time.time(), "event": kind, **_jsonable(fields)}) + "\n")
        self.n_events += 1

    def _maybe_fsync(self) -> None:
        if self.fsync_interval_s is None:
            return
        now = time.monotonic()
        if now - self._last_fsync >= self.fsync_interval_s:
            for fh in (self._samples, self._outputs, self._events):
                fh.flush()
                os.fsync(fh.fileno())
            self._last_fsync = now

    def close(self) -> None:
        for fh in (self._samples, self._outputs, self._events, self._joystick, self._pupil):
            if fh is None:
                continue
            if not fh.closed:
                fh.close()

    def __enter__(self) -> "LiveLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if hasattr(v, "tolist"):
        return _jsonable(v.tolist())
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)


def read_samples_log(path: str | Path):
    """Read ``samples.csv`` back as a DataFrame (a torn last line from a kill is dropped
    with a :class:`~gazeassist.base.errors.DataWarning`)."""
    import warnings

    import pandas as pd

    from gazeassist.base.errors import DataWarning

    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        cut = text.rfind("\n") + 1
        warnings.warn(f"{path}: last line is incomplete (process killed mid-write); ignored", DataWarning, stacklevel=2)
        text = text[:cut]
    from io import StringIO

    return pd.read_csv(StringIO(text), dtype={"topic": str, "status": str})
