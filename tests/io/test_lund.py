"""Lund 2013 reader: synthetic .mat files written here, and the real data when present."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.io import savemat

from gazeassist.base import CameraModel, DataWarning, GazeassistError
from gazeassist.io.lund import (
    DATA_ENV,
    LUND_LABELS,
    find_lund_files,
    lund_data_dir,
    pair_recordings,
    parse_lund_name,
    read_lund,
    read_lund_file,
    shared_data_dir,
)


def write_mat(path: Path, xy: np.ndarray, codes: np.ndarray, *, timestamps=None, **overrides) -> Path:
    """A file in the Lund layout: ETdata with pos = [t_us, pupil w, pupil h, x, y, label]."""
    n = len(codes)
    t = np.arange(n) * 2000.0 + 1e9 if timestamps is None else timestamps
    pos = np.column_stack([t, np.full(n, 20.0), np.full(n, 21.0), xy[:, 0], xy[:, 1], codes])
    et = {"pos": pos, "screenDim": np.array([0.38, 0.30]), "screenRes": np.array([1024, 768]), "viewDist": 0.67, "sampFreq": 500}
    et.update(overrides)
    path.parent.mkdir(parents=True, exist_ok=True)
    savemat(path, {"ETdata": et})
    return path


def walk(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([500 + np.cumsum(rng.normal(0, 1, n)), 400 + np.cumsum(rng.normal(0, 1, n))])


# ------------------------------------------------------------------ names and folders
@pytest.mark.parametrize(
    "name, expected",
    [
        pytest.param("UH21_img_Rome_labelled_MN.mat", ("UH21_img_Rome", "img", "MN", False), id="img"),
        pytest.param("TL22_trial17_labelled_RA.mat", ("TL22_trial17", "dots", "RA", False), id="dots"),
        pytest.param("UL23_video_triple_jump_labelled_MN.mat", ("UL23_video_triple_jump", "video", "MN", False), id="video"),
        pytest.param("UH29_img_Europe_labelled_FIX_MN.mat", ("UH29_img_Europe", "img", "MN", True), id="fixed"),
    ],
)
def test_parse_lund_name(name, expected):
    meta = parse_lund_name(name)
    assert (meta["recording"], meta["stimulus"], meta["coder"], meta["fixed"]) == expected


def test_parse_lund_name_rejects_other_files():
    with pytest.raises(GazeassistError, match="not a Lund 2013 file name"):
        parse_lund_name("notes.mat")


def test_data_dir_env_override(monkeypatch, tmp_path):
    monkeypatch.setenv(DATA_ENV, str(tmp_path))
    assert shared_data_dir() == tmp_path
    assert lund_data_dir() == tmp_path / "lund2013"


def test_data_dir_default_is_beside_the_repository(monkeypatch, tmp_path):
    monkeypatch.delenv(DATA_ENV, raising=False)
    repo = Path(__file__).resolve().parents[2]
    monkeypatch.chdir(tmp_path)  # no ../shared/data here: the source tree's
    if not (tmp_path / ".." / "shared" / "data").is_dir():
        assert shared_data_dir() == (repo / ".." / "shared" / "data").resolve()


def test_data_dir_from_the_working_directory_first(monkeypatch, tmp_path):
    """An installed package run from a checkout beside shared/ finds ../shared/data from the working directory."""
    monkeypatch.delenv(DATA_ENV, raising=False)
    (tmp_path / "shared" / "data").mkdir(parents=True)
    (tmp_path / "repo").mkdir()
    monkeypatch.chdir(tmp_path / "repo")
    assert shared_data_dir() == (tmp_path / "shared" / "data").resolve()
    monkeypatch.setenv(DATA_ENV, str(tmp_path / "elsewhere"))  # the variable wins
    assert shared_data_dir() == tmp_path / "elsewhere"


def test_installed_package_does_not_guess_inside_site_packages(monkeypatch, tmp_path):
    """Outside a checkout (no pyproject.toml three levels up) only the working directory counts."""
    import gazeassist.base.data_dir as dd

    monkeypatch.delenv(DATA_ENV, raising=False)
    monkeypatch.setattr(dd, "__file__", str(tmp_path / "site-packages" / "gazeassist" / "base" / "data_dir.py"))
    (tmp_path / "site-packages" / ".." / "shared" / "data").resolve().mkdir(parents=True)  # a decoy beside site-packages
    work = tmp_path / "w" / "x"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert dd.shared_data_dir() == (work / ".." / "shared" / "data").resolve()  # absent, but where a user would put it


# ------------------------------------------------------------------ one file
def test_read_file_lost_samples_labels_camera_and_times(tmp_path):
    xy = walk(10)
    xy[3] = 0.0  # lost: x = y = 0
    xy[7] = (0.0, 5.0)  # x = 0 alone is a real (edge) position
    codes = np.array([1, 1, 2, 3, 4, 5, 6, 1, 1, 2])
    path = write_mat(tmp_path / "img" / "AB12_img_test_labelled_MN.mat", xy, codes, timestamps=np.full(10, np.nan))
    with pytest.warns(DataWarning, match="1 of 10 samples lost"):
        f = read_lund_file(path)
    assert (f.recording, f.subject, f.stimulus, f.coder, f.fixed) == ("AB12_img_test", "AB12", "img", "MN", False)
    np.testing.assert_allclose(f.gaze.timestamp_s, np.arange(10) / 500.0)  # index / sampFreq despite NaN times
    assert np.isnan(f.gaze.x_px[3]) and np.isnan(f.gaze.y_px[3])
    assert f.gaze.confidence[3] == 0.0 and np.all(np.delete(f.gaze.confidence, 3) == 1.0)
    assert f.gaze.x_px[7] == 0.0 and f.gaze.y_px[7] == 5.0
    np.testing.assert_allclose(f.gaze.x_px[[0, 1, 2]], xy[[0, 1, 2], 0])
    assert list(f.labels) == [LUND_LABELS[c] for c in codes]
    assert len(f.gaze) == 10  # nothing dropped
    np.testing.assert_allclose(f.gaze.extra["pupil_w"], 20.0)
    assert f.camera.fx == pytest.approx(0.67 / (0.38 / 1024))
    assert f.camera.fy == pytest.approx(0.67 / (0.30 / 768))
    assert f.sampling_rate_hz == 500.0


def test_read_file_bad_label_code_names_row(tmp_path):
    path = write_mat(tmp_path / "AB12_img_x_labelled_MN.mat", walk(5), np.array([1, 1, 9, 1, 0]))
    with pytest.raises(GazeassistError, match=r"row 3.*label code 9 is not one of.*\(2 such rows\)") as exc:
        read_lund_file(path)
    assert exc.value.file == str(path) and exc.value.row == 3


def test_read_file_missing_field(tmp_path):
    path = tmp_path / "AB12_img_x_labelled_MN.mat"
    savemat(path, {"ETdata": {"pos": np.ones((3, 6)), "sampFreq": 500}})
    with pytest.raises(GazeassistError, match="no field 'viewDist'"):
        read_lund_file(path)


def test_read_file_bad_geometry(tmp_path):
    path = write_mat(tmp_path / "AB12_img_x_labelled_MN.mat", walk(4), np.ones(4), viewDist=-1.0)
    with pytest.raises(GazeassistError, match="viewDist must be 1 positive"):
        read_lund_file(path)


@pytest.mark.parametrize(
    "content, match",
    [
        pytest.param(b"this is not matlab", "cannot read as a MATLAB file", id="garbage"),
        pytest.param(b"", "cannot read as a MATLAB file", id="empty"),
    ],
)
def test_read_file_garbage(tmp_path, content, match):
    path = tmp_path / "AB12_img_x_labelled_MN.mat"
    path.write_bytes(content)
    with pytest.raises(GazeassistError, match=match):
        read_lund_file(path)


def test_read_file_without_etdata(tmp_path):
    path = tmp_path / "AB12_img_x_labelled_MN.mat"
    savemat(path, {"other": np.ones(3)})
    with pytest.raises(GazeassistError, match="no 'ETdata' struct"):
        read_lund_file(path)


def test_read_missing_file(tmp_path):
    with pytest.raises(GazeassistError, match="file not found"):
        read_lund_file(tmp_path / "AB12_img_x_labelled_MN.mat")


# ------------------------------------------------------------------ pairing
def test_pairing_cuts_to_common_length_with_warning(tmp_path):
    xy = walk(12)
    write_mat(tmp_path / "img" / "AB12_img_x_labelled_MN.mat", xy, np.ones(12))
    write_mat(tmp_path / "img" / "AB12_img_x_labelled_RA.mat", xy[:10], np.full(10, 2))
    write_mat(tmp_path / "dots" / "AB12_trial1_labelled_MN.mat", xy[:6], np.full(6, 4))
    write_mat(tmp_path / "dots" / "AB12_trial1_labelled_RA.mat", xy[:6], np.full(6, 1))
    with pytest.warns(DataWarning, match=r"AB12_img_x.*MN 12, RA 10.*common 10 samples, leaving out 2"):
        recs = read_lund(tmp_path)
    assert [(r.recording, r.stimulus, len(r)) for r in recs] == [("AB12_img_x", "img", 10), ("AB12_trial1", "dots", 6)]
    img = recs[0]
    assert img.coders == ("MN", "RA")
    assert set(img.labels["MN"]) == {"fixation"} and set(img.labels["RA"]) == {"saccade"}
    assert all(len(v) == len(img.gaze) for v in img.labels.values())


def test_pairing_rejects_different_gaze(tmp_path):
    write_mat(tmp_path / "AB12_img_x_labelled_MN.mat", walk(8, seed=1), np.ones(8))
    write_mat(tmp_path / "AB12_img_x_labelled_RA.mat", walk(8, seed=2), np.ones(8))
    with pytest.raises(GazeassistError, match="gaze differs .* at sample 1: not the same recording"):
        read_lund(tmp_path)


def test_recording_with_one_coder_is_left_out_with_warning(tmp_path):
    xy = walk(5)
    write_mat(tmp_path / "AB12_img_x_labelled_MN.mat", xy, np.ones(5))
    write_mat(tmp_path / "AB12_img_x_labelled_RA.mat", xy, np.ones(5))
    write_mat(tmp_path / "CD34_img_y_labelled_MN.mat", xy, np.ones(5))
    with pytest.warns(DataWarning, match=r"1 recording\(s\) lack a coder.*CD34_img_y"):
        recs = read_lund(tmp_path)
    assert [r.recording for r in recs] == ["AB12_img_x"]
    # Without the requirement both are kept.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(read_lund(tmp_path, require_coders=())) == 2


def test_fixed_files_replace_originals_only_when_asked(tmp_path):
    xy = walk(5)
    orig = write_mat(tmp_path / "img" / "AB12_img_x_labelled_MN.mat", xy, np.ones(5))
    write_mat(tmp_path / "img" / "AB12_img_x_labelled_RA.mat", xy, np.ones(5))
    fix = write_mat(tmp_path / "fixed" / "AB12_img_x_labelled_FIX_MN.mat", xy, np.full(5, 2))
    assert orig in find_lund_files(tmp_path) and fix not in find_lund_files(tmp_path)
    assert fix in find_lund_files(tmp_path, use_fixed=True) and orig not in find_lund_files(tmp_path, use_fixed=True)
    (rec,) = read_lund(tmp_path, use_fixed=True)
    assert rec.files["MN"] == fix and set(rec.labels["MN"]) == {"saccade"}


def test_empty_or_missing_folder(tmp_path):
    with pytest.raises(GazeassistError, match="no Lund 2013 files"):
        read_lund(tmp_path)
    with pytest.raises(GazeassistError, match="folder not found"):
        read_lund(tmp_path / "nope")


def test_duplicate_coder_file_is_an_error(tmp_path):
    xy = walk(5)
    a = read_lund_file(write_mat(tmp_path / "a" / "AB12_img_x_labelled_MN.mat", xy, np.ones(5)))
    b = read_lund_file(write_mat(tmp_path / "b" / "AB12_img_x_labelled_MN.mat", xy, np.ones(5)))
    with pytest.raises(GazeassistError, match="several files for one coder"):
        pair_recordings([a, b])


# ------------------------------------------------------------------ the real data
def test_real_lund_data(lund_dir):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", DataWarning)
        recs = read_lund(lund_dir)
    counts = {s: sum(r.stimulus == s for r in recs) for s in ("img", "dots")}
    assert counts == {"img": 14, "dots": 11}  # the subset used in Andersson et al. (2017)
    assert all(r.coders == ("MN", "RA") for r in recs)
    # The two recordings whose coders' files differ in length are cut and reported.
    messages = " ".join(str(w.message) for w in caught)
    assert "TH34_img_vy" in messages and "UL27_trial17" in messages and "samples lost" in messages
    for r in recs:
        assert isinstance(r.camera, CameraModel) and r.camera.resolution == (1024, 768)
        assert r.sampling_rate_hz == 500.0
        np.testing.assert_allclose(np.diff(r.gaze.timestamp_s), 1 / 500.0)
        assert np.all(r.gaze.confidence[r.gaze.lost] == 0) and np.all(r.gaze.confidence[~r.gaze.lost] == 1)
        assert set(np.unique(np.concatenate(list(r.labels.values())))) <= set(LUND_LABELS.values())
    total_lost = sum(int(r.gaze.lost.sum()) for r in recs)
    assert total_lost > 0
    assert str(total_lost) in messages  # the count is in the warning


@pytest.mark.parametrize(
    "override, column",
    [pytest.param({"sampFreq": "fast"}, "sampFreq", id="text-rate"), pytest.param({"pos": "no samples"}, "pos", id="text-pos")],
)
def test_read_file_text_where_numbers_belong_names_the_field(tmp_path, override, column):
    path = write_mat(tmp_path / "AB12_img_x_labelled_MN.mat", walk(4), np.ones(4), **override)
    with pytest.raises(GazeassistError, match="must be numeric") as exc:
        read_lund_file(path)
    assert exc.value.column == column
