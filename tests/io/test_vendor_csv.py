"""The vendor readers' shared CSV helpers: cut-off files (a last field cut short, NUL tails)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from gazeassist.base import DataWarning
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, read_pupil_gaze_csv
from gazeassist.io.vendor_csv import read_vendor_csv

from test_pupil_export import GAZE_HEADER, _gaze_rows


def _write(path, text: str | bytes):
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return path


def test_last_field_cut_inside_is_dropped_and_counted(tmp_path):
    rows = _gaze_rows(PUPIL_CORE_DEFAULT_CAMERA, n=9)
    assert rows[-1].endswith(",0.99")  # binocular row: gaze_normal1_z is its last field
    cut = rows[-1][:-1]  # the writer stopped inside it: '0.9' would pass for a number
    f = _write(tmp_path / "gaze_positions.csv", GAZE_HEADER + "\n" + "\n".join(rows[:-1]) + "\n" + cut)
    with pytest.warns(DataWarning, match=r"ends inside row 9 .*'0.9' has 1 decimals where the rows before have at least 2.*dropped 1 row"):
        g = read_pupil_gaze_csv(f, (1280, 720))
    assert len(g) == 8


def test_row_with_fewer_fields_at_an_unterminated_end_is_dropped(tmp_path):
    rows = _gaze_rows(PUPIL_CORE_DEFAULT_CAMERA, n=10)
    cut = rows[-1][: rows[-1].index(",", 40)]
    f = _write(tmp_path / "gaze_positions.csv", GAZE_HEADER + "\n" + "\n".join(rows[:-1]) + "\n" + cut)
    with pytest.warns(DataWarning, match=r"ends inside row 10 \(no newline after it, and it has \d+ of the header's 21 fields"):
        g = read_pupil_gaze_csv(f, (1280, 720))
    assert len(g) == 9


@pytest.mark.parametrize("newline", [pytest.param("\n", id="with-newline"), pytest.param("", id="without-newline-but-complete")])
def test_complete_last_row_is_kept(tmp_path, newline):
    # Exported floats are written at full precision: a complete last row is not "short".
    rows = [f"{i},{0.1 + i * 0.0123456789:.10f},{0.5 + i * 0.0011223344:.10f}" for i in range(20)]
    f = _write(tmp_path / "t.csv", "a,b,c\n" + "\n".join(rows) + newline)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DataWarning)
        df = read_vendor_csv(f)
    assert len(df) == 20 and df["c"].iloc[-1] == pytest.approx(0.5 + 19 * 0.0011223344)


def test_nul_filled_tail_is_ignored_and_not_echoed(tmp_path):
    rows = _gaze_rows(PUPIL_CORE_DEFAULT_CAMERA, n=10)
    f = _write(tmp_path / "gaze_positions.csv", (GAZE_HEADER + "\n" + "\n".join(rows) + "\n").encode() + b"\x00" * 300)
    with pytest.warns(DataWarning) as record:
        g = read_pupil_gaze_csv(f, (1280, 720))
    msgs = [str(w.message) for w in record]
    assert msgs == [f"{f}: file ends in 300 NUL bytes (space reserved by a recorder that stopped?); ignored"]
    assert len(g) == 10


def test_nul_bytes_inside_a_cell_are_named_not_echoed(tmp_path):
    rows = _gaze_rows(PUPIL_CORE_DEFAULT_CAMERA, n=10)
    rows[4] = "\x00" * 200 + rows[4][rows[4].index(","):]
    f = _write(tmp_path / "gaze_positions.csv", GAZE_HEADER + "\n" + "\n".join(rows) + "\n")
    with pytest.warns(DataWarning) as record:
        g = read_pupil_gaze_csv(f, (1280, 720))
    msg = " | ".join(str(w.message) for w in record)
    assert "<200 NUL bytes>" in msg and "\x00" not in msg and "\\x00" not in msg and len(msg) < 300
    assert len(g) == 9
    assert np.all(np.diff(g.timestamp_s) > 0)
