"""``gazeassist label`` and ``gazeassist bench labeling``: semantic gaze labeling (labeling/)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gazeassist.base.errors import GazeassistError
from gazeassist.cli._app import app, bench_app, choice_option, console, file_option, output_dir, output_file, ranged_option

from gazeassist.cli._app import LABEL_METHODS as _METHODS  # noqa: E402
from gazeassist.cli.detect import timestamp_unit_option  # noqa: E402


def _trial_file(folder: Optional[Path], given: Optional[Path], name: str, option: str) -> Path:
    """An input file: given explicitly, else the canonical name inside FOLDER (CSV or Parquet)."""
    from gazeassist.io.canonical_names import find_file

    if given is not None:
        return given
    column = option if option.startswith("--") else None
    if folder is None:
        raise GazeassistError(f"give a recording folder holding {name}, or {option}", column=column)
    path = folder / name
    if not path.exists() and name.endswith(".csv"):
        path = find_file(folder, name[: -len(".csv")]) or path
    if not path.exists():
        raise GazeassistError(f"{name} not found in {folder}; give {option}", file=folder, column=column)
    return path


@app.command("label")
def label_command(
    source: Optional[Path] = typer.Argument(None, metavar="[TRIAL_DIR|GAZE]", help="The input: a recording folder with the canonical gaze.csv, keypoints.csv and camera.json (e.g. a trial written by `gazeassist demo` or `gazeassist simulate`; the options below override single files), or a canonical gaze file (timestamp_s, x_px, y_px, confidence; CSV or Parquet) with --keypoints and --camera."),
    gaze: Optional[Path] = typer.Option(None, "--gaze", hidden=True, help="Old spelling of the GAZE argument (still accepted)."),
    keypoints: Optional[Path] = typer.Option(None, "--keypoints", help="Canonical keypoints file (timestamp_s, name, x_px, y_px). Default FOLDER/keypoints.csv."),
    camera: Optional[Path] = typer.Option(None, "--camera", help="Camera file: canonical JSON, Pupil world.intrinsics or Neon scene_camera.json. Default FOLDER/camera.json."),
    output: Optional[Path] = file_option(None, "-o", "--out", "--output", example="fixations_labeled.csv", help="Labeled fixations file to write (.csv or .parquet). Default FOLDER/fixations_labeled.csv, the canonical name that `score`, `analyze`, `infer` and `console` read."),
    fixations: Optional[Path] = typer.Option(None, "--fixations", help="Canonical fixations file; without it the default event detector runs first."),
    method: Optional[str] = choice_option(None, "--method", choices=_METHODS, help="Labeler (oracle needs the true labels: only in `gazeassist bench labeling`). Default (the library's, gazeassist.labeling.DEFAULT_METHOD) hmm: position and velocity spreads, stickiness, the 'none' state and a calibration rotation fitted by EM on this recording (no labelled data)."),
    gamma: Optional[float] = ranged_option(None, "--gamma", lo=0.0, hi=1.0, help="Position weight in [0, 1] (cost = gamma*position + (1-gamma)*velocity) for viterbi, offset, sequential; default their benchmark-chosen value. Not for hmm (it fits its own)."),
    none_threshold_deg: Optional[float] = ranged_option(None, "--none-threshold-deg", lo=0.0, hi=180.0, lo_open=True, help="Force 'none' when the fixation is farther than this from every keypoint, degrees (default: off; hmm has 'none' as a state)."),
    glances: bool = typer.Option(False, "--glances", help="Fuse adjacent fixations with the same label into glances before writing."),
    timestamp_unit: str = timestamp_unit_option(),
) -> None:
    """Label each fixation with the scene keypoint it looks at (or 'none').

    Writes the canonical labeled-fixations file: the fixation columns plus 'label' (a keypoint name or 'none') and one 'p_<name>' marginal-probability column per keypoint, rows in time order. `gazeassist label TRIAL_DIR` with no options labels a simulated trial exactly as `gazeassist demo` does.
    """
    from gazeassist.cli.detect import checked_gaze
    from gazeassist.events import detect_fixations
    from gazeassist.io import load_camera, read_fixations, read_gaze, read_keypoints, write_fixations
    from gazeassist.io.canonical_names import FILE_NAMES, LABELED_FIXATIONS, default_path
    from gazeassist.labeling import DEFAULT_METHOD, fuse_glances, label_fixations

    folder = None
    if source is not None:
        if source.is_dir():
            folder = source
        elif gaze is not None:
            raise GazeassistError("give the gaze file once: as the GAZE argument or as --gaze (its old spelling), not both", file=source)
        elif not source.exists():
            raise GazeassistError("no such trial folder or gaze file", file=source)
        else:
            gaze = source
    method = DEFAULT_METHOD if method is None else method
    if method not in _METHODS:
        raise GazeassistError(f"unknown --method '{method}'; choose one of {', '.join(_METHODS)}", column="method")
    gaze = _trial_file(folder, gaze, FILE_NAMES["gaze"], "a GAZE file")
    keypoints = _trial_file(folder, keypoints, FILE_NAMES["keypoints"], "--keypoints")
    camera = _trial_file(folder, camera, FILE_NAMES["camera"], "--camera")
    if output is None:
        if folder is None:
            raise GazeassistError(f"give -o/--out (or a recording folder, where {FILE_NAMES['labeled_fixations']} is written)", column="output")
        output = default_path(folder, LABELED_FIXATIONS)
    output = output_file(output, "-o/--output")  # before any reading
    g = read_gaze(gaze)
    kp = read_keypoints(keypoints)
    cam = load_camera(camera)
    g, _ = checked_gaze(g, cam, gaze, camera, timestamp_unit=timestamp_unit)  # wrong pixels -> wrong rays -> wrong labels
    fx = read_fixations(fixations) if fixations is not None else detect_fixations(g, cam).fixations
    try:
        labeled = label_fixations(fx, g, kp, cam, method=method, gamma=gamma, none_threshold=none_threshold_deg)
    except GazeassistError as exc:
        # The library does not know file names: point keypoint problems at the file.
        if exc.file is None and exc.column in ("name", "timestamp_s"):
            raise GazeassistError(exc.reason, file=keypoints, row=exc.row, column=exc.column) from None
        raise
    if glances:
        labeled = fuse_glances(labeled)
    write_fixations(labeled, output)
    counts = {}
    for lab in labeled.extra["label"]:
        counts[lab] = counts.get(lab, 0) + 1
    summary = ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: -kv[1]))
    what = "glances" if glances else "fixations"
    console.print(f"labeled {len(labeled)} {what} ({method}): {summary} -> {output}")


def _csv_list(text: str, kind, option: str) -> tuple:
    """A comma-separated option as a tuple of ``kind``; a bad item is a one-line error naming the option."""
    try:
        items = tuple(kind(x.strip()) for x in text.split(",") if x.strip())
    except ValueError:
        raise GazeassistError(f"{option}: expected comma-separated values, got {text!r}", column=option) from None
    if not items:
        raise GazeassistError(f"{option}: give at least one value", column=option)
    return items


@bench_app.command("labeling")
def bench_labeling_command(
    out: Path = typer.Option(Path("bench_labeling"), "-o", "--out", help="Folder for the CSV tables and the PNG plot (default ./bench_labeling)."),
    trajectories: Optional[int] = typer.Option(None, "--trajectories", min=1, help="Synthetic trajectories per offset (default 200 of 1000 samples, as the seed; 40 with --quick)."),
    quick: bool = typer.Option(False, "--quick", help="Small run: 40 trajectories, 5° offset steps, 10 k fixations for the speed section."),
    speed_fixations: Optional[int] = typer.Option(None, "--speed-fixations", min=100, help="Fixations for the speed section (default 100 000; 10 000 with --quick)."),
    skip_speed: bool = typer.Option(False, "--skip-speed", help="Only the accuracy sweep."),
    seed: int = typer.Option(0, "--seed", help="Random seed (fixed so runs are reproducible)."),
    step_deg: Optional[float] = typer.Option(None, "--step-deg", min=0.1, help="Offset step of the sweep, degrees (default 2.5; 5 with --quick)."),
    task: bool = typer.Option(False, "--task", help="Instead: the held-out protocol on the simulated eating task (every shipped scenario; design seed vs report seed, in-sample and held out side by side; accuracy, tool share, none precision/recall, paired per-user test)."),
    users: int = typer.Option(8, "--users", min=2, help="--task: simulated users per set and scenario."),
    trials: int = typer.Option(3, "--trials", min=1, help="--task: trials per user."),
    design_seed: Optional[int] = typer.Option(None, "--design-seed", help="--task: study master seed of the design set (default 0, the trials the default labeler was designed on)."),
    report_seed: Optional[int] = typer.Option(None, "--report-seed", help="--task: study master seed of the held-out set (default 1: fresh users and trials)."),
    offset_sweep: bool = typer.Option(False, "--offset-sweep", help="Instead: accuracy vs tracker rotation offset on the eating task under the default (taskstate) gaze generator, in the default and the crowded scene (objects packed together, extent, parallax); design seed vs report seeds; table, CSVs (incl. confusions) and PNG."),
    offsets: str = typer.Option("0.5,1,2,4,8,16", "--offsets", help="--offset-sweep: tracker rotation offsets, degrees, comma-separated."),
    scenarios: str = typer.Option("default,crowded", "--scenarios", help="--offset-sweep: scenarios, comma-separated."),
    report_seeds: str = typer.Option("11,12", "--report-seeds", help="--offset-sweep: study master seeds of the held-out sets, comma-separated (--design-seed: the design set, default 0)."),
) -> None:
    """Labeling accuracy vs gaze offset (seed Fig. 4.4) and labeling speed.

    Accuracy: position-only, sequential, oracle, Viterbi and offset-estimating Viterbi on the seed's synthetic trajectories, on the true segmentation and on fixations found by the event detector; CSV + PNG.

    Speed: Viterbi + marginals on many fixations x 10 keypoints beside the in-run cost of the position features; streaming per-fixation latency (HMM default and fixed-gamma Viterbi side by side).

    With --task: the held-out protocol on the simulated eating task (see gazeassist.bench.labeling).
    """
    output_dir(out, "-o/--out")  # before any work
    from gazeassist.bench.labeling import TASK_DESIGN_SEED, TASK_REPORT_SEED, run_labeling_benchmark, run_task_benchmark

    if offset_sweep:
        from gazeassist.bench.labeling import SWEEP_DESIGN_SEED, run_sweep_benchmark

        run_sweep_benchmark(out, scenarios=_csv_list(scenarios, str, "--scenarios"), offsets_deg=_csv_list(offsets, float, "--offsets"),
                            n_users=users, n_trials=trials, design_seed=SWEEP_DESIGN_SEED if design_seed is None else design_seed,
                            report_seeds=_csv_list(report_seeds, int, "--report-seeds"), console=console)
        return
    if task:
        run_task_benchmark(out, n_users=users, n_trials=trials, design_seed=TASK_DESIGN_SEED if design_seed is None else design_seed,
                           report_seed=TASK_REPORT_SEED if report_seed is None else report_seed, console=console)
        return

    if trajectories is None:
        trajectories = 40 if quick else 200
    run_labeling_benchmark(out, trajectories=trajectories, quick=quick, speed_fixations=speed_fixations, skip_speed=skip_speed, seed=seed, step_deg=step_deg, console=console)
