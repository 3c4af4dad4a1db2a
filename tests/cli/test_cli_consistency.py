"""One spelling per idea across commands: -o/--out, units in flag names, every accepted value in
the help, and tables that stay readable when the output goes to a file or pipe."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from typer.testing import CliRunner

from gazeassist.cli import app

from cli_testutil import commands as _commands

runner = CliRunner()


def test_every_main_output_takes_dash_o_and_out():
    """A command with a main output (a file or folder it writes) spells it -o/--out; old spellings still parse."""
    checked = 0
    for path, cmd in _commands(app):
        for p in cmd.params:
            opts = set(getattr(p, "opts", ()))
            if opts & {"-o", "--out", "--output", "--log"}:
                assert {"-o", "--out"} <= opts, (path, sorted(opts))
                checked += 1
    # demo, simulate, study, detect, label, infer, intent train, live, analyze, convert, obstacle ..., bench labeling
    assert checked >= 12


def test_bench_labeling_takes_dash_o(tmp_path):
    target = tmp_path / "taken"
    target.write_text("x")
    res = runner.invoke(app, ["bench", "labeling", "-o", str(target), "--quick"])
    assert res.exit_code != 0 and "is a file" in str(res.exception)


def test_units_in_flag_names_old_spellings_hidden():
    renamed = {("bench", "sim"): ("--duration-s", "--duration"), ("bench", "live"): ("--duration-s", "--seconds"),
               ("analyze",): ("--kinematic-threshold-s", "--kinematic-threshold")}
    cmds = dict(_commands(app))
    for path, (new, old) in renamed.items():
        params = {o: p for p in cmds[path].params for o in getattr(p, "opts", ())}
        assert new in params and old in params, path
        assert not params[new].hidden and params[old].hidden, path
        res = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
        assert new in res.output and f"{old} " not in res.output.replace(new, "")


def test_bench_sim_old_duration_spelling_still_runs():
    res = runner.invoke(app, ["bench", "sim", "--duration", "1", "--repeats", "1"])
    assert res.exit_code == 0, res.output
    assert "full trial" in res.output


def test_method_lists_match_the_library():
    from gazeassist.cli._app import DETECT_METHODS, LABEL_METHODS
    from gazeassist.events import METHODS
    from gazeassist.labeling import LABELERS

    assert set(DETECT_METHODS) == set(METHODS)
    # oracle needs the true labels (bench labeling runs it); label_fixations refuses it
    assert set(LABEL_METHODS) == set(LABELERS) - {"oracle"}


def test_study_condition_lists_match_the_library():
    """Every condition the study runs is accepted on the command line (the goal-agnostic baseline too)."""
    from gazeassist.cli._app import GOAL_STUDY_CONDITIONS, OBSTACLE_STUDY_CONDITIONS
    from gazeassist.study.agnostic_policy import AGNOSTIC_CONDITION
    from gazeassist.study.goal_policies import GOAL_CONDITIONS
    from gazeassist.study.obstacle_policies import OBSTACLE_CONDITIONS

    assert set(GOAL_STUDY_CONDITIONS) == {"teleoperation", *GOAL_CONDITIONS, AGNOSTIC_CONDITION}
    assert set(OBSTACLE_STUDY_CONDITIONS) == set(OBSTACLE_CONDITIONS)


@pytest.mark.parametrize("args, flag", [(["demo", "--labeler", "oracle"], "--labeler"), (["demo", "--detector", "nope"], "--detector"),
                                        (["label", ".", "--method", "oracle"], "--method"),
                                        (["study", "-o", "x", "--gaze-model", "nope"], "--gaze-model")])
def test_choice_errors_list_every_accepted_value(args, flag):
    res = runner.invoke(app, args)
    assert res.exit_code != 0
    msg = str(res.exception)
    assert msg.startswith(f"{flag} '") and "not one of" in msg
    help_text = runner.invoke(app, [args[0], "--help"], env={"COLUMNS": "400"}).output
    help_text = " ".join(help_text.replace("│", " ").split())  # undo rich's boxes and wrapping
    listed = msg.split("not one of ")[1]
    assert listed in help_text  # the help lists exactly what the error accepts


def test_tables_do_not_squeeze_when_piped(tmp_path):
    """Output to a pipe (no TTY, no COLUMNS): tables keep their natural width, no ellipsised cells."""
    env = {k: v for k, v in os.environ.items() if k not in ("COLUMNS", "LINES")}
    trial = tmp_path / "trial"
    run = lambda *a: subprocess.run([sys.executable, "-m", "gazeassist", *a], capture_output=True, text=True, env=env, timeout=300)
    assert run("simulate", "-o", str(trial)).returncode == 0
    assert run("detect", str(trial / "gaze.csv"), "--camera", str(trial / "camera.json"), "-o", str(trial / "fixations.csv"),
               "--samples-out", str(trial / "events.csv")).returncode == 0
    assert run("label", str(trial), "--fixations", str(trial / "fixations.csv"), "-o", str(trial / "fixations_labeled.csv")).returncode == 0
    proc = run("score", str(trial), str(trial))  # two folders: the pooled row too
    assert proc.returncode == 0, proc.stderr
    assert "…" not in proc.stdout
    header = next(line for line in proc.stdout.splitlines() if "accuracy" in line and "tool-merged" in line)
    assert "tool share labels / ref" in header and "none P / R (n ref)" in header  # one line, not wrapped
    assert max(len(line) for line in proc.stdout.splitlines()) > 80


#: The main input of each command that reads one, as the positional argument (the rule:
#: what the command works on is positional; options only add or override secondary files).
MAIN_INPUTS = {("detect",): "gaze", ("info",): "src", ("convert",): "src", ("label",): "source",
               ("infer",): "trial_dir", ("score",): "trial_dirs", ("analyze",): "trial_dirs",
               ("obstacle", "infer"): "trial_dir", ("track",): "video", ("render-video",): "trial_dir",
               ("train-gaze-model",): "trial_dirs", ("bench", "lund"): "folder", ("bench", "track"): "trial_dir",
               ("console",): "trial_dir"}
#: Old option spellings of a main input: still parsed, hidden from --help.
OLD_INPUT_OPTIONS = {("label",): "--gaze", ("train-gaze-model",): "--trials"}


def test_main_inputs_are_positional_old_option_spellings_hidden():
    cmds = dict(_commands(app))
    for path, name in MAIN_INPUTS.items():
        params = {p.name: p for p in cmds[path].params}
        assert params[name].param_type_name == "argument", (path, name)
    for path, flag in OLD_INPUT_OPTIONS.items():
        params = {o: p for p in cmds[path].params for o in getattr(p, "opts", ())}
        assert params[flag].hidden, (path, flag)
        res = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
        assert res.exit_code == 0 and f"{flag} " not in res.output, path
    # No visible option anywhere is a main-input spelling (an input given as an option by mistake).
    for path, cmd in _commands(app):
        for p in cmd.params:
            if p.param_type_name == "option" and not p.hidden:
                assert not set(p.opts) & {"--gaze", "--input", "--src", "--recording", "--trial-dir"}, (path, p.opts)


def test_no_typer_type_placeholders_in_option_help():
    """Options show plain placeholders (PATH, N, NUM, TEXT; none for flags), never <bool>, <list[Path]>, <float>."""
    import re

    bad = []
    for path, _ in _commands(app):
        out = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "300"}).output
        for line in out.splitlines():
            s = line.strip("│ ")
            if not s.startswith("-") or s.startswith("--help"):
                continue  # arguments keep typer's own column; --help is typer's
            bad += [(path, m) for m in re.findall(r"<(?:bool|int|float|str|path|Path|list\[[^\]]*\])>", line)]
    assert not bad, bad[:10]


def test_folder_outputs_take_overwrite_and_benches_take_dash_o():
    cmds = dict(_commands(app))
    for path in (("demo",), ("simulate",), ("study",), ("obstacle", "study"), ("analyze",), ("convert",)):
        assert "--overwrite" in {o for p in cmds[path].params for o in p.opts}, path
    for path in (("bench", "track"), ("bench", "failure-cues"), ("bench", "labeling"), ("bench", "startup")):
        params = {o: p for p in cmds[path].params for o in p.opts}
        assert {"-o", "--out"} <= set(params), path
        assert "--work" not in params or params["--work"].hidden, path


@pytest.mark.parametrize(("new", "old", "path"), [
    (["--conditions", "teleoperation"], ["-c", "teleoperation"], ("demo",)),
    (["--seed", "3"], ["-n", "3"], ("simulate",)),
])
def test_one_spelling_per_idea_old_spellings_hidden(new, old, path):
    cmds = dict(_commands(app))
    params = {o: p for p in cmds[path].params for o in p.opts}
    assert not params[new[0]].hidden and params[old[0]].hidden
    assert "-n" not in {o for p in cmds[("simulate",)].params if not p.hidden for o in p.opts}  # -n is no count's name


def test_flags_are_never_called_a_column():
    """A command's error about one of its flags names the flag, not "column '--x'" (that is for files)."""
    from cli_testutil import run_main

    for args in (["analyze", ".", "-o", "x", "--fixations", "magic"], ["simulate", "-o", "x", "--console"],
                 ["study", "-o", "x", "--sweep", "2"], ["detect", "nosuch.csv", "-o", "f.csv", "--method", "nope"]):
        proc = run_main(*args)
        assert proc.returncode == 2 and "error:" in proc.stderr and "column '-" not in proc.stderr, (args, proc.stderr)
