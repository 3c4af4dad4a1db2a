"""Pupil Player export reader: synthetic exports in the exact vendor layout, plus the real export."""

from __future__ import annotations

import warnings
from pathlib import Path

import msgpack
import numpy as np
import pandas as pd
import pytest

from gazeassist.base.data_dir import shared_data_dir
from gazeassist.base import CameraModel, DataWarning, GazeassistError
from gazeassist.io.pupil_export import (
    PUPIL_CORE_DEFAULT_CAMERA,
    PUPIL_CORE_V3_DEFAULT_CAMERA,
    core_default_camera,
    projection_check,
    projection_residual_px,
    pupil_rows,
    read_pupil_export,
)


#: The shared real Player export (tests that need it are marked: skipped when absent, failed under CI).
REAL_EXPORT = shared_data_dir() / "pupil" / "player_export_binocular"

GAZE_HEADER = (
    "gaze_timestamp,world_index,confidence,norm_pos_x,norm_pos_y,base_data,gaze_point_3d_x,gaze_point_3d_y,"
    "gaze_point_3d_z,eye_center0_3d_x,eye_center0_3d_y,eye_center0_3d_z,gaze_normal0_x,gaze_normal0_y,"
    "gaze_normal0_z,eye_center1_3d_x,eye_center1_3d_y,eye_center1_3d_z,gaze_normal1_x,gaze_normal1_y,gaze_normal1_z"
)


def _gaze_rows(cam: CameraModel, n: int = 20, t0: float = 100.0):
    """Rows consistent with ``cam``: gaze_point_3d projects to the norm_pos pixels."""
    rng = np.random.default_rng(0)
    rows = []
    for i in range(n):
        p3 = np.array([float(rng.uniform(-80, 80)), float(rng.uniform(-50, 50)), 500.0])
        px = cam.rays_to_pixels(p3)
        nx, ny = float(px[0] / cam.width), float(1.0 - px[1] / cam.height)
        t = t0 + i / 120.0
        mono = i % 5 == 4
        base = f"{t - 0.001:.6f}-0" if mono else f"{t - 0.001:.6f}-0 {t - 0.002:.6f}-1"
        eye1 = ",,,,," if mono else "-30,10,-20,0.1,0.0,0.99"
        rows.append(f"{t:.6f},{i // 4},{0.9 + i * 0.001:.3f},{nx!r},{ny!r},{base},{float(p3[0])!r},{float(p3[1])!r},{float(p3[2])!r},20,10,-20,-0.1,0.0,0.99,{eye1}")
    return rows


def write_export(folder: Path, cam: CameraModel = PUPIL_CORE_DEFAULT_CAMERA, rows=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    rows = _gaze_rows(cam) if rows is None else rows
    (folder / "gaze_positions.csv").write_text(GAZE_HEADER + "\n" + "\n".join(rows) + "\n")
    (folder / "fixations.csv").write_text(
        "id,start_timestamp,duration,start_frame_index,end_frame_index,norm_pos_x,norm_pos_y,dispersion,confidence,method,"
        "gaze_point_3d_x,gaze_point_3d_y,gaze_point_3d_z,base_data\n"
        "1,100.0,250.0,0,7,0.5,0.25,1.2,0.95,3d gaze,0,0,500,100.0 100.008 100.016\n"
        "2,100.5,100.0,15,18,0.25,0.75,0.8,0.9,3d gaze,0,0,500,100.5 100.508\n"
    )
    (folder / "blinks.csv").write_text(
        "id,start_timestamp,duration,end_timestamp,start_frame_index,index,end_frame_index,confidence,filter_response,base_data\n"
        "1,101.0,0.3,101.3,30,34,39,0.6,0.1 0.2,101.0 101.1\n"
    )
    (folder / "world_timestamps.csv").write_text("# timestamps [seconds],pts\n100.0,0\n100.0333,1\n100.0667,2\n")
    (folder / "export_info.csv").write_text("key,value\nPlayer Software Version,3.5.1\nData Format Version,2.3\n")
    (folder / "pupil_positions.csv").write_text(
        "pupil_timestamp,world_index,eye_id,confidence,norm_pos_x,norm_pos_y,diameter,method,diameter_3d,model_confidence,theta,phi\n"
        "100.001,0,0,0.99,0.5,0.5,40.0,2d c++,,,,\n"
        "100.001,0,0,0.99,0.5,0.5,40.0,pye3d 0.3.0 real-time,3.5,0.8,1.5,-1.6\n"
        "100.003,0,1,0.97,0.4,0.5,41.0,2d c++,,,,\n"
        "100.003,0,1,0.97,0.4,0.5,41.0,pye3d 0.3.0 real-time,3.6,0.7,1.4,-1.5\n"
    )
    return folder


def test_norm_pos_bottom_left_origin_to_pixels(tmp_path):
    rows = [f"{10 + i * 0.01:.3f},0,1.0,{x},{y},1-0,0,0,1,,,,,,,,,,,," for i, (x, y) in enumerate([(0, 0), (1, 1), (0.25, 0.75)])]
    folder = write_export(tmp_path / "exp", rows=rows)
    with pytest.warns(DataWarning, match="no world.intrinsics"):
        rec = read_pupil_export(folder)
    np.testing.assert_allclose(rec.gaze.x_px, [0, 1280, 320])
    np.testing.assert_allclose(rec.gaze.y_px, [720, 0, 180])  # norm y = 0 is the image bottom


def test_reads_all_files_and_keeps_binocular_extras(tmp_path):
    folder = write_export(tmp_path / "exp")
    with pytest.warns(DataWarning, match="Pupil Cam1 ID2"):
        rec = read_pupil_export(folder)
    g = rec.gaze
    assert len(g) == 20 and rec.format == "pupil_export"
    assert list(g.extra["eyes"][:5]) == ["01", "01", "01", "01", "0"]
    assert np.isnan(g.extra["gaze_normal1_x"][4]) and g.extra["gaze_normal1_x"][0] == pytest.approx(0.1)
    assert g.extra["eye_center0_3d_x_mm"][0] == 20
    # Projection of gaze_point_3d through the camera gives the gaze pixels.
    assert np.nanmax(projection_residual_px(g, rec.camera)) < 1e-6
    f = rec.fixations
    np.testing.assert_allclose(f.start_s, [100.0, 100.5])
    np.testing.assert_allclose(f.end_s, [100.25, 100.6])  # duration column is milliseconds
    np.testing.assert_allclose(f.x_px, [640, 320])
    np.testing.assert_allclose(f.y_px, [540, 180])
    np.testing.assert_allclose(f.extra["n_samples"], [3, 2])
    assert rec.blinks["end_s"].tolist() == [101.3] and rec.blinks["duration_s"].iloc[0] == pytest.approx(0.3)
    np.testing.assert_allclose(rec.world_timestamps_s, [100.0, 100.0333, 100.0667])
    assert rec.meta["export_info"]["Player Software Version"] == "3.5.1"
    assert len(rec.pupil) == 4 and {"diameter_px", "diameter_3d_mm", "theta_rad"} <= set(rec.pupil.columns)
    three_d = pupil_rows(rec.pupil, "3d")
    assert len(three_d) == 2 and three_d["diameter_3d_mm"].tolist() == [3.5, 3.6]
    assert len(pupil_rows(rec.pupil, "2d")) == 2


def test_world_intrinsics_of_the_recording_is_used(tmp_path):
    cam = CameraModel(1920, 1080, np.array([[1000.0, 0, 960], [0, 1000.0, 540], [0, 0, 1]]), np.array([0.1, -0.05, 0, 0, 0.01]))
    rec_dir = tmp_path / "rec"
    rec_dir.mkdir()
    entry = {"camera_matrix": cam.K.tolist(), "dist_coefs": [cam.dist.tolist()], "resolution": [1920, 1080], "cam_type": "radial"}
    (rec_dir / "world.intrinsics").write_bytes(msgpack.packb({"version": 1, "(1920, 1080)": entry}, use_bin_type=True))
    folder = write_export(rec_dir / "exports" / "000", cam=cam)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        rec = read_pupil_export(folder)
    assert rec.camera.resolution == (1920, 1080) and rec.camera_source.endswith("world.intrinsics")
    assert np.nanmax(projection_residual_px(rec.gaze, rec.camera)) < 1e-6
    # The wrong camera does not agree: the check has teeth.
    assert np.nanmedian(projection_residual_px(rec.gaze, PUPIL_CORE_DEFAULT_CAMERA)) > 10


def test_tolerates_extra_columns_and_old_timestamp_header(tmp_path):
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "gaze_positions.csv").write_text("index,timestamp,my_extra,norm_pos_y,norm_pos_x,confidence\n0,1.0,a,0.5,0.5,0.8\n1,1.1,b,0.5,0.25,0.9\n")
    rec = read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    np.testing.assert_allclose(rec.gaze.x_px, [640, 320])
    assert rec.fixations is None and rec.blinks is None and rec.camera_source == "given"


def test_bad_rows_are_skipped_counted_and_named(tmp_path):
    rows = _gaze_rows(PUPIL_CORE_DEFAULT_CAMERA, n=6)
    parts = rows[2].split(",")
    parts[2] = "oops"  # confidence
    rows[2] = ",".join(parts)
    parts = rows[4].split(",")
    parts[2] = "1.5"
    rows[4] = ",".join(parts)
    folder = write_export(tmp_path / "exp", rows=rows)
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    msgs = [str(w.message) for w in record]
    skipped = [m for m in msgs if "skipped" in m]
    assert len(skipped) == 1
    assert "skipped 2 of 6 gaze rows" in skipped[0] and "row 3" in skipped[0] and "'confidence'" in skipped[0] and "'oops'" in skipped[0]
    assert len(rec.gaze) == 4


def test_duplicate_and_unsorted_timestamps_are_resolved_and_counted(tmp_path):
    rows = [
        "2.0,0,0.5,0.5,0.5,,0,0,1,,,,,,,,,,,,",
        "1.0,0,0.7,0.1,0.5,,0,0,1,,,,,,,,,,,,",
        "2.0,0,0.9,0.9,0.5,,0,0,1,,,,,,,,,,,,",
    ]
    folder = write_export(tmp_path / "exp", rows=rows)
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    msgs = " | ".join(str(w.message) for w in record)
    assert "1 gaze samples were out of time order" in msgs and "1 gaze samples repeat an earlier timestamp" in msgs
    np.testing.assert_allclose(rec.gaze.timestamp_s, [1.0, 2.0])
    np.testing.assert_allclose(rec.gaze.confidence, [0.7, 0.9])  # the more confident duplicate kept


@pytest.mark.parametrize(
    "content, column",
    [
        pytest.param("gaze_timestamp,confidence,norm_pos_x\n1,1,0.5\n", "norm_pos_y", id="missing-norm_pos_y"),
        pytest.param("confidence,norm_pos_x,norm_pos_y\n1,0.5,0.5\n", "gaze_timestamp", id="missing-timestamp"),
    ],
)
def test_missing_columns_raise_naming_them(tmp_path, content, column):
    folder = tmp_path / "exp"
    folder.mkdir()
    (folder / "gaze_positions.csv").write_text(content)
    with pytest.raises(GazeassistError) as exc:
        read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    assert exc.value.column == column and "gaze_positions.csv" in str(exc.value)


def test_missing_folder_and_empty_file(tmp_path):
    with pytest.raises(GazeassistError, match="not found"):
        read_pupil_export(tmp_path / "nope")
    (tmp_path / "gaze_positions.csv").write_text("")
    with pytest.raises(GazeassistError, match="empty"):
        read_pupil_export(tmp_path, camera=PUPIL_CORE_DEFAULT_CAMERA)


@pytest.mark.shared_data("pupil/player_export_binocular")
def test_real_binocular_export_agrees_with_default_core_camera():
    with pytest.warns(DataWarning, match="Pupil Cam1 ID2"):
        rec = read_pupil_export(REAL_EXPORT)
    g = rec.gaze
    assert len(g) == 2054
    assert np.all(np.diff(g.timestamp_s) > 0)
    eyes, counts = np.unique(g.extra["eyes"], return_counts=True)
    assert dict(zip(eyes, counts)) == {"0": 294, "01": 1589, "1": 171}
    res = projection_residual_px(g, rec.camera)
    finite = np.isfinite(res)
    # gaze_point_3d behind the camera (z <= 0) cannot project; everything else must agree.
    z = g.extra["gaze_point_3d_z_mm"]
    assert np.array_equal(~finite, z <= 0)
    assert np.max(res[finite]) < 1e-6
    # Pupil projects those too (OpenCV divides by the negative depth): they agree as well.
    assert np.max(projection_residual_px(g, rec.camera, project_behind=True)) < 1e-6
    assert len(rec.fixations) == 36 and np.all(rec.fixations.duration_s < 1.5)
    assert np.all(np.isin(rec.fixations.extra["method"], ["3d gaze"]))
    assert len(rec.blinks) == 3


@pytest.mark.shared_data("pupil/player_export_binocular/gaze_positions_tutorial01.csv")
def test_real_tutorial_gaze_file_agrees_with_default_core_camera():
    rec = read_pupil_export(REAL_EXPORT, camera=PUPIL_CORE_DEFAULT_CAMERA, gaze_file="gaze_positions_tutorial01.csv")
    g = rec.gaze
    assert len(g) == 9302
    res = projection_residual_px(g, rec.camera)
    z = g.extra["gaze_point_3d_z_mm"]
    assert np.array_equal(~np.isfinite(res), z <= 0)
    assert np.nanmax(res) < 1e-6
    assert np.max(projection_residual_px(g, rec.camera, project_behind=True)) < 1e-6


def test_byte_order_mark_crlf_and_infinite_norm_pos(tmp_path):
    folder = write_export(tmp_path / "exp")
    rows = (folder / "gaze_positions.csv").read_text().splitlines()
    cells = rows[2].split(",")
    cells[3] = "inf"
    rows[2] = ",".join(cells)
    # Saved again by a spreadsheet on Windows: BOM and CRLF line ends.
    (folder / "gaze_positions.csv").write_bytes(("\ufeff" + "\r\n".join(rows) + "\r\n").encode("utf-8"))
    with pytest.warns(DataWarning, match="1 gaze samples have an infinite position"):
        rec = read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    g = rec.gaze
    assert len(g) == 20 and g.timestamp_s[0] == pytest.approx(100.0)
    assert np.isnan(g.x_px[1]) and np.isnan(g.y_px[1]) and np.isfinite(g.x_px[0])


def test_vendor_row_longer_than_the_header_is_named(tmp_path):
    folder = write_export(tmp_path / "exp")
    rows = (folder / "gaze_positions.csv").read_text().splitlines()
    rows[1] += ",999"
    (folder / "gaze_positions.csv").write_text("\n".join(rows) + "\n")
    with pytest.raises(GazeassistError, match="more fields than the 21 columns of the header") as exc:
        read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)
    assert exc.value.row == 1 and "gaze_positions.csv" in str(exc.value)


def _wide_rows(cam: CameraModel, n: int = 60, t0: float = 200.0):
    """Gaze mapped across the whole image (up to 48 deg off axis), projected with ``cam``
    as Pupil writes it: far enough out that the other default camera folds or misplaces some."""
    rng = np.random.default_rng(1)
    rows = []
    for i in range(n):
        ang = np.deg2rad(rng.uniform(0, 48))
        az = rng.uniform(0, 2 * np.pi)
        p3 = 600.0 * np.array([np.sin(ang) * np.cos(az), 0.55 * np.sin(ang) * np.sin(az), np.cos(ang)])
        px = cam.rays_to_pixels(p3)
        nx, ny = float(px[0] / cam.width), float(1.0 - px[1] / cam.height)
        t = t0 + i / 120.0
        rows.append(f"{t:.6f},{i // 4},0.95,{nx!r},{ny!r},{t:.6f}-0 {t:.6f}-1,{float(p3[0])!r},{float(p3[1])!r},{float(p3[2])!r},20,10,-20,-0.1,0.0,0.99,-30,10,-20,0.1,0.0,0.99")
    return rows


def test_lone_gaze_positions_csv_is_read_with_the_given_or_default_camera(tmp_path):
    from gazeassist.io.formats import detect_format, read_recording

    f = tmp_path / "shared_by_a_colleague.csv"
    f.write_text(GAZE_HEADER + "\n" + "\n".join(_gaze_rows(PUPIL_CORE_DEFAULT_CAMERA)) + "\n")
    assert detect_format(f) == "pupil_export"
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        rec = read_recording(f, camera=PUPIL_CORE_DEFAULT_CAMERA)
    assert rec.camera_source == "given" and len(rec.gaze) == 20 and rec.meta["lone_gaze_file"]
    with pytest.warns(DataWarning, match="no world.intrinsics found.*Pupil Cam1 ID2.*pass --camera") as record:
        rec = read_recording(f)
    assert rec.camera is PUPIL_CORE_DEFAULT_CAMERA and rec.fixations is None
    assert not any("re-projects" in str(w.message) for w in record)


@pytest.mark.parametrize("cam", [pytest.param(PUPIL_CORE_DEFAULT_CAMERA, id="old-default"), pytest.param(PUPIL_CORE_V3_DEFAULT_CAMERA, id="capture-3x-default")])
def test_export_moved_away_from_its_recording_gets_the_default_that_fits(tmp_path, cam):
    folder = write_export(tmp_path / "moved", cam=cam, rows=_wide_rows(cam))
    with pytest.warns(DataWarning, match="no world.intrinsics found") as record:
        rec = read_pupil_export(folder)
    assert rec.camera is cam
    msgs = " | ".join(str(w.message) for w in record)
    assert "re-projects" not in msgs and "beyond the calibrated field" not in msgs
    chk = rec.meta["projection_check"]
    assert chk["median_px"] < 1e-6 and chk["n_beyond_field"] == 0


def test_wrong_default_warns_with_the_residual_and_no_absurd_numbers(tmp_path):
    from gazeassist.io.formats import summarize

    folder = write_export(tmp_path / "exp", cam=PUPIL_CORE_V3_DEFAULT_CAMERA, rows=_wide_rows(PUPIL_CORE_V3_DEFAULT_CAMERA))
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_export(folder, camera=PUPIL_CORE_DEFAULT_CAMERA)  # as the old reader assumed
    msg = " | ".join(str(w.message) for w in record)
    assert "gaze_point_3d re-projects" in msg and "(Pupil 3.x: fx 794.3, 8 coefficients) gives" in msg
    s = summarize(rec)
    assert 3.0 < s["projection_residual_median_px"] < 1e4 and np.isfinite(s["projection_residual_p95_px"])
    assert "projection_residual_max_px" not in s


@pytest.mark.parametrize(
    "version, name",
    [pytest.param("1.16.0", "before Pupil 3.0", id="1.16"), pytest.param("2.4.0", "before Pupil 3.0", id="2.4"), pytest.param("3.0.7", "Pupil 3.x", id="3.0"), pytest.param("v3.5.1", "Pupil 3.x", id="v3.5.1")],
)
def test_core_default_by_recording_version(version, name):
    _, label, why = core_default_camera(version)
    assert name in label and version in why


@pytest.mark.shared_data("pupil/player_export_binocular")
def test_real_export_residual_through_each_default_camera():
    """The shared export was mapped with the old default: 0 px there, ~35 px through the 3.x one (warned)."""
    with pytest.warns(DataWarning, match="reproduces gaze_point_3d best"):
        rec = read_pupil_export(REAL_EXPORT / "gaze_positions.csv")
    assert rec.camera is PUPIL_CORE_DEFAULT_CAMERA and rec.meta["projection_check"]["median_px"] < 1e-6
    chk = projection_check(rec.gaze, PUPIL_CORE_V3_DEFAULT_CAMERA)
    assert 20 < chk["median_px"] < 60
    with pytest.warns(DataWarning, match=r"re-projects \d\d(\.\d+)? px .*before Pupil 3.0.* gives"):
        read_pupil_export(REAL_EXPORT / "gaze_positions.csv", camera=PUPIL_CORE_V3_DEFAULT_CAMERA)
