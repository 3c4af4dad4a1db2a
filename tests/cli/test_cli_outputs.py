"""Every file a command writes is checked on the argument as typed: ``-o dir/`` or an existing
folder is one ``error: ... is a directory`` line (exit 2), before any work."""

from __future__ import annotations

import pytest
from cli_testutil import assert_user_error, commands, run_main

from gazeassist.cli import app

#: (command, arguments it needs before the flag, flag): every file output of the CLI.
FILE_OUTPUTS = [
    (("detect",), ("gaze.csv",), "-o"),
    (("detect",), ("gaze.csv", "-o", "f.csv"), "--samples-out"),
    (("detect",), ("gaze.csv", "-o", "f.csv"), "--save-detector"),
    (("label",), (), "-o"),
    (("infer",), ("trial",), "-o"),
    (("train-gaze-model",), (), "-o"),
    (("obstacle", "infer"), ("trial",), "-o"),
    (("obstacle", "infer"), ("trial",), "--plot"),
    (("score",), ("trial",), "--json"),
    (("track",), ("v.mp4", "--camera", "c.json", "--layout", "l.toml"), "-o"),
    (("track",), ("v.mp4", "--camera", "c.json", "--layout", "l.toml", "-o", "k.csv"), "--poses-out"),
    (("bench", "track"), (), "--json"),
    (("bench", "lund"), (), "--csv"),
    (("bench", "lund"), (), "--held-out-csv"),
    (("bench", "assist"), (), "--csv"),
    (("bench", "gaze-goal"), (), "--csv"),
    (("bench", "gaze-goal"), (), "--json"),
    (("bench", "failure-cues"), (), "--json"),
    (("bench", "console"), (), "--json"),
    (("quality",), ("trial",), "-o"),
    (("export",), ("trial",), "-o"),
    (("bench", "ros"), (), "--json"),
    (("bench", "loop"), (), "--csv"),
    (("bench", "startup"), (), "--json"),
    (("schema",), (), "-o"),
    (("study-protocol",), ("run",), "-o"),
]
#: Commands whose -o/--out is a folder (checked by output_dir: there a trailing slash is what is meant).
FOLDER_OUTPUTS = {("demo",), ("simulate",), ("study",), ("convert",), ("analyze",), ("live",), ("render-video",),
                  ("obstacle", "study"), ("bench", "labeling"), ("bench", "failure-cues"), ("bench", "track"), ("bench", "startup"),
                  ("export-bids",), ("robot-sim",), ("obstacle", "sweep")}


@pytest.mark.parametrize("command, before, flag", FILE_OUTPUTS, ids=[" ".join((*c, f)) for c, _, f in FILE_OUTPUTS])
def test_trailing_slash_and_existing_folder_are_a_directory(tmp_path, monkeypatch, command, before, flag):
    words = (*command, *before)
    monkeypatch.chdir(tmp_path)  # nothing may be written, but if it were, it lands here
    (tmp_path / "taken").mkdir()
    for target in ("notyet/", "taken/", "taken"):
        proc = run_main(*words, flag, target)
        assert_user_error(proc, f"{flag} is a directory", "give a file name inside it")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]  # nothing written, no folder made
    assert list((tmp_path / "taken").iterdir()) == []


def test_the_flag_is_named_as_typed(tmp_path):
    assert_user_error(run_main("detect", "gaze.csv", "--out", str(tmp_path) + "/"), "--out is a directory", "fixations.csv")
    assert_user_error(run_main("infer", "trial", "--output", str(tmp_path)), "--output is a directory", "belief.csv")


def test_a_file_in_place_of_the_parent_folder(tmp_path):
    (tmp_path / "file").write_text("x")
    assert_user_error(run_main("score", "trial", "--json", str(tmp_path / "file" / "s.json")), "--json", "is a file, so no folder can be made there")


def test_every_output_flag_is_listed_as_a_file_or_a_folder():
    """A new file-writing flag must join FILE_OUTPUTS (and so use file_option), a folder FOLDER_OUTPUTS."""
    writes = {"-o", "--csv", "--json", "--plot", "--poses-out", "--samples-out", "--save-detector", "--held-out-csv"}
    files = {(c, f) for c, _, f in FILE_OUTPUTS}
    found_files, found_folders = set(), set()
    for path, cmd in commands(app):
        for p in cmd.params:
            hit = set(getattr(p, "opts", ())) & writes
            if not hit or getattr(p, "is_flag", False):
                continue  # e.g. `info --json` prints JSON, writes nothing
            flag = "-o" if "-o" in hit else hit.pop()
            (found_folders if (tuple(path), flag) not in files and tuple(path) in FOLDER_OUTPUTS else found_files).add((tuple(path), flag))
    assert found_files == files, (sorted(found_files - files), sorted(files - found_files))
    assert {c for c, _ in found_folders} == FOLDER_OUTPUTS
