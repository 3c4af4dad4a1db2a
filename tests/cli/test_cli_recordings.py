"""``gazeassist info`` and ``gazeassist convert`` end to end on files written here."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from gazeassist.cli import main
from gazeassist.cli._app import app
from gazeassist.io.canonical import read_gaze

runner = CliRunner()


def write_neon(folder: Path, n: int = 50) -> Path:
    folder.mkdir(parents=True)
    t0 = 1_700_000_000_000_000_000
    rows = ["section id,recording id,timestamp [ns],gaze x [px],gaze y [px],worn,fixation id,blink id,azimuth [deg],elevation [deg]"]
    for i in range(n):
        if i == 30:
            continue  # a 10 ms hole: not a gap at --gap-s 0.1, one at 0.005
        rows.append(f"s,r,{t0 + i * 5_000_000},{800 + i},{600},1,,,0.0,0.0")
    (folder / "gaze.csv").write_text("\n".join(rows) + "\n")
    (folder / "scene_camera.json").write_text(json.dumps({"camera_matrix": [[886.0, 0, 800], [0, 886.0, 600], [0, 0, 1]], "distortion_coefficients": [[0, 0, 0, 0, 0, 0, 0, 0]], "serial_number": "x"}))
    return folder


def test_info_json(tmp_path):
    src = write_neon(tmp_path / "neon")
    res = runner.invoke(app, ["info", str(src), "--json", "--gap-s", "0.008"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["format"] == "neon_export" and s["n_samples"] == 49 and s["n_gaps"] == 1
    assert s["rate_hz"] == pytest.approx(200.0, rel=1e-4) and s["camera"].startswith("1600x1200 radial")


def test_info_table_and_convert(tmp_path):
    src = write_neon(tmp_path / "neon")
    res = runner.invoke(app, ["info", str(src)])
    assert res.exit_code == 0 and "rate_hz" in res.output and "neon_export" in res.output
    out = tmp_path / "out"
    res = runner.invoke(app, ["convert", str(src), "-o", str(out), "--as", "parquet"])
    assert res.exit_code == 0, res.output
    g = read_gaze(out / "gaze.parquet")
    assert len(g) == 49 and (out / "camera.json").is_file() and (out / "recording.json").is_file()


def test_errors_exit_2_with_the_file_named(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["info", str(tmp_path / "missing")])
    assert exc.value.code == 2
    assert "missing" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["convert", str(write_neon(tmp_path / "neon")), "-o", str(tmp_path / "o"), "--as", "xlsx"])
    assert exc.value.code == 2
