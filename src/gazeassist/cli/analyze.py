"""``gazeassist analyze``: glance statistics of trial folders (analysis/)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

from gazeassist.cli._app import app, console


@app.command("analyze")
def analyze(
    trial_dirs: list[Path] = typer.Argument(..., help="Trial folders: joystick.csv, robot.csv and fixations (see --fixations); simulated or converted real recordings."),
    out: Path = typer.Option(..., "--out", "-o", help="Folder for glances.csv, segments.csv, modes.csv, summary.json and the PNG plots."),
    fixations: str = typer.Option("auto", "--fixations", help="Fixation source: labeled (labeled.csv from `gazeassist label`), truth (the simulator's fixations_truth.csv), detect (detect and label here from gaze.csv, keypoints.csv, camera.json), auto (labeled if present, else detect)."),
    goal: Optional[str] = typer.Option(None, "--goal", help="Goal keypoint name for every folder (default: each trial.json's final goal)."),
    labeled_name: str = typer.Option("labeled.csv", "--labeled-name", help="File name of the labeled fixations inside each folder."),
    deadzone: float = typer.Option(0.05, "--deadzone", help="Joystick deflection (0-1) below which there is no input."),
    speed_m_s: float = typer.Option(0.01, "--speed-m-s", help="Tool speed above which the robot counts as moving, m/s."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Write the timeline (one per folder) and per-mode plots."),
) -> None:
    """Planning and monitoring glances, per-mode statistics and object-group shares (seed Sec. 3.2.4).

    A planning glance is tool -> goal -> tool while the robot is still; a monitoring glance
    the same while it moves; repeated monitoring is >= 2 monitoring glances in one control
    segment (a run of joystick input in one mode). The share of fixations on the end
    effector or tool is reported beside the thesis's 68.1 +- 2.1 %.
    """
    import pandas as pd

    from gazeassist.analysis.glances import pool_summaries
    from gazeassist.analysis.trial_dir import analyze_trial_dir
    from gazeassist.report.glance_plots import plot_glance_timeline, plot_mode_bars

    out.mkdir(parents=True, exist_ok=True)
    glances, segments, modes, summaries = [], [], [], {}
    for k, folder in enumerate(trial_dirs):
        name = f"{k:02d}_{folder.name}"
        res, used = analyze_trial_dir(folder, source=fixations, goal=goal, labeled_name=labeled_name, deadzone=deadzone, speed_m_s=speed_m_s)
        for df, acc in ((res.glances, glances), (res.segments, segments), (res.modes, modes)):
            acc.append(df.assign(trial=name))
        summaries[name] = res.summary
        if plots:
            plot_glance_timeline(res, out / f"timeline_{name}.png", title=f"{folder} ({used} fixations, goal {res.summary['goal']})")
        console.print(f"{folder}: {res.summary['n_fixations']} fixations ({used}), {res.summary['n_planning']} planning, "
                      f"{res.summary['n_monitoring']} monitoring glances, tool share {res.summary['tool_share']:.2f}")
    g = pd.concat(glances, ignore_index=True)
    s = pd.concat(segments, ignore_index=True)
    m = pd.concat(modes, ignore_index=True)
    g.to_csv(out / "glances.csv", index=False)
    s.to_csv(out / "segments.csv", index=False)
    per_mode = m.groupby("mode", as_index=False).agg(n_segments=("n_segments", "sum"), input_time_s=("input_time_s", "sum"), n_monitoring=("n_monitoring", "sum"))
    per_mode["monitoring_per_min"] = per_mode["n_monitoring"] / per_mode["input_time_s"].where(per_mode["input_time_s"] > 0) * 60
    rep = s.assign(rep=s["n_monitoring"] >= 2).groupby("mode")["rep"].mean() if len(s) else pd.Series(dtype=float)
    per_mode["share_segments_repeated_monitoring"] = per_mode["mode"].map(rep)
    per_mode.to_csv(out / "modes.csv", index=False)
    pooled = pool_summaries(list(summaries.values()))
    pooled["per_mode"] = per_mode.to_dict(orient="records")
    (out / "summary.json").write_text(json.dumps({"pooled": pooled, "trials": summaries}, indent=2, default=float))
    if plots:
        plot_mode_bars(per_mode, [v["tool_share"] for v in summaries.values()], out / "modes.png")
    console.print(f"{pooled['n_trials']} trials: planning-glance rate {pooled['planning_glance_rate']:.2f} (thesis 0.76), tool share "
                  f"{pooled['tool_share_mean']:.3f} (thesis 0.681 ± 0.021); wrote {out}")
