"""Format detection, read_recording, summarize and convert across all readers."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gazeassist.base import DataWarning, GazeassistError
from gazeassist.io.canonical import read_fixations, read_gaze, read_joystick
from gazeassist.io.camera_files import load_camera
from gazeassist.io.formats import convert, detect_format, read_recording, summarize
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA

# Fixture writers of the per-format tests (same folder; pytest puts it on sys.path).
from test_harmonic import write_run
from test_neon import write_neon
from test_pupil_export import REAL_EXPORT, write_export
from test_pupil_recording import write_recording
from test_tobii import write_g2, write_g3

pytestmark = pytest.mark.filterwarnings("ignore::gazeassist.base.errors.DataWarning")


@pytest.fixture
def recordings(tmp_path):
    g2 = tmp_path / "g2"
    write_g2(g2 / "segments" / "1" / "livedata.json.gz")
    canon = tmp_path / "canon.csv"
    pd.DataFrame({"timestamp_s": [0.0, 0.01, 0.5], "x_px": [1.0, np.nan, 3.0], "y_px": [1.0, 2.0, 3.0], "confidence": [1.0, 0.0, 0.9]}).to_csv(canon, index=False)
    return {
        "pupil_export": write_export(tmp_path / "export"),
        "pupil_recording": write_recording(tmp_path / "rec"),
        "neon_export": write_neon(tmp_path / "neon"),
        "tobii_g2": g2,
        "tobii_g3": write_g3(tmp_path / "g3"),
        "harmonic": write_run(tmp_path / "harmonic"),
        "canonical": canon,
    }


def test_detects_every_format(recordings):
    for name, path in recordings.items():
        assert detect_format(path) == name, path
    assert detect_format(recordings["tobii_g2"] / "segments" / "1" / "livedata.json.gz") == "tobii_g2"
    assert detect_format(recordings["tobii_g3"] / "gazedata.gz") == "tobii_g3"


def test_unrecognised_inputs_explain_what_was_looked_for(tmp_path):
    with pytest.raises(GazeassistError, match="info.player.json"):
        detect_format(tmp_path)
    (tmp_path / "x.txt").write_text("hello\n")
    with pytest.raises(GazeassistError, match="unrecognised recording file") as exc:
        detect_format(tmp_path / "x.txt")
    assert "x.txt" in str(exc.value)
    with pytest.raises(GazeassistError, match="unknown format"):
        read_recording(tmp_path, format="bogus")


def test_summary_rate_gaps_confidence(recordings):
    s = summarize(read_recording(recordings["canonical"]), gap_s=0.1)
    assert s["n_samples"] == 3 and s["n_gaps"] == 1 and s["longest_gap_s"] == pytest.approx(0.49)
    assert s["lost_fraction"] == pytest.approx(1 / 3) and s["confident_fraction"] == pytest.approx(2 / 3)
    s = summarize(read_recording(recordings["tobii_g2"]))
    assert s["rate_hz"] == pytest.approx(100.0) and s["duration_s"] == pytest.approx(0.09)
    s = summarize(read_recording(recordings["pupil_recording"]))
    assert s["rate_hz"] == pytest.approx(200.0) and s["projection_residual_p95_px"] < 1e-6
    s = summarize(read_recording(recordings["harmonic"]))
    assert s["n_joystick"] == 5 and s["n_robot"] == 4 and s["n_goal_probabilities"] == 2


@pytest.mark.parametrize("table_format", ["csv", "parquet"])
def test_convert_round_trips_through_canonical_readers(recordings, tmp_path, table_format):
    for name, path in recordings.items():
        rec = read_recording(path)
        out = tmp_path / f"out_{name}_{table_format}"
        written = convert(rec, out, table_format=table_format)
        g = read_gaze(written["gaze"])
        np.testing.assert_array_equal(g.timestamp_s, rec.gaze.timestamp_s)
        np.testing.assert_array_equal(g.x_px, rec.gaze.x_px)
        assert set(rec.gaze.extra) <= set(g.extra)
        if rec.camera is not None:
            cam = load_camera(written["camera"])
            np.testing.assert_allclose(cam.K, rec.camera.K)
        if rec.fixations is not None:
            assert len(read_fixations(written["fixations"])) == len(rec.fixations)
        if rec.joystick is not None:
            j = read_joystick(written["joystick"])
            np.testing.assert_array_equal(j.mode, rec.joystick.mode)
        doc = json.loads(written["recording"].read_text())
        assert doc["format"] == name and doc["summary"]["n_samples"] == len(rec.gaze)


@pytest.mark.shared_data("pupil/player_export_binocular")
def test_real_export_detect_and_summary():
    assert detect_format(REAL_EXPORT) == "pupil_export"
    s = summarize(read_recording(REAL_EXPORT, camera=PUPIL_CORE_DEFAULT_CAMERA))
    assert s["n_samples"] == 2054 and s["projection_residual_p95_px"] < 1e-6
    assert s["n_fixations"] == 36 and s["n_blinks"] == 3


from hypothesis import given, settings, strategies as st  # noqa: E402

from gazeassist.io.vendor_csv import norm_to_pixels, sort_dedupe  # noqa: E402


@settings(max_examples=60, deadline=None)
@given(
    t=st.lists(st.integers(0, 30).map(lambda v: v * 0.01), min_size=1, max_size=60),
    seed=st.integers(0, 1000),
)
def test_sort_dedupe_gives_increasing_unique_times_keeping_the_most_confident(t, seed):
    t = np.array(t)
    conf = np.random.default_rng(seed).uniform(0, 1, len(t))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataWarning)
        idx = sort_dedupe(t, conf, "x")
    kept = t[idx]
    assert np.all(np.diff(kept) > 0) and set(kept) == set(t)
    for v, c in zip(kept, conf[idx]):
        assert c == conf[t == v].max()


@given(x=st.floats(-0.5, 1.5), y=st.floats(-0.5, 1.5))
def test_norm_to_pixels_origins(x, y):
    bx, by = norm_to_pixels(np.array([x]), np.array([y]), 1280, 720, origin="bottom-left")
    tx, ty = norm_to_pixels(np.array([x]), np.array([1 - y]), 1280, 720, origin="top-left")
    assert bx[0] == pytest.approx(tx[0]) and by[0] == pytest.approx(ty[0], abs=1e-9)


def test_registry_and_readers_do_not_import_each_other():
    """The readers import the record and the row helpers; only the registry imports readers."""
    import ast

    import gazeassist.io as io_pkg

    root = Path(io_pkg.__file__).parent
    readers = ("pupil_export", "pupil_recording", "neon", "tobii", "harmonic", "canonical_folder", "vendor_csv", "recording", "camera_files", "canonical")
    for name in readers:
        tree = ast.parse((root / f"{name}.py").read_text())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
        imported |= {a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names}
        assert "gazeassist.io.formats" not in imported, f"{name}.py imports the format registry"
    tree = ast.parse((root / "vendor_csv.py").read_text())
    imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module}
    assert not any(m.startswith("gazeassist.io.") and m != "gazeassist.io.canonical" for m in imported)
