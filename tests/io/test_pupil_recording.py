"""Pupil raw recording folders: pldata (msgpack) + timestamps (npy) + world.intrinsics + info.player.json."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import msgpack
import numpy as np
import pytest

from gazeassist.base import CameraModel, DataWarning, GazeassistError
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, projection_residual_px
from gazeassist.io.pupil_recording import read_pldata, read_pupil_recording

CAM = CameraModel(1280, 720, np.array([[800.0, 0, 640], [0, 800.0, 360], [0, 0, 1]]), np.array([-0.3, 0.1, 0.001, -0.001, -0.02, 0, 0, 0]))


def write_pldata(path: Path, items, timestamps=None, *, raw_items=None) -> None:
    """Pupil's on-disk layout: a msgpack stream of (topic, msgpack(datum)) pairs + timestamps npy."""
    with open(path, "wb") as fh:
        for topic, datum in items:
            fh.write(msgpack.packb((topic, msgpack.packb(datum, use_bin_type=True)), use_bin_type=True))
        for raw in raw_items or []:
            fh.write(raw)
    ts = [d["timestamp"] for _, d in items] if timestamps is None else timestamps
    np.save(path.with_name(path.stem + "_timestamps.npy"), np.asarray(ts, dtype=np.float64))


def gaze_datums(cam: CameraModel, n: int = 30, t0: float = 5000.0):
    items = []
    for i in range(n):
        t = t0 + i / 200.0
        p3 = [float(-60 + 4 * i), float(20 - i), 600.0]
        px = cam.rays_to_pixels(np.array(p3))
        norm = [float(px[0] / cam.width), float(1 - px[1] / cam.height)]
        if i % 3 == 2:  # monocular, eye 1
            d = {"topic": "gaze.3d.1.", "norm_pos": norm, "confidence": 0.8, "timestamp": t, "gaze_point_3d": p3,
                 "eye_center_3d": [-30.0, 10.0, -20.0], "gaze_normal_3d": [0.1, 0.0, 0.99], "base_data": [{"id": 1}]}
            items.append(("gaze.3d.1.", d))
        else:
            d = {"topic": "gaze.3d.01.", "norm_pos": norm, "confidence": 0.95, "timestamp": t, "gaze_point_3d": p3,
                 "eye_centers_3d": {0: [20.0, 10.0, -20.0], 1: [-30.0, 10.0, -20.0]},
                 "gaze_normals_3d": {0: [-0.1, 0.0, 0.99], 1: [0.1, 0.0, 0.99]}, "base_data": [{"id": 0}, {"id": 1}]}
            items.append(("gaze.3d.01.", d))
    return items


def write_recording(folder: Path, cam: CameraModel = CAM, *, intrinsics=True, meta_version="2.3") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    info = {"meta_version": meta_version, "recording_uuid": "0b1c", "recording_name": "test", "start_time_system_s": 1.7e9,
            "start_time_synced_s": 5000.0, "duration_s": 0.15, "recording_software_name": "Pupil Capture", "recording_software_version": "3.5.1"}
    (folder / "info.player.json").write_text(json.dumps(info))
    write_pldata(folder / "gaze.pldata", gaze_datums(cam))
    pupil = []
    for i in range(4):
        t = 5000.0 + i / 200
        pupil.append(("pupil.0.2d", {"id": 0, "method": "2d c++", "timestamp": t, "confidence": 0.9, "norm_pos": [0.5, 0.5], "diameter": 40.0}))
        pupil.append(("pupil.0.3d", {"id": 0, "method": "pye3d 0.3.0 real-time", "timestamp": t, "confidence": 0.9, "norm_pos": [0.5, 0.5],
                                     "diameter": 40.0, "diameter_3d": 3.5, "model_confidence": 0.7, "theta": 1.5, "phi": -1.6,
                                     "circle_3d": {"center": [0, 0, 30], "normal": [0.0, 0.1, -0.99], "radius": 1.7}}))
    write_pldata(folder / "pupil.pldata", pupil)
    np.save(folder / "world_timestamps.npy", np.arange(5000.0, 5000.15, 1 / 30))
    if intrinsics:
        entry = {"camera_matrix": cam.K.tolist(), "dist_coefs": [cam.dist.tolist()], "resolution": list(cam.resolution), "cam_type": "radial"}
        (folder / "world.intrinsics").write_bytes(msgpack.packb({"version": 1, str(cam.resolution): entry}, use_bin_type=True))
    return folder


def test_reads_gaze_camera_pupil_and_meta(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        rec = read_pupil_recording(rec_dir)
    g = rec.gaze
    assert len(g) == 30 and rec.format == "pupil_recording"
    assert rec.camera.resolution == (1280, 720) and rec.camera.dist.size == 8
    assert np.nanmax(projection_residual_px(g, rec.camera)) < 1e-6
    assert list(g.extra["eyes"][:3]) == ["01", "01", "1"]
    assert g.extra["gaze_normal1_x"][2] == pytest.approx(0.1) and np.isnan(g.extra["gaze_normal0_x"][2])
    assert g.extra["eye_center0_3d_x_mm"][0] == 20.0
    assert rec.meta["meta_version"] == "2.3" and rec.meta["start_time_synced_s"] == 5000.0
    assert len(rec.pupil) == 8 and set(rec.pupil["method"]) == {"2d c++", "pye3d 0.3.0 real-time"}
    assert rec.pupil["circle_3d_normal_y"].dropna().tolist() == [0.1] * 4
    assert len(rec.world_timestamps_s) == 5


def test_timestamps_npy_is_the_time_source(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    items = gaze_datums(CAM, n=5)
    write_pldata(rec_dir / "gaze.pldata", items, timestamps=[1.0, 2.0, 3.0, 4.0, 5.0])
    rec = read_pupil_recording(rec_dir)
    np.testing.assert_allclose(rec.gaze.timestamp_s, [1, 2, 3, 4, 5])


def test_malformed_items_are_skipped_and_counted(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    items = gaze_datums(CAM, n=6)
    del items[3][1]["norm_pos"]
    bad_payload = msgpack.packb(("gaze.3d.01.", b"\xc1\xc1"), use_bin_type=True)  # 0xc1 is never valid msgpack
    write_pldata(rec_dir / "gaze.pldata", items, timestamps=[d["timestamp"] for _, d in items] + [9.0], raw_items=[bad_payload])
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_recording(rec_dir)
    msgs = " | ".join(str(w.message) for w in record)
    assert "skipped 1 of 7 items (first: item 7: payload is not msgpack" in msgs
    assert "skipped 1 of 6 gaze datums (first: item 4" in msgs and "norm_pos" in msgs
    assert len(rec.gaze) == 5


def test_truncated_pldata_keeps_complete_items_and_warns(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    raw = (rec_dir / "gaze.pldata").read_bytes()
    (rec_dir / "gaze.pldata").write_bytes(raw[:-7])
    with pytest.warns(DataWarning, match="ends inside a datum after 29 items"):
        topics, data, ts, skipped = read_pldata(rec_dir / "gaze.pldata")
    assert len(data) == 29 and len(ts) == 29  # the first 29 of the 30 timestamps belong to the 29 items
    np.testing.assert_allclose(ts, [d["timestamp"] for d in data])


def test_offline_gaze_mapping_is_chosen_when_recorded_gaze_is_empty(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    (rec_dir / "gaze.pldata").write_bytes(b"")
    np.save(rec_dir / "gaze_timestamps.npy", np.zeros(0))
    mapdir = rec_dir / "offline_data" / "gaze-mappings"
    mapdir.mkdir(parents=True)
    write_pldata(mapdir / "Default_Gaze_Mapper-a1b2.pldata", gaze_datums(CAM, n=7))
    rec = read_pupil_recording(rec_dir)
    assert len(rec.gaze) == 7 and rec.meta["gaze_file"].endswith("Default_Gaze_Mapper-a1b2.pldata")
    with pytest.raises(GazeassistError, match="unknown gaze_source"):
        read_pupil_recording(rec_dir, gaze_source="nope")


def test_missing_intrinsics_falls_back_to_core_default_with_warning(tmp_path):
    rec_dir = write_recording(tmp_path / "rec", cam=PUPIL_CORE_DEFAULT_CAMERA, intrinsics=False)
    with pytest.warns(DataWarning, match="Pupil Cam1 ID2"):
        rec = read_pupil_recording(rec_dir)
    assert rec.camera is PUPIL_CORE_DEFAULT_CAMERA
    assert np.nanmax(projection_residual_px(rec.gaze, rec.camera)) < 1e-6


@pytest.mark.parametrize("version, ok", [pytest.param("2.0", True, id="2.0"), pytest.param("2.3", True, id="2.3"), pytest.param("1.16", False, id="1.16")])
def test_meta_version(tmp_path, version, ok):
    rec_dir = write_recording(tmp_path / "rec", meta_version=version)
    if ok:
        assert read_pupil_recording(rec_dir).meta["meta_version"] == version
    else:
        with pytest.raises(GazeassistError, match="unsupported meta_version") as exc:
            read_pupil_recording(rec_dir)
        assert exc.value.column == "meta_version"


def test_old_style_recording_is_explained(tmp_path):
    (tmp_path / "info.csv").write_text("key,value\n")
    with pytest.raises(GazeassistError, match="Pupil Player to upgrade"):
        read_pupil_recording(tmp_path)


def test_offline_fixations_and_blinks(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    off = rec_dir / "offline_data"
    off.mkdir()
    fix = [("fixations", {"topic": "fixations", "id": 0, "timestamp": 5000.02, "duration": 120.0, "norm_pos": [0.5, 0.25], "dispersion": 1.1, "confidence": 0.9}),
           ("fixations", {"topic": "fixations", "id": 1, "timestamp": 5000.20, "duration": 80.0, "norm_pos": [0.25, 0.5], "dispersion": 0.9, "confidence": 0.8}),
           ("fixations", {"topic": "fixations", "id": 2})]
    write_pldata(off / "fixations.pldata", fix, timestamps=[5000.02, 5000.2, 5000.3])
    write_pldata(off / "blinks.pldata", [("blinks", {"start_timestamp": 5000.5, "end_timestamp": 5000.7, "confidence": 0.6, "timestamp": 5000.5})])
    with pytest.warns(DataWarning, match="skipped 1 of 3 fixation datums"):
        rec = read_pupil_recording(rec_dir)
    f = rec.fixations
    np.testing.assert_allclose(f.start_s, [5000.02, 5000.2])
    np.testing.assert_allclose(f.duration_s, [0.12, 0.08])  # duration is milliseconds in Pupil
    np.testing.assert_allclose(f.x_px, [640, 320])
    np.testing.assert_allclose(f.y_px, [540, 360])
    assert rec.blinks["duration_s"].iloc[0] == pytest.approx(0.2)


def test_pupil_eye_id_from_topic_when_the_datum_has_none(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    write_pldata(rec_dir / "pupil.pldata", [("pupil.1.2d", {"timestamp": 5000.0, "confidence": 0.9, "norm_pos": [0.4, 0.6], "diameter": 30.0})])
    rec = read_pupil_recording(rec_dir)
    assert rec.pupil["eye_id"].tolist() == [1] and rec.pupil["method"].tolist() == ["2d"]


def test_pupil_datum_without_any_time_is_counted(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    items = [("pupil.0.2d", {"id": 0, "timestamp": 5000.0, "confidence": 0.9, "norm_pos": [0.5, 0.5]}), ("pupil.0.2d", {"id": 0, "confidence": 0.9})]
    write_pldata(rec_dir / "pupil.pldata", items, timestamps=[5000.0])  # 1 timestamp for 2 items: datum times used
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_recording(rec_dir)
    msgs = " | ".join(str(w.message) for w in record)
    assert "1 timestamps for 2 items" in msgs and "skipped 1 of 2 pupil datums without a timestamp (first: item 2)" in msgs
    assert len(rec.pupil) == 1


def test_msgpack_map_keyed_by_a_map_ends_the_stream_with_a_count_not_a_crash(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    items = gaze_datums(CAM, n=5)
    # A map whose key is a map is valid msgpack but not hashable in Python (TypeError in the unpacker).
    bad = b"\x92\xa4gaze\x81\x81\xa1a\x01\x02"
    write_pldata(rec_dir / "gaze.pldata", items, raw_items=[bad])
    with pytest.warns(DataWarning) as record:
        rec = read_pupil_recording(rec_dir)
    assert "skipped 1 of 6 items (first: item 6: unreadable msgpack (TypeError" in " | ".join(str(w.message) for w in record)
    assert len(rec.gaze) == 5


def test_malformed_pupil_and_fixation_fields_become_nan_or_are_counted(tmp_path):
    rec_dir = write_recording(tmp_path / "rec")
    write_pldata(rec_dir / "pupil.pldata", [("pupil.0.2d", {"timestamp": 5000.0, "norm_pos": 7}), ("pupil.0.2d", {"timestamp": 5000.1, "norm_pos": [0.5]})])
    off = rec_dir / "offline_data"
    off.mkdir()
    fix = [("fixations", {"timestamp": 5000.02, "duration": 120.0, "norm_pos": [0.5, 0.25], "dispersion": "wide", "id": [1]}),
           ("fixations", {"timestamp": float("nan"), "duration": 80.0, "norm_pos": [0.25, 0.5]})]
    write_pldata(off / "fixations.pldata", fix, timestamps=[5000.02, 5000.2])
    with pytest.warns(DataWarning, match="skipped 1 of 2 fixation datums"):
        rec = read_pupil_recording(rec_dir)
    assert len(rec.pupil) == 2 and rec.pupil["norm_pos_x"].isna().all()
    assert len(rec.fixations) == 1 and np.isnan(rec.fixations.extra["dispersion_deg"][0])
    assert rec.fixations.extra["fixation_id"][0] == 0  # an unusable id falls back to the item index


@pytest.mark.parametrize("content", [pytest.param(b"\x93NUMPY garbage", id="garbage"), pytest.param(b"", id="empty")])
def test_unreadable_world_timestamps_npy_is_a_warning_naming_the_file_and_gaze_is_still_read(tmp_path, content):
    rec_dir = write_recording(tmp_path / "rec")
    (rec_dir / "world_timestamps.npy").write_bytes(content)
    with pytest.warns(DataWarning, match="cannot read timestamps") as record:
        rec = read_pupil_recording(rec_dir)
    msgs = [str(w.message) for w in record if issubclass(w.category, DataWarning)]
    assert len(msgs) == 1 and str(rec_dir / "world_timestamps.npy") in msgs[0] and "left out" in msgs[0]
    assert rec.world_timestamps_s is None
    assert len(rec.gaze) == 30 and len(rec.pupil) == 8  # everything else is as in an intact recording
