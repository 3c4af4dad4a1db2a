"""World video frames and timestamps (Pupil .npy, canonical CSV, Neon ns CSV)."""

from __future__ import annotations

import cv2
import numpy as np
import pandas as pd
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.io.video import VideoFrames, read_world_timestamps


@pytest.fixture
def video(tmp_path):
    path = tmp_path / "world.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    for k in range(5):
        w.write(np.full((48, 64, 3), 40 * k, np.uint8))
    w.release()
    return path


def test_timestamps_from_each_format(tmp_path):
    np.save(tmp_path / "a.npy", np.array([10.0, 10.1, 10.2]))
    np.testing.assert_allclose(read_world_timestamps(tmp_path / "a.npy"), [10.0, 10.1, 10.2])
    pd.DataFrame({"timestamp_s": [0.0, 0.5]}).to_csv(tmp_path / "b.csv", index=False)
    np.testing.assert_allclose(read_world_timestamps(tmp_path / "b.csv"), [0.0, 0.5])
    pd.DataFrame({"timestamp [ns]": [1_700_000_000_000_000_000, 1_700_000_000_050_000_000]}).to_csv(tmp_path / "c.csv", index=False)
    np.testing.assert_allclose(read_world_timestamps(tmp_path / "c.csv"), [0.0, 0.05])


def test_bad_timestamps_name_the_row(tmp_path):
    pd.DataFrame({"timestamp_s": [0.0, 0.5, 0.2]}).to_csv(tmp_path / "b.csv", index=False)
    with pytest.raises(GazeassistError) as info:
        read_world_timestamps(tmp_path / "b.csv")
    assert info.value.row == 3
    pd.DataFrame({"time": [0.0]}).to_csv(tmp_path / "d.csv", index=False)
    with pytest.raises(GazeassistError, match="timestamp_s"):
        read_world_timestamps(tmp_path / "d.csv")


def test_frames_take_the_timestamps_beside_the_video(video):
    pd.DataFrame({"timestamp_s": [1.0, 1.2, 1.4, 1.6]}).to_csv(video.parent / "world_timestamps.csv", index=False)
    frames = VideoFrames(video)
    got = list(frames)
    assert [t for t, _ in got] == [1.0, 1.2, 1.4, 1.6]
    assert frames.n_frames_without_timestamp == 1  # the fifth frame has no time: counted, not returned
    assert got[2][1].shape == (48, 64, 3) and abs(int(got[2][1].mean()) - 80) < 10


def test_frames_fall_back_to_fps(video):
    frames = VideoFrames(video)
    assert [round(t, 6) for t, _ in frames] == [0.0, 0.1, 0.2, 0.3, 0.4]


def test_missing_video_is_a_user_error(tmp_path):
    with pytest.raises(GazeassistError, match="not found"):
        VideoFrames(tmp_path / "nope.mp4")
