"""World-camera video: frames through OpenCV and their timestamps.

Timestamps come, in this order of preference, from a file given by the user: Pupil's
``world_timestamps.npy`` (seconds, the recording's clock), a CSV with ``timestamp_s``
(what the simulator writes) or Neon's ``world_timestamps.csv`` (``timestamp [ns]``); else
from a ``world_timestamps.*`` file beside the video; else frame index / the container's fps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
import pandas as pd

from gazeassist.base.errors import GazeassistError


def read_world_timestamps(path: str | Path) -> np.ndarray:
    """(n,) frame times, s, from a Pupil ``.npy``, a ``timestamp_s`` CSV or a Neon ``timestamp [ns]`` CSV."""
    path = Path(path)
    if not path.exists():
        raise GazeassistError("file not found", file=path)
    if path.suffix == ".npy":
        t = np.asarray(np.load(path), dtype=np.float64).reshape(-1)
    else:
        df = pd.read_csv(path)
        if "timestamp_s" in df.columns:
            t = df["timestamp_s"].to_numpy(dtype=np.float64)
        elif "timestamp [ns]" in df.columns:
            ns = df["timestamp [ns]"].to_numpy(dtype=np.int64)
            t = (ns - ns[0]) * 1e-9 if len(ns) else np.zeros(0)
        else:
            raise GazeassistError(
                f"no 'timestamp_s' or 'timestamp [ns]' column (columns: {', '.join(map(str, df.columns))})", file=path, column="timestamp_s"
            )
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise GazeassistError("timestamp is not a finite number", file=path, row=int(bad[0]) + 1, column="timestamp_s")
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        raise GazeassistError("timestamps go backwards", file=path, row=int(back[0]) + 2, column="timestamp_s")
    return t


def find_world_timestamps(video: str | Path) -> Path | None:
    """A timestamps file beside the video (``<stem>_timestamps.npy/.csv`` or ``world_timestamps.*``), or None."""
    video = Path(video)
    for name in (f"{video.stem}_timestamps.npy", f"{video.stem}_timestamps.csv", "world_timestamps.npy", "world_timestamps.csv"):
        cand = video.parent / name
        if cand.exists():
            return cand
    return None


class VideoFrames:
    """Frames of a video file (any container OpenCV reads), with their times.

    Parameters
    ----------
    path: the video.
    timestamps: a timestamps file (see the module docstring), an array of times (s), or
        None to look beside the video and fall back to frame index / fps.
    """

    def __init__(self, path: str | Path, timestamps: str | Path | np.ndarray | None = None) -> None:
        self.path = Path(path)
        if not self.path.exists():
            raise GazeassistError("video not found", file=self.path)
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise GazeassistError("OpenCV cannot open this video", file=self.path)
        self.fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        self.n_frames_reported = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
        self.width = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        self.height = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        cap.release()
        self.timestamps_source: str
        if timestamps is None:
            found = find_world_timestamps(self.path)
            timestamps = found
        if timestamps is None:
            self.timestamps_s = None
            self.timestamps_source = f"frame index / {self.fps:g} fps"
        elif isinstance(timestamps, (str, Path)):
            self.timestamps_s = read_world_timestamps(timestamps)
            self.timestamps_source = str(timestamps)
        else:
            self.timestamps_s = np.asarray(timestamps, dtype=np.float64)
            self.timestamps_source = "given"
        #: frames beyond the timestamps (not returned, counted)
        self.n_frames_without_timestamp = 0

    def __len__(self) -> int:
        if self.timestamps_s is not None:
            return len(self.timestamps_s) if self.n_frames_reported <= 0 else min(len(self.timestamps_s), self.n_frames_reported)
        return self.n_frames_reported

    def __iter__(self) -> Iterator[tuple[float, np.ndarray]]:
        cap = cv2.VideoCapture(str(self.path))
        try:
            i = 0
            while True:
                ok, frame = cap.read()
                if not ok:
                    break
                if self.timestamps_s is not None:
                    if i >= len(self.timestamps_s):
                        self.n_frames_without_timestamp += 1
                        i += 1
                        continue
                    t = float(self.timestamps_s[i])
                else:
                    if self.fps <= 0:
                        raise GazeassistError("the video reports no frame rate and no timestamps file was given", file=self.path)
                    t = i / self.fps
                yield t, frame
                i += 1
        finally:
            cap.release()
