"""The CLI entry point: user errors print one escaped line and exit 2."""

from __future__ import annotations

import json

import pytest

from gazeassist.cli import main


def test_user_error_keeps_bracketed_text_and_exits_2(tmp_path, capsys):
    # Vendor column names carry units in brackets ("gaze x [px]"); rich markup must not eat them.
    gaze = tmp_path / "gaze.csv"
    gaze.write_text("timestamp [ns],gaze x [px]\n1,2\n")
    cam = tmp_path / "cam.json"
    cam.write_text(json.dumps({"width": 1280, "height": 720, "K": [[800, 0, 640], [0, 800, 360], [0, 0, 1]], "dist": []}))
    with pytest.raises(SystemExit) as exc:
        main(["detect", str(gaze), "--camera", str(cam), "-o", str(tmp_path / "fix.csv")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "gaze x [px]" in err and "timestamp [ns]" in err
    assert "Traceback" not in err
    assert not (tmp_path / "fix.csv").exists()
