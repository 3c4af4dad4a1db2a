"""``gazeassist live`` against a loopback Pupil server (in-process and as a killed subprocess), and ``bench live``."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from gazeassist.cli import main
from gazeassist.cli._app import app
from gazeassist.live.runtime.log import read_samples_log
from gazeassist.live.sources.loopback import LoopbackPupilServer

runner = CliRunner()


def test_live_with_builtin_loopback_detects_fixations(tmp_path):
    log = tmp_path / "log"
    res = runner.invoke(app, ["live", "--loopback", "--duration-s", "2.5", "--calibration-s", "0.5", "--log", str(log)])
    assert res.exit_code == 0, res.output
    assert "received" in res.output
    samples = read_samples_log(log / "samples.csv")
    assert len(samples) > 200 and set(samples["status"]) == {"ok"}
    outputs = [json.loads(line) for line in (log / "outputs.jsonl").read_text().splitlines()]
    kinds = [o["kind"] for o in outputs]
    assert kinds.count("calibrated") == 1 and kinds.count("fixation") >= 3
    # live detects with the method detect/demo/study default to, fitted on live gaze
    assert next(o for o in outputs if o["kind"] == "calibrated")["method"] == "ibmm"


def test_live_against_a_tracker_with_keypoints_labels(tmp_path):
    kp = tmp_path / "kp.csv"
    pd.DataFrame({"timestamp_s": [0.0, 0.0], "name": ["left", "right"], "x_px": [400.0, 900.0], "y_px": [360.0, 360.0]}).to_csv(kp, index=False)
    with LoopbackPupilServer(rate_hz=150) as server:
        res = runner.invoke(app, ["live", "--pupil", f"127.0.0.1:{server.remote_port}", "--duration-s", "2.0", "--calibration-s", "0.5", "--keypoints", str(kp), "--log", str(tmp_path / "log")])
    assert res.exit_code == 0, res.output
    outputs = [json.loads(line) for line in (tmp_path / "log" / "outputs.jsonl").read_text().splitlines()]
    labels = [o for o in outputs if o["kind"] == "label"]
    # The default streaming labeler (HMM) has a 'none' state: the loopback gaze wanders far
    # from the two static targets, so many fixations are 'none', and p_left + p_right =
    # 1 − p(none).
    assert labels and all(o["label"] in ("left", "right", "none") and o["p_left"] + o["p_right"] <= 1 + 1e-9 for o in labels)


def test_killed_live_process_loses_at_most_the_last_second(tmp_path):
    log = tmp_path / "log"
    with LoopbackPupilServer(rate_hz=200) as server:
        proc = subprocess.Popen(
            [sys.executable, "-m", "gazeassist", "live", "--pupil", f"127.0.0.1:{server.remote_port}", "--log", str(log)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )
        try:
            deadline = time.time() + 40
            path = log / "samples.csv"
            while time.time() < deadline:
                if path.exists() and path.stat().st_size > 200 * 60:
                    break
                time.sleep(0.05)
            else:
                pytest.fail("live process logged nothing within 40 s")
            time.sleep(0.5)
            kill_time = time.time()
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
        published = set(server.published_timestamps().tolist())
    samples = read_samples_log(log / "samples.csv")
    assert len(samples) > 100
    assert set(samples["timestamp_s"]).issubset(published)
    assert samples["recv_time_s"].max() >= kill_time - 1.0  # at most the last second lost
    # Everything published between the first logged sample and a second before the kill is there.
    t0 = samples["timestamp_s"].min()
    pub = np.array(sorted(published))
    lag = kill_time - samples["recv_time_s"].max()
    expected = pub[(pub >= t0) & (pub <= samples["timestamp_s"].max())]
    assert len(samples) == len(expected)
    assert lag < 1.0


def test_bench_live_prints_table_with_baseline():
    res = runner.invoke(app, ["bench", "live", "--duration-s", "0.6", "--rounds", "1", "--server", "thread", "--no-labeler"])
    assert res.exit_code == 0, res.output
    assert "baseline" in res.output and "pipeline" in res.output and "p99" in res.output and "5 ms target" in res.output


def test_live_bad_address_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["live", "--pupil", "localhost:notaport", "--log", str(tmp_path / "log")])
    assert exc.value.code == 2 and "port" in capsys.readouterr().err


def test_live_neon_without_the_optional_package_exits_2(tmp_path, capsys, monkeypatch):
    # the package made unimportable (a None in sys.modules stops an import): runs with or without the extra
    for name in ("pupil_labs", "pupil_labs.realtime_api", "pupil_labs.realtime_api.simple"):
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(SystemExit) as exc:
        main(["live", "--neon", "127.0.0.1", "--log", str(tmp_path / "log"), "--duration-s", "0.1"])
    assert exc.value.code == 2 and "pupil-labs-realtime-api" in capsys.readouterr().err


def test_a_neon_address_is_host_and_port_with_8080_by_default():
    from gazeassist.base.errors import GazeassistError
    from gazeassist.cli.live import _neon_address

    assert _neon_address("192.168.1.20") == ("192.168.1.20", 8080)
    assert _neon_address("neon.local:9090") == ("neon.local", 9090)
    with pytest.raises(GazeassistError, match="bad Neon address 'neon.local:x'"):
        _neon_address("neon.local:x")


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")
def test_live_logs_a_joystick(tmp_path):
    import threading

    from gazeassist.io.canonical import read_joystick
    from gazeassist.live.sources.joystick import JS_AXIS, js_event

    fifo = tmp_path / "js0"
    os.mkfifo(fifo)

    def write():
        with open(fifo, "wb", buffering=0) as fh:
            for i in range(5):
                fh.write(js_event(-6000 * i, JS_AXIS, 1))
                time.sleep(0.05)

    threading.Thread(target=write, daemon=True).start()
    res = runner.invoke(app, ["live", "--loopback", "--duration-s", "1.0", "--joystick", str(fifo), "--log", str(tmp_path / "log")])
    assert res.exit_code == 0, res.output
    j = read_joystick(tmp_path / "log" / "joystick.csv")
    assert len(j) == 5 and j.axis_1[-1] == pytest.approx(24000 / 32767)


def _real_status(tmp_path) -> dict:
    """The status dict of a real (unconnected) LiveSession, so the formatter is tested on
    the keys LiveSession.status() actually has."""
    from gazeassist.live import LiveLog, LiveSession, Pipeline, PupilRemote

    session = LiveSession(PupilRemote("127.0.0.1", 9), Pipeline([]), LiveLog(tmp_path / "status_log"))
    try:
        return session.status()
    finally:
        session.close()


def test_status_line_shows_each_fault_counter_only_when_non_zero(tmp_path):
    from gazeassist.cli.live import STATUS_FAULTS, format_status

    d = _real_status(tmp_path)
    assert {k for k, _ in STATUS_FAULTS} <= set(d)  # every counter shown is one the session has
    quiet = format_status(d, 0)
    assert quiet.startswith("reconnecting STALE | samples 0 ok 0 | fixations 0")
    for _, label in STATUS_FAULTS:
        assert f" {label} " not in quiet
    d.update(duplicates=2, out_of_order=3, malformed=4, clock_resets=1, stage_errors=5, callback_errors=6, log_write_errors=7, log_pending=8, log_dropped=9)
    line = format_status(d, 4)
    assert (
        "| dup 2 ooo 3 bad 4 clock resets 1 stage errors 5 callback errors 6 log write errors 7 log pending 8 log dropped 9 | fixations 4" in line
    )
    d.update(duplicates=0, out_of_order=0, malformed=0, clock_resets=0, stage_errors=0, callback_errors=0, log_write_errors=0, log_pending=0)
    assert "| samples 0 ok 0 | log dropped 9 | fixations 4" in format_status(d, 4)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full (Linux) to make writes fail")
def test_live_on_a_full_disk_shows_log_faults_and_bounds_the_backlog(tmp_path):
    log = tmp_path / "log"
    log.mkdir()
    os.symlink("/dev/full", log / "samples.csv")  # every sample write fails with ENOSPC
    res = runner.invoke(app, ["live", "--loopback", "--duration-s", "1.0", "--calibration-s", "0.3", "--log", str(log), "--log-backlog-mb", "0.002"])
    assert res.exit_code == 0, res.output
    out = " ".join(res.output.split())  # rich wraps long lines
    # The status line shows the faults from the start (the header could not be written).
    assert re.search(r"(connected|reconnecting) (STALE|fresh) \| samples \d+ ok \d+ \| log write errors [1-9]\d* log pending [1-9]\d*", out)
    events = [json.loads(line) for line in (log / "events.jsonl").read_text().splitlines()]
    closed = [e for e in events if e["event"] == "closed"][0]
    received = closed["received"]
    assert received > 50
    # A 2 kB backlog holds a few lines; the rest were dropped and counted, none silently.
    assert closed["log_dropped"] > 0 and closed["log_dropped"] < received
    assert f"log dropped {closed['log_dropped']}" in out
    never_written = int(out.split("log lines never written ")[1].split()[0])
    assert closed["log_dropped"] + never_written == received + 1  # every sample line and the header
    assert not any(e["event"] == "log_lines_dropped" for e in events)  # the disk never came back


def test_live_rejects_a_non_positive_log_backlog(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["live", "--loopback", "--log", str(tmp_path / "log"), "--log-backlog-mb", "0"])
    assert exc.value.code == 2 and "log-backlog-mb" in capsys.readouterr().err


def test_live_world_frames_with_loopback_counts_them_and_logs_no_world_frame_as_gaze(tmp_path):
    log = tmp_path / "log"
    res = runner.invoke(app, ["live", "--loopback", "--world-frames", "--duration-s", "2.0", "--calibration-s", "0.5", "--log", str(log)])
    assert res.exit_code == 0, res.output
    n = int(re.search(r"world frames: (\d+) received", res.output).group(1))
    assert n >= 3  # 10 Hz synthetic world frames from the loopback
    samples = read_samples_log(log / "samples.csv")
    assert set(samples["topic"]) == {"gaze.3d.01."} and set(samples["status"]) == {"ok"}
    closed = [e for e in map(json.loads, (log / "events.jsonl").read_text().splitlines()) if e["event"] == "closed"][-1]
    assert closed["world_frames"] == n and closed["malformed"] == 0


def test_live_help_explains_world_frames():
    res = runner.invoke(app, ["live", "--help"], env={"COLUMNS": "200"})
    assert res.exit_code == 0 and "--world-frames" in res.output and "Frame Publisher" in res.output
