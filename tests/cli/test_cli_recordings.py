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


def write_harmonic(root: Path, *, consistent: bool = True) -> Path:
    """A minimal HARMONIC run whose fork-tip positions come from the Mico forward kinematics."""
    import numpy as np

    from gazeassist.sim.mico import READY_Q_RAD, tool_pose_fk

    run = root / "p100" / "run" / "000"
    text = run / "text_data"
    text.mkdir(parents=True)
    (text / "ada_joy.csv").write_text("timestamp,axes_x,axes_y,axes_z,buttons_0,buttons_1\n0.0,0.1,0.2,0,0,0\n0.1,0.0,0.3,0,0,0\n")
    jl = ["timestamp," + ",".join(f"mico_joint_{k}_pos" for k in range(1, 7))]
    pl = ["timestamp,mico_link_base_x,mico_link_base_y,mico_link_base_z,mico_fork_tip_x,mico_fork_tip_y,mico_fork_tip_z"]
    for i in range(5):
        q = READY_Q_RAD + np.deg2rad([5.0 * i, -3.0 * i, 4.0 * i, 10.0 * i, -8.0 * i, 6.0 * i])
        p, _ = tool_pose_fk(q)
        if not consistent:
            p = p + np.array([0.3, 0.0, 0.0])
        jl.append(f"{0.1 * i}," + ",".join(repr(float(v)) for v in q))
        pl.append(f"{0.1 * i},0,0,0," + ",".join(repr(float(v)) for v in p))
    (text / "joint_positions.csv").write_text("\n".join(jl) + "\n")
    (text / "robot_position.csv").write_text("\n".join(pl) + "\n")
    return run


@pytest.mark.filterwarnings("ignore::gazeassist.base.errors.DataWarning")
def test_convert_harmonic_fills_orientation_from_fk_when_positions_agree(tmp_path):
    from scipy.spatial.transform import Rotation

    from gazeassist.io.canonical import read_robot
    from gazeassist.sim.mico import tool_pose_fk

    run = write_harmonic(tmp_path / "h")
    res = runner.invoke(app, ["convert", str(run), "-o", str(tmp_path / "out")])
    assert res.exit_code == 0, res.output
    assert "forward kinematics" in res.output
    robot = read_robot(tmp_path / "out" / "robot.csv")
    _, R = tool_pose_fk(robot.q_rad[3])
    assert (Rotation.from_quat(robot.ee_quat_xyzw[3]).inv() * R).magnitude() < 1e-9
    assert robot.extra["fk_tip_error_m"].max() < 1e-9
    # Positions from another frame: no orientation is invented.
    run2 = write_harmonic(tmp_path / "h2", consistent=False)
    res = runner.invoke(app, ["convert", str(run2), "-o", str(tmp_path / "out2")])
    assert res.exit_code == 0 and "left empty" in res.output


def test_convert_all_walks_a_dataset_and_reports_failures(tmp_path):
    root = tmp_path / "harmonic"
    write_harmonic(root)  # p100/run/000
    run2 = write_harmonic(tmp_path / "tmp2")
    target = root / "p101" / "run" / "003"
    target.parent.mkdir(parents=True)
    run2.rename(target)
    (target / "text_data" / "joint_positions.csv").write_text("timestamp,mico_joint_1_pos\n0,1\n")  # broken
    write_neon(root / "extra" / "neon")
    out = tmp_path / "out"
    res = runner.invoke(app, ["convert", str(root), "-o", str(out), "--all"])
    assert res.exit_code == 0, res.output
    assert "converted 2 of 3 recordings" in res.output and "failed p101" in res.output and "mico_joint_2_pos" in res.output
    assert (out / "p100" / "run" / "000" / "robot.csv").is_file()
    assert (out / "p100" / "run" / "000" / "warnings.txt").read_text().strip()
    assert (out / "extra" / "neon" / "gaze.csv").is_file()


def _user_error(capsys, argv, *needles):
    """Run the real entry point: exit 2 and exactly one 'error:' line holding ``needles``."""
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, err
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def _pupil_fixtures():
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "io"))
    import test_pupil_recording as tpr  # the io tests' writers of Pupil's on-disk layout

    return tpr


@pytest.mark.filterwarnings("ignore::gazeassist.base.errors.DataWarning")
def test_gaze_source_on_info_convert_and_detect(tmp_path):
    tpr = _pupil_fixtures()
    rec = tpr.write_recording(tmp_path / "rec")  # 30 recorded gaze datums
    tpr.write_mappers(rec, [("aaa111", "Default Gaze Mapper", False, 10), ("bbb222", "Recalibrated", True, 20)])
    res = runner.invoke(app, ["info", str(rec), "--json"])
    s = json.loads(res.output)
    assert s["n_samples"] == 20 and s["gaze_source"].startswith("Recalibrated")
    assert s["gaze_sources_available"] == "recorded, Default Gaze Mapper, Recalibrated"
    res = runner.invoke(app, ["info", str(rec), "--json", "--gaze-source", "Default Gaze Mapper"])
    assert json.loads(res.output)["n_samples"] == 10
    out = tmp_path / "conv"
    res = runner.invoke(app, ["convert", str(rec), "-o", str(out), "--gaze-source", "recorded"])
    assert res.exit_code == 0, res.output
    assert len(read_gaze(out / "gaze.csv")) == 30
    assert json.loads((out / "recording.json").read_text())["meta"]["gaze_source"].startswith("recorded: chosen")
    res = runner.invoke(app, ["detect", str(rec), "-o", str(tmp_path / "fx.csv"), "--gaze-source", "recorded", "--method", "ivt"])
    assert res.exit_code == 0, res.output
    assert "30 samples of pupil_recording, gaze source recorded" in res.output


def test_cli_user_errors_for_recordings(tmp_path, capsys):
    src = write_neon(tmp_path / "neon")
    _user_error(capsys, ["info", str(src), "--gap-s", "-1"], "--gap-s -1: not in the allowed range 0 < x <= 3600")
    _user_error(capsys, ["info", str(src), "--camera", str(src)], "is a folder, not a camera file", "scene_camera.json: pass that file")
    _user_error(capsys, ["convert", str(src), "-o", str(tmp_path / "o"), "--camera", str(tmp_path)], "is a folder, not a camera file")
    _user_error(capsys, ["detect", str(src), "-o", str(tmp_path / "f.csv"), "--camera", str(src)], "is a folder, not a camera file")
    (tmp_path / "a_file").write_text("x")
    _user_error(capsys, ["convert", str(src), "-o", str(tmp_path / "a_file")], "-o/--out is a file, not a folder")
    _user_error(capsys, ["info", str(src), "--gaze-source", "recorded"], "--gaze-source applies to Pupil recording folders")
    assert not (tmp_path / "o").exists()


def test_version_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code in (0, None)
    from gazeassist import __version__

    assert capsys.readouterr().out.strip() == f"gazeassist {__version__}"


def test_info_reads_a_trial_folder_written_by_simulate(tmp_path):
    trial = tmp_path / "trial"
    res = runner.invoke(app, ["simulate", "--scenario", "default", "--user", "1", "--seed", "4", "-o", str(trial)])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["info", str(trial), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["format"] == "canonical_folder" and s["rate_hz"] == pytest.approx(120.0, rel=1e-3)
    assert s["n_samples"] == len(read_gaze(trial / "gaze.csv")) and s["n_keypoints"] > 0 and s["n_joystick"] > 0
    assert s["camera"].startswith("1280x720")
    res = runner.invoke(app, ["detect", str(trial), "-o", str(tmp_path / "fx.csv")])  # its camera.json comes along
    assert res.exit_code == 0, res.output


def test_info_reads_a_canonical_folder(tmp_path):
    import numpy as np

    from gazeassist.base import CameraModel, GazeSamples
    from gazeassist.io import save_camera, write_gaze, write_keypoints
    from gazeassist.base.types import KeypointTracks

    folder = tmp_path / "canon"
    t = np.arange(240) / 120.0
    write_gaze(GazeSamples(t, 640 + 0 * t, 360 + 0 * t, np.ones_like(t)), folder / "gaze.csv")
    save_camera(CameraModel.pinhole(1280, 720, 830.0), folder / "camera.json")
    write_keypoints(KeypointTracks(t[:10], np.array(["fork"] * 10, dtype=object), 600 + 0 * t[:10], 300 + 0 * t[:10]), folder / "keypoints.csv")
    (folder / "trial.json").write_text(json.dumps({"seed": 4}))
    res = runner.invoke(app, ["info", str(folder), "--json"])
    assert res.exit_code == 0, res.output
    s = json.loads(res.output)
    assert s["format"] == "canonical_folder" and s["n_samples"] == 240 and s["n_keypoints"] == 10 and s["camera"].startswith("1280x720")


def test_help_lists_every_registered_format():
    from gazeassist.cli.recordings import FORMAT_NAMES
    from gazeassist.io.formats import FORMATS

    assert list(FORMAT_NAMES) == list(FORMATS)
