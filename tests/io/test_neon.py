"""Neon / Pupil Cloud timeseries exports (and the local pl-rec-export variant)."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from gazeassist.base.data_dir import shared_data_dir
from gazeassist.base import DataWarning, GazeassistError
from gazeassist.io.neon import read_neon_export

T0 = 1_700_000_000_123_456_789  # UTC ns

CAM_JSON = {
    "camera_matrix": [[886.09, 0.0, 831.45], [0.0, 885.29, 589.92], [0.0, 0.0, 1.0]],
    "distortion_coefficients": [[-0.131, 0.110, 0.0002, -0.0006, -0.0014, 0.169, 0.055, 0.0225]],
    "serial_number": "000000",
}


def _real_scene_camera() -> Path:
    return shared_data_dir() / "pupil" / "scene_camera_930013.json"


def write_neon(folder: Path, *, local: bool = False, n: int = 10, camera: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    ids = "file" if local else "section id,recording id"
    idv = "gaze.raw" if local else "s1,r1"
    lines = [f"{ids},timestamp [ns],gaze x [px],gaze y [px],worn,fixation id,blink id,azimuth [deg],elevation [deg]"]
    for i in range(n):
        t = T0 + i * 5_000_000  # 200 Hz
        worn = 0 if i == 7 else 1
        fix = "1" if i < 5 else ""
        lines.append(f"{idv},{t},{800 + i:.1f},{600 - i:.1f},{worn},{fix},,{-1.5 + i * 0.1:.2f},{2.0:.2f}")
    (folder / "gaze.csv").write_text("\n".join(lines) + "\n")
    (folder / "fixations.csv").write_text(
        f"{ids},fixation id,start timestamp [ns],end timestamp [ns],duration [ms],fixation x [px],fixation y [px],azimuth [deg],elevation [deg]\n"
        f"{idv},1,{T0},{T0 + 20_000_000},20,802.0,598.0,-1.3,2.0\n"
    )
    (folder / "blinks.csv").write_text(f"{ids},blink id,start timestamp [ns],end timestamp [ns],duration [ms]\n{idv},1,{T0 + 30_000_000},{T0 + 40_000_000},10\n")
    (folder / "world_timestamps.csv").write_text(f"{ids},timestamp [ns]\n{idv},{T0}\n{idv},{T0 + 33_333_333}\n")
    (folder / "info.json").write_text(json.dumps({"recording_id": "r1", "start_time": T0, "wearer_name": "w"}))
    if camera:
        (folder / "scene_camera.json").write_text(json.dumps(CAM_JSON))
    return folder


@pytest.mark.parametrize("local", [pytest.param(False, id="cloud"), pytest.param(True, id="pl-rec-export")])
def test_reads_cloud_and_local_variants(tmp_path, local):
    folder = write_neon(tmp_path / "neon", local=local)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        rec = read_neon_export(folder)
    g = rec.gaze
    assert len(g) == 10 and rec.format == "neon_export"
    assert g.timestamp_s[0] == pytest.approx(T0 / 1e9, abs=1e-6)
    np.testing.assert_allclose(np.diff(g.timestamp_s), 0.005, atol=1e-6)
    np.testing.assert_allclose(g.x_px[:2], [800, 801])
    np.testing.assert_allclose(g.y_px[:2], [600, 599])
    assert g.confidence[7] == 0.0 and g.confidence[6] == 1.0  # worn -> confidence; position kept
    assert np.isfinite(g.x_px[7])
    assert g.extra["fixation_id"][0] == 1 and np.isnan(g.extra["fixation_id"][6])
    assert g.extra["azimuth_deg"][1] == pytest.approx(-1.4)
    assert ("file" in g.extra) == local and ("recording_id" in g.extra) != local
    assert rec.camera.resolution == (1600, 1200)
    assert rec.fixations.duration_s[0] == pytest.approx(0.02) and rec.fixations.x_px[0] == 802
    assert rec.blinks["duration_s"].iloc[0] == pytest.approx(0.01)
    assert len(rec.world_timestamps_s) == 2
    assert rec.meta["start_time_ns"] == T0 and rec.meta["info_wearer_name"] == "w"


def test_boolean_worn_column(tmp_path):
    folder = write_neon(tmp_path / "neon")
    text = (folder / "gaze.csv").read_text().splitlines()
    text = [text[0]] + [line.replace(",1,", ",True,", 1) if i != 7 else line.replace(",0,", ",False,", 1) for i, line in enumerate(text[1:])]
    (folder / "gaze.csv").write_text("\n".join(text) + "\n")
    rec = read_neon_export(folder)
    assert rec.gaze.confidence.tolist() == [1.0] * 7 + [0.0] + [1.0] * 2


def test_bad_timestamp_row_is_skipped_and_named(tmp_path):
    folder = write_neon(tmp_path / "neon")
    lines = (folder / "gaze.csv").read_text().splitlines()
    lines[4] = lines[4].replace(str(T0 + 3 * 5_000_000), "17e8")
    (folder / "gaze.csv").write_text("\n".join(lines) + "\n")
    with pytest.warns(DataWarning, match=r"skipped 1 of 10 gaze rows \(first: row 4, column 'timestamp \[ns\]'"):
        rec = read_neon_export(folder)
    assert len(rec.gaze) == 9


def test_several_recordings_need_a_choice(tmp_path):
    folder = write_neon(tmp_path / "neon")
    lines = (folder / "gaze.csv").read_text().splitlines()
    lines += [line.replace("s1,r1", "s2,r2") for line in lines[1:3]]
    (folder / "gaze.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(GazeassistError, match="2 recordings") as exc:
        read_neon_export(folder)
    assert exc.value.column == "recording id"
    for aux in ("fixations.csv", "blinks.csv", "world_timestamps.csv"):  # these only hold r1
        (folder / aux).unlink()
    assert len(read_neon_export(folder, recording_id="r2").gaze) == 2


def test_missing_camera_warns_and_missing_column_raises(tmp_path):
    folder = write_neon(tmp_path / "neon", camera=False)
    with pytest.warns(DataWarning, match="no scene_camera.json"):
        assert read_neon_export(folder).camera is None
    (folder / "gaze.csv").write_text("timestamp [ns],gaze x [px]\n1,2\n")
    with pytest.raises(GazeassistError) as exc:
        read_neon_export(folder)
    assert exc.value.column == "gaze y [px]"


@pytest.mark.shared_data("pupil/scene_camera_930013.json")
def test_real_neon_scene_camera(tmp_path):
    folder = write_neon(tmp_path / "neon", camera=False)
    shutil.copy(_real_scene_camera(), folder / "scene_camera.json")  # a temporary copy, not vendored
    rec = read_neon_export(folder)
    assert rec.camera.resolution == (1600, 1200) and rec.camera.dist.size == 8
    assert rec.camera.fx == pytest.approx(886.090966109691)
    ray = rec.camera.pixels_to_rays(np.array([rec.camera.K[0, 2], rec.camera.K[1, 2]]))
    np.testing.assert_allclose(ray, [0, 0, 1], atol=1e-9)


def test_timestamp_beyond_int64_is_a_counted_row_and_infinite_gaze_is_lost(tmp_path):
    folder = write_neon(tmp_path / "neon")
    lines = (folder / "gaze.csv").read_text().splitlines()
    cells = lines[3].split(",")
    cells[2] = "9999999999999999999"  # 19 digits, like a real ns time, but above int64's maximum
    lines[3] = ",".join(cells)
    cells = lines[5].split(",")
    cells[3] = "inf"
    lines[5] = ",".join(cells)
    (folder / "gaze.csv").write_text("\n".join(lines) + "\n")
    with pytest.warns(DataWarning) as record:
        rec = read_neon_export(folder)
    msgs = " | ".join(str(w.message) for w in record)
    assert "skipped 1 of 10 gaze rows (first: row 3, column 'timestamp [ns]': nanosecond timestamp beyond the int64 range)" in msgs
    assert "1 gaze samples have an infinite position; kept as lost samples" in msgs
    g = rec.gaze
    assert len(g) == 9 and np.isnan(g.x_px[3]) and np.isnan(g.y_px[3])
