"""``gazeassist detect`` and ``gazeassist bench events``: fixation/saccade detection (events/)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from gazeassist.base.errors import GazeassistError
from gazeassist.cli._app import app, bench_app, console


def check_camera(g, cam, gaze_path: Path, camera_path: Path) -> None:
    """:func:`~gazeassist.events.detector.check_camera_matches`, naming both files."""
    from gazeassist.events.detector import check_camera_matches

    try:
        check_camera_matches(g, cam)
    except GazeassistError as exc:
        raise GazeassistError(f"{exc.reason} (gaze file {gaze_path})", file=camera_path) from None


@app.command("detect")
def detect_command(
    gaze: Path = typer.Argument(..., help="Canonical gaze file (timestamp_s, x_px, y_px, confidence), CSV or Parquet; NaN position = lost sample. Per-eye columns (gaze_normal0_x.. or eye0_x_px..) are used for the binocular vote."),
    camera: Path = typer.Option(..., "--camera", help="Camera file the gaze pixels belong to: canonical JSON, Pupil world.intrinsics or Neon scene_camera.json."),
    output: Path = typer.Option(..., "-o", "--output", help="Fixations file to write (.csv or .parquet): start_s, end_s, x_px, y_px, fixation_id, duration_s, n_samples, start_index, end_index."),
    samples_out: Optional[Path] = typer.Option(None, "--samples-out", help="Also write per-sample events (timestamp_s, event), one row per input row in the same order; event is fixation, saccade, pso or noise."),
    method: str = typer.Option("ibmm", "--method", help="Detector: ibmm (2-component Gaussian mixture over velocity, learned per recording), ivt (fixed velocity threshold), idt (dispersion threshold)."),
    velocity_threshold_deg_s: Optional[float] = typer.Option(None, help="(ivt only) Saccade velocity threshold, degrees per second (default 45)."),
    dispersion_threshold_deg: Optional[float] = typer.Option(None, help="(idt only) Largest dispersion in a window lasting --min-duration-s: horizontal plus vertical range of gaze angle, degrees (default 1.0). This sum of ranges is about 1.4x the largest pairwise angle that Pupil's own detector thresholds (its 1.5 is about 2 here)."),
    savgol_window_s: Optional[float] = typer.Option(None, help="(ivt and ibmm) Savitzky-Golay smoothing window of the gaze rays, seconds; 0 = off (default: ibmm 0.02, ivt off)."),
    pso_velocity_fraction: Optional[float] = typer.Option(None, help="(ivt and ibmm) In the per-sample events, a saccade ends at its first velocity minimum below this fraction (0..1) of its peak velocity; the rest is labelled pso (post-saccadic oscillation); 0 = no pso labels (default 0.3). Fixations are unaffected."),
    log_velocity: Optional[bool] = typer.Option(None, "--log-velocity/--linear-velocity", help="(ibmm only) Fit the mixture on log10 velocity (default) or on velocity in deg/s."),
    fit_window_s: Optional[float] = typer.Option(None, help="(ibmm only) Fit the mixture on the first this-many seconds only (a calibration segment), seconds (default: all)."),
    min_threshold_deg_s: Optional[float] = typer.Option(None, help="(ibmm only) Lower clip of the learned threshold, degrees per second (default 30)."),
    max_threshold_deg_s: Optional[float] = typer.Option(None, help="(ibmm only) Upper clip of the learned threshold, degrees per second (default 300)."),
    min_confidence: Optional[float] = typer.Option(None, help="Samples with confidence below this (0..1) are noise (default 0.6)."),
    min_duration_s: Optional[float] = typer.Option(None, help="Shortest fixation kept, seconds; for idt also the window length (default 0.1)."),
    max_duration_s: Optional[float] = typer.Option(None, help="Longer fixations are cut into pieces of at most this, seconds (default 1.0)."),
    max_gap_s: Optional[float] = typer.Option(None, help="Longest gap (blink, lost samples, missing rows) a fixation may span, seconds (default 0.075)."),
    max_hole_s: Optional[float] = typer.Option(None, help="Longest saccade blip filled inside a fixation (and fixation blip inside a saccade), seconds (default 0.012)."),
    merge_angle_deg: Optional[float] = typer.Option(None, help="Largest direction change between two fixation fragments that are merged, degrees (default 0.75)."),
    merge_window_s: Optional[float] = typer.Option(None, help="Stretch at a fragment's end/start whose mean direction is compared when merging, seconds (default 0.05)."),
    binocular: bool = typer.Option(True, "--binocular/--monocular", help="Use per-eye columns, when present, for a per-sample vote (default) or only the world gaze."),
    save_detector: Optional[Path] = typer.Option(None, help="Write the fitted detector (parameters + fitted state) as JSON, e.g. to reuse an I-BMM fit."),
    load_detector: Optional[Path] = typer.Option(None, help="Use a detector saved with --save-detector instead of fitting one (method and parameters come from the file)."),
) -> None:
    """Find fixations (and saccades) in a gaze recording.

    Writes the canonical fixations file and, with --samples-out, the per-sample events.
    Times are seconds, angles degrees, so the same settings work at 120 Hz and 500 Hz.
    Smooth pursuit and VOR count as fixations (they keep one object in view). Parameters
    marked "(... only)" apply to those methods; the rest to all.
    """
    from gazeassist.events import make_detector
    from gazeassist.events import load_detector as _load
    from gazeassist.io import load_camera, read_gaze
    from gazeassist.io.canonical import write_events, write_fixations

    given = {
        "velocity_threshold_deg_s": velocity_threshold_deg_s,
        "dispersion_threshold_deg": dispersion_threshold_deg,
        "savgol_window_s": savgol_window_s,
        "pso_velocity_fraction": pso_velocity_fraction,
        "log_velocity": log_velocity,
        "fit_window_s": fit_window_s,
        "min_threshold_deg_s": min_threshold_deg_s,
        "max_threshold_deg_s": max_threshold_deg_s,
        "min_confidence": min_confidence,
        "min_duration_s": min_duration_s,
        "max_duration_s": max_duration_s,
        "max_gap_s": max_gap_s,
        "max_hole_s": max_hole_s,
        "merge_angle_deg": merge_angle_deg,
        "merge_window_s": merge_window_s,
    }
    params = {k: v for k, v in given.items() if v is not None}
    if not binocular:
        params["binocular"] = False
    for off in ("savgol_window_s", "pso_velocity_fraction"):
        if params.get(off) == 0:
            params[off] = None
    g = read_gaze(gaze)
    cam = load_camera(camera)
    check_camera(g, cam, gaze, camera)
    if load_detector is not None:
        if params:
            raise GazeassistError(f"--load-detector takes its parameters from the file; do not also pass {sorted(params)}", file=load_detector)
        det = _load(load_detector)
        result = det.predict(g, cam)
    else:
        from gazeassist.events import detect_fixations
        from gazeassist.events.detector import REGISTRY

        if method not in REGISTRY:
            raise GazeassistError(f"unknown --method '{method}': choose one of {', '.join(sorted(REGISTRY))}", column="--method")
        allowed = REGISTRY[method].param_names()
        wrong = [k for k in params if k not in allowed]
        if wrong:
            flags = ", ".join("--" + k.replace("_", "-") for k in wrong)
            raise GazeassistError(f"{flags} does not apply to --method {method}", column="--" + wrong[0].replace("_", "-"))
        det = make_detector(method, **params)
        if save_detector is not None:
            det.fit(g, cam)
            result = det.predict(g, cam)
        else:
            result = detect_fixations(g, cam, method=method, **params)
    write_fixations(result.fixations, output)
    if samples_out is not None:
        write_events(result.events, samples_out)
    if save_detector is not None:
        det.save(save_detector)
    ev = result.events.event
    n = max(len(ev), 1)
    share = ", ".join(f"{name} {100.0 * (ev == name).sum() / n:.1f} %" for name in ("fixation", "saccade", "pso", "noise"))
    console.print(f"{len(result.fixations)} fixations in {len(g)} samples ({share}) -> {output}")
    if samples_out is not None:
        console.print(f"per-sample events -> {samples_out}")


@bench_app.command("events")
def bench_events_command(
    hours: float = typer.Option(10.0, help="Length of the synthetic 120 Hz recording, hours (10 h = 4.32 M samples)."),
    pushes: int = typer.Option(1_000_000, help="Samples pushed through the streaming detector for the latency percentiles."),
    repeats: int = typer.Option(3, help="Timed repetitions per batch measurement (the best is reported)."),
    seed: int = typer.Option(0, help="Seed of the synthetic gaze."),
) -> None:
    """Speed of event detection, side by side with an in-run numpy baseline.

    Batch: I-VT, I-DT and I-BMM (fit + predict + fixations) on synthetic 120 Hz gaze,
    against a plain numpy pass over the same arrays (pixels -> rays -> angular velocity),
    and a tuned one (in place, chord angle) as the stricter yardstick.
    Targets: I-VT within 2x, I-BMM within 5x of the plain baseline. Streaming: per-sample push
    latency p50/p99 (target p99 < 50 us), beside a bare Python loop over the same samples.
    """
    from gazeassist.bench.events import run_events_benchmark

    if hours <= 0 or pushes <= 0 or repeats <= 0:
        raise GazeassistError("--hours, --pushes and --repeats must be positive")
    run_events_benchmark(hours=hours, pushes=pushes, repeats=repeats, seed=seed, console=console)
