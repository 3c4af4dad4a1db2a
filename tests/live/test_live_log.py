"""The live log survives write failures: nothing handed to it is lost while the process lives."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gazeassist.live.log import LiveLog, read_samples_log
from gazeassist.live.protocol import LiveSample


def _sample(i: int) -> LiveSample:
    return LiveSample(100.0 + i / 200, 640.0 + i, 360.0, 0.9, "gaze.3d.01.", 1.7e9 + i, float(i), 0.5, 0.5)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux) to make writes fail")
def test_samples_written_while_the_disk_is_full_arrive_once_it_is_back(tmp_path):
    log = LiveLog(tmp_path)
    for i in range(3):
        log.sample(_sample(i), "ok")
    # The disk fills up: every write fails with ENOSPC (a real failing file, not a mock).
    os.remove(log.samples_path)
    os.symlink("/dev/full", log.samples_path)
    log._samples._close_fd()  # as after a remount: the next write opens the path again
    for i in range(3, 8):
        log.sample(_sample(i), "ok")  # must not raise into the live loop
    assert log.n_write_errors == 5 and log.n_pending == 6  # the five lines and the header of the file to come
    # Space is back (here: the path is a plain file again, holding what was written before).
    os.remove(log.samples_path)
    log.samples_path.write_text("")
    log.sample(_sample(8), "ok")
    log.close()
    assert log.n_pending == 0
    df = read_samples_log(log.samples_path)
    # The three lines written before the failure went to the old file; the new one has the
    # header again and every line from the failure on, in order.
    assert df["timestamp_s"].tolist() == [100.0 + i / 200 for i in range(3, 9)]


def test_header_is_written_at_once_and_odd_topics_stay_one_cell(tmp_path):
    log = LiveLog(tmp_path)
    assert read_samples_log(log.samples_path).empty  # an idle log is already a readable table
    s = _sample(0)
    log.sample(LiveSample(s.timestamp_s, s.x_px, s.y_px, s.confidence, "gaze.\r\n3d,0.", s.recv_time_s, s.recv_perf_s, s.norm_x, s.norm_y), "ok")
    log.pupil({"recv_time_s": 1.0, "timestamp_s": 2.0, "topic": "pupil.0.3d", "method": "2d\nc++, fast"})
    log.close()
    df = read_samples_log(log.samples_path)
    assert len(df) == 1 and df["topic"][0] == "gaze.  3d;0."
    lines = (tmp_path / "pupil.csv").read_text().splitlines()
    assert len(lines) == 2 and lines[1].split(",")[4] == "2d c++; fast"
