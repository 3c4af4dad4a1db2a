"""HARMONIC run folders: text_data CSVs, YAML run info and morsels, processed tables."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gazeassist.base import DataWarning, GazeassistError
from gazeassist.io.harmonic import load_yaml, read_harmonic_run
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA

START = 1_520_000_000.25


def write_run(root: Path, *, relative: bool = True, with_mode: bool = True) -> Path:
    run = root / "p103" / "run" / "007"
    text = run / "text_data"
    text.mkdir(parents=True)
    (run / "stats").mkdir()
    (run / "processed").mkdir()
    # run_info.yaml as the dataset writes it: a list of [key, value] pairs (PyYAML block style)
    (run / "stats" / "run_info.yaml").write_text(
        f"- - start_time\n  - {START}\n- - end_time\n  - {START + 10.0}\n- - morsel\n  - morsel1  # chosen\n"
    )
    off = 0.0 if relative else START
    lines = ["timestamp,header_seq,axes_x,axes_y,axes_z,buttons_0,buttons_1,frame_id"]
    for i in range(5):
        lines.append(f"{off + 0.1 * i:.3f},{i},{0.2 * i:.1f},{-0.1 * i:.1f},0.0,0,{int(i == 3)},joy")
    (text / "ada_joy.csv").write_text("\n".join(lines) + "\n")
    if with_mode:
        (text / "input_info.csv").write_text(f"timestamp,control_mode,other\n{off + 0.0},0,a\n{off + 0.25},2,b\n")
    jcols = ",".join(f"mico_joint_{k}_{q}" for k in list(range(1, 7)) + ["finger_1", "finger_2"] for q in ("pos", "vel", "eff"))
    jl = ["timestamp," + jcols]
    pl = ["timestamp," + ",".join(f"{link}_{a}" for link in ("mico_link_base", "mico_link_hand", "mico_end_effector", "mico_fork_tip") for a in "xyz")]
    for i in range(4):
        t = off + 0.15 * i
        jl.append(f"{t:.3f}," + ",".join(f"{0.1 * k + 0.01 * i:.3f},0.0,0.0" for k in range(8)))
        pl.append(f"{t:.3f}," + ",".join(["0,0,0", "0.1,0.2,0.3", "0.2,0.3,0.4", f"{0.3 + 0.01 * i:.3f},0.4,0.5"]))
    (text / "joint_positions.csv").write_text("\n".join(jl) + "\n")
    (text / "robot_position.csv").write_text("\n".join(pl) + "\n")
    (text / "assistance_info.csv").write_text(f"timestamp,p_goal_0,p_goal_1,p_goal_2,assist_type\n{off + 0.1},0.2,0.5,0.3,blend\n{off + 0.2},0.1,0.8,0.1,blend\n")
    gl = ["timestamp,index,confidence,norm_pos_x,norm_pos_y,base_data,gaze_point_3d_x,gaze_point_3d_y,gaze_point_3d_z"]
    for i in range(6):
        gl.append(f"{off + 0.05 * i:.3f},{i},0.9,0.5,0.25,{i}-0 {i}-1,0,0,500")
    (text / "gaze_positions.csv").write_text("\n".join(gl) + "\n")
    (text / "pupil_eye0.csv").write_text(f"timestamp,confidence,diameter,circle_3d_normal_x,circle_3d_normal_y,circle_3d_normal_z,method\n{off + 0.01},0.9,40,0,0,-1,3d c++\n")
    (text / "pupil_eye1.csv").write_text(f"timestamp,confidence,diameter,circle_3d_normal_x,circle_3d_normal_y,circle_3d_normal_z,method\n{off + 0.02},0.8,41,0,0,-1,3d c++\n")
    (text / "morsel.yaml").write_text(
        "morsel0:\n- [1.0, 0.0, 0.0, 0.1]\n- [0.0, 1.0, 0.0, -0.3]\n- [0.0, 0.0, 1.0, 0.05]\n- [0.0, 0.0, 0.0, 1.0]\n"
        "morsel1:\n- - 0.0\n  - -1.0\n  - 0.0\n  - 0.2\n- - 1.0\n  - 0.0\n  - 0.0\n  - -0.35\n- - 0.0\n  - 0.0\n  - 1.0\n  - 0.05\n- - 0\n  - 0\n  - 0\n  - 1\n"
        "morsel2: null\nplate: 'x'\n"
    )
    (text / "control_mode.txt").write_text("shared_auton\n")
    (run / "processed" / "world_camera_pose.csv").write_text(f"timestamp,x,y,z,qx,qy,qz,qw\n{off + 0.1},0.5,0.1,0.6,0,0,0,1\n")
    (run / "processed" / "scene_keypoints.csv").write_text(f"timestamp,end_effector_x,end_effector_y,morsel0_x,morsel0_y\n{off + 0.0},100,200,300,400\n{off + 0.033},101,201,,\n")
    return run


@pytest.mark.parametrize("relative", [pytest.param(True, id="v0.5-relative"), pytest.param(False, id="absolute")])
def test_run_streams_on_one_clock(tmp_path, relative):
    run = write_run(tmp_path, relative=relative)
    with pytest.warns(DataWarning):
        rec = read_harmonic_run(run)
    assert rec.format == "harmonic" and rec.meta["start_time_s"] == START
    assert rec.meta["participant"] == "p103" and rec.meta["run_kind"] == "run" and rec.meta["control_mode"] == "shared_auton"
    np.testing.assert_allclose(rec.gaze.timestamp_s, 0.05 * np.arange(6), atol=1e-6)
    np.testing.assert_allclose(rec.joystick.timestamp_s, 0.1 * np.arange(5), atol=1e-6)
    np.testing.assert_allclose(rec.robot.timestamp_s, 0.15 * np.arange(4), atol=1e-6)


def test_joystick_robot_and_tables(tmp_path):
    run = write_run(tmp_path)
    with pytest.warns(DataWarning) as record:
        rec = read_harmonic_run(run)
    msgs = " | ".join(str(w.message) for w in record)
    assert "no end-effector orientation" in msgs and "Pupil Cam1 ID2" in msgs
    j = rec.joystick
    np.testing.assert_allclose(j.axis_0, [0, 0.2, 0.4, 0.6, 0.8])
    np.testing.assert_allclose(j.axis_1, [0, -0.1, -0.2, -0.3, -0.4])
    assert j.mode.tolist() == [0, 0, 0, 2, 2]  # mode switch at 0.25 s
    assert j.extra["buttons_1"].tolist() == [0, 0, 0, 1, 0]
    r = rec.robot
    np.testing.assert_allclose(r.q_rad[1], [0.01, 0.11, 0.21, 0.31, 0.41, 0.51])
    np.testing.assert_allclose(r.ee_pos_m[2], [0.32, 0.4, 0.5])  # the fork tip
    assert np.all(np.isnan(r.ee_quat_xyzw))
    assert r.extra["mico_link_hand_z_m"][0] == pytest.approx(0.3)
    gp = rec.tables["goal_probabilities"]
    assert gp[["p_goal_0", "p_goal_1", "p_goal_2"]].to_numpy().sum(axis=1) == pytest.approx([1, 1])
    assert gp["assist_type"].tolist() == ["blend", "blend"]
    m = rec.tables["morsels"].set_index("name")
    assert list(m.index) == ["morsel0", "morsel1"]  # null and non-morsel entries left out
    assert m.loc["morsel1", ["x_m", "y_m", "z_m"]].tolist() == pytest.approx([0.2, -0.35, 0.05])
    assert m.loc["morsel1", ["qz", "qw"]].tolist() == pytest.approx([np.sqrt(0.5), np.sqrt(0.5)])  # +90 deg about z
    assert rec.tables["world_camera_pose"]["x_m"].tolist() == [0.5]
    kp = rec.keypoints
    assert kp.names == ["end_effector", "morsel0"] and len(kp) == 3  # morsel0 not visible in frame 2
    assert set(rec.pupil["eye_id"]) == {0, 1} and "diameter_px" in rec.pupil.columns
    assert rec.gaze.x_px[0] == 640 and rec.gaze.y_px[0] == 540


@pytest.mark.filterwarnings("ignore:.*no end-effector orientation")
def test_missing_mode_column_warns_and_defaults_to_zero(tmp_path):
    run = write_run(tmp_path, with_mode=False)
    (run / "text_data" / "assistance_info.csv").unlink()
    with pytest.warns(DataWarning, match="joystick mode set to 0"):
        rec = read_harmonic_run(run, camera=PUPIL_CORE_DEFAULT_CAMERA)
    assert rec.joystick.mode.tolist() == [0] * 5


@pytest.mark.filterwarnings("ignore:.*no end-effector orientation")
def test_bad_joystick_row_named(tmp_path):
    run = write_run(tmp_path)
    p = run / "text_data" / "ada_joy.csv"
    lines = p.read_text().splitlines()
    lines[2] = lines[2].replace("0.2,", "zz,", 1)
    p.write_text("\n".join(lines) + "\n")
    with pytest.warns(DataWarning, match=r"skipped 1 of 5 joystick rows \(first: row 2, column 'axes_x'"):
        rec = read_harmonic_run(run, camera=PUPIL_CORE_DEFAULT_CAMERA)
    assert len(rec.joystick) == 4


def test_not_a_run_and_bad_yaml(tmp_path):
    with pytest.raises(GazeassistError, match="no text_data"):
        read_harmonic_run(tmp_path)
    p = tmp_path / "bad.yaml"
    p.write_text("a: 1\n   b: 2\n  c: [1, 2\n")
    with pytest.raises(GazeassistError) as exc:
        load_yaml(p)
    assert "bad.yaml" in str(exc.value)


def test_yaml_subset():
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "x.yaml"
        p.write_text("# comment\nname: 'run # 1'\nn: 3\nf: 2.5\nok: true\nnothing: null\nnested:\n  a: [1, 2.0, x]\n  b:\n    - 1\n    - key: v\n      other: 2\n")
        assert load_yaml(p) == {"name": "run # 1", "n": 3, "f": 2.5, "ok": True, "nothing": None, "nested": {"a": [1, 2.0, "x"], "b": [1, {"key": "v", "other": 2}]}}


@pytest.mark.filterwarnings("ignore::gazeassist.base.errors.DataWarning")
def test_check_run_and_unread_files(tmp_path):
    from gazeassist.io.formats import detect_format

    run = tmp_path / "p104" / "check" / "000"
    text = run / "text_data"
    text.mkdir(parents=True)
    (text / "gaze_positions.csv").write_text("timestamp,confidence,norm_pos_x,norm_pos_y\n1.0,0.9,0.5,0.5\n1.1,0.9,0.5,0.5\n")
    (text / "world_cal_positions.csv").write_text("timestamp,x,y,z,frame\n1.0,0.1,0.2,0.3,a\n")
    (text / "myo_emg.csv").write_text("timestamp,emg0\n")
    assert detect_format(run) == "harmonic"
    rec = read_harmonic_run(run)
    assert rec.meta["run_kind"] == "check" and rec.joystick is None and rec.robot is None and len(rec.gaze) == 2
    assert rec.tables["world_cal_positions"].columns.tolist() == ["timestamp_s", "x", "y", "z", "frame"]
    assert rec.meta["unread_files"] == ["myo_emg.csv"]


def test_yaml_that_is_not_utf8_names_the_file_and_a_bom_is_fine(tmp_path):
    p = tmp_path / "run_info.yaml"
    p.write_bytes(b"start_time: 12\nname: \xff\xfe\n")
    with pytest.raises(GazeassistError, match="not UTF-8") as exc:
        load_yaml(p)
    assert "run_info.yaml" in str(exc.value)
    p.write_bytes("\ufeffstart_time: 12\n".encode("utf-8"))
    assert load_yaml(p) == {"start_time": 12}


def test_morsel_pose_without_a_valid_rotation_names_the_morsel(tmp_path):
    from gazeassist.io.harmonic import read_morsels

    p = tmp_path / "morsel.yaml"
    p.write_text("morsel0:\n- [0, 0, 0, 0.1]\n- [0, 0, 0, -0.3]\n- [0, 0, 0, 0.05]\n- [0, 0, 0, 1]\n")
    with pytest.raises(GazeassistError, match="pose of 'morsel0' has no valid rotation") as exc:
        read_morsels(p)
    assert exc.value.column == "morsel0" and "morsel.yaml" in str(exc.value)
