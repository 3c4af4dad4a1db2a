"""``gazeassist live`` against a loopback Pupil server (in-process and as a killed subprocess), and ``bench live``."""

from __future__ import annotations

import json
import os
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
from gazeassist.live.log import read_samples_log
from gazeassist.live.loopback import LoopbackPupilServer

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


def test_live_against_a_tracker_with_keypoints_labels(tmp_path):
    kp = tmp_path / "kp.csv"
    pd.DataFrame({"timestamp_s": [0.0, 0.0], "name": ["left", "right"], "x_px": [400.0, 900.0], "y_px": [360.0, 360.0]}).to_csv(kp, index=False)
    with LoopbackPupilServer(rate_hz=150) as server:
        res = runner.invoke(app, ["live", "--pupil", f"127.0.0.1:{server.remote_port}", "--duration-s", "2.0", "--calibration-s", "0.5", "--keypoints", str(kp), "--log", str(tmp_path / "log")])
    assert res.exit_code == 0, res.output
    outputs = [json.loads(line) for line in (tmp_path / "log" / "outputs.jsonl").read_text().splitlines()]
    labels = [o for o in outputs if o["kind"] == "label"]
    assert labels and all(o["label"] in ("left", "right") and abs(o["p_left"] + o["p_right"] - 1) < 1e-6 for o in labels)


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
    res = runner.invoke(app, ["bench", "live", "--seconds", "0.6", "--rounds", "1", "--server", "thread", "--no-labeler"])
    assert res.exit_code == 0, res.output
    assert "baseline" in res.output and "pipeline" in res.output and "p99" in res.output and "5 ms target" in res.output


def test_live_bad_address_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["live", "--pupil", "localhost:notaport", "--log", str(tmp_path / "log")])
    assert exc.value.code == 2 and "port" in capsys.readouterr().err


def test_live_neon_without_the_optional_package_exits_2(tmp_path, capsys):
    try:
        import pupil_labs.realtime_api  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("pupil-labs-realtime-api is installed")
    with pytest.raises(SystemExit) as exc:
        main(["live", "--neon", "127.0.0.1", "--log", str(tmp_path / "log"), "--duration-s", "0.1"])
    assert exc.value.code == 2 and "pupil-labs-realtime-api" in capsys.readouterr().err


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs POSIX FIFOs")
def test_live_logs_a_joystick(tmp_path):
    import threading

    from gazeassist.io.canonical import read_joystick
    from gazeassist.live.joystick import JS_AXIS, js_event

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
