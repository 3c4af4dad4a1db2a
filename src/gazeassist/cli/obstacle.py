"""``gazeassist obstacle study|sweep|infer``: the responsive obstacle-avoidance study, its sweep and its offline scoring.

``gazeassist obstacle study`` is what ``gazeassist study --design obstacle`` runs (the goal
study's command can hand over to :func:`study_command`).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn
from rich.table import Table

from gazeassist.base.errors import GazeassistError
from gazeassist.cli._app import OBSTACLE_STUDY_CONDITIONS, app, choice_option, console, file_option, list_choice_option, ranged_option, vector_option
from gazeassist.cli._outputs import overwrite_option
from gazeassist.cli._progress import progress as progress_lines

obstacle_app = typer.Typer(help="Responsive obstacle avoidance: gaze-derived concern widens the robot's margin (seed Sec. 5.4).",
                           no_args_is_help=True)
app.add_typer(obstacle_app, name="obstacle")


#: The obstacle design's defaults, the same whether it is started as `study --design obstacle` or `obstacle study`.
DEFAULTS = {"users": 6, "trials": 1, "workers": 0, "train_users": 3, "scenario": "precarious", "scene": "single"}
#: Help of ``--scene`` (study and sweep).
SCENE_HELP = ("single: one box per trial, made safe or precarious on paired seeds; pair: a safe and a precarious box "
              "both beside the fork's path in every trial (which is which drawn per trial): distance cannot tell them apart.")


def run_with_progress(claim, label: str, workers: int, run):
    """The shared body of ``obstacle study`` and ``sweep``: resolve ``workers`` (0 = one per
    available CPU), start the claimed output folder, and call ``run(workers, on_done)`` under a
    progress bar that ``on_done(done, total, description)`` moves. Returns what ``run`` returns."""
    if workers == 0:
        from gazeassist.study.goal_study import default_workers

        workers = default_workers()
    claim.begin()
    with progress_lines(label, TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                        console=console, transient=True) as prog:
        task = prog.add_task(label, total=None)

        def on_done(done: int, total: int, desc: str) -> None:
            prog.update(task, completed=done, total=total, description=desc)

        return run(workers, on_done)


def study_command(out: Path, *, claim=None, overwrite: bool = False, obstacle: str = "both", users: int = DEFAULTS["users"],
                  trials: int = DEFAULTS["trials"], conditions: str | None = None, gaze_link: str = "linked",
                  workers: int = DEFAULTS["workers"], dask: str | None = None, seed: int = 0,
                  scenario: str = DEFAULTS["scenario"], train_users: int = DEFAULTS["train_users"],
                  scene: str = DEFAULTS["scene"]) -> None:
    """The one obstacle-study entry point (``study --design obstacle`` and its alias ``obstacle study``).

    Writes OUT/metrics.json, trials.csv, concern logs, plots, report.html and manifest.json.
    ``workers`` 0 = one per available CPU.
    """
    from gazeassist.cli._outputs import claim_output_dir

    if claim is None:
        claim = claim_output_dir(out, "-o/--out", command="obstacle study", overwrite=overwrite, owned_dirs=("trials", "concern"))
    kinds = {"both": ("safe", "precarious"), "safe": ("safe",), "precarious": ("precarious",)}.get(obstacle)
    if kinds is None:
        raise GazeassistError(f"--obstacle must be safe, precarious or both, got '{obstacle}'", column="obstacle")
    from gazeassist.report.obstacle_plots import plot_concern_pair, plot_study
    from gazeassist.study.obstacle_study import DEFAULT_CONDITIONS, ObstacleStudyConfig, run_obstacle_study

    conds = tuple(c.strip() for c in conditions.split(",") if c.strip()) if conditions else DEFAULT_CONDITIONS
    if scene == "pair" and obstacle != "both":
        raise GazeassistError("--scene pair has both kinds in every trial: leave --obstacle at both", column="--obstacle")
    cfg = ObstacleStudyConfig(n_users=users, n_trials=trials, conditions=conds, kinds=kinds, gaze_link=gaze_link,
                              scenario=scenario, seed=seed, n_train_users=train_users, scene=scene)
    res = run_with_progress(claim, "obstacle study", workers,
                            lambda w, on_done: run_obstacle_study(cfg, workers=w, dask_address=dask, on_done=on_done))
    res.save(out)
    plot_study(res.table, out / "obstacle_study.png")
    pair = [t for t in res.kept if t.endswith("_fixed") or t.endswith("_gaze")]
    if len(pair) == 2:
        fixed = next(t for t in pair if t.endswith("_fixed"))
        gaze = next(t for t in pair if t.endswith("_gaze"))
        plot_concern_pair({"fixed": (res.logs[fixed], res.kept[fixed]["result"], None),
                           "gaze": (res.logs[gaze], res.kept[gaze]["result"], res.kept[gaze].get("fixations"))},
                          out / "beta_over_time.png")
    tab = Table(title=f"obstacle study ({gaze_link} gaze): {users} users x {trials} trials")
    for col in ("condition", "kind", "n", "knock-overs", "min clearance cm", "time s", "success"):
        tab.add_column(col)
    for cond, kinds_d in res.summary.items():
        for kind, s in kinds_d.items():
            tab.add_row(cond, kind, str(s["n_trials"]), f"{s['knockovers']} ({s['knockover_rate']:.0%})",
                        f"{100 * s['min_clearance_m_mean']:.1f}", f"{s['completion_time_s_mean']:.1f}", f"{s['success_rate']:.0%}")
    console.print(tab)
    console.print("clearance in cm, as in obstacle_study.png and report.html (metrics.json keeps metres: min_clearance_m_mean)",
                  highlight=False)
    from gazeassist.report.obstacle_report import write_obstacle_report

    claim.stamp_json("metrics.json", seeds={"seed": seed})
    report = write_obstacle_report(res, out, provenance=claim.provenance(seeds={"seed": seed}))
    claim.finish(seeds={"seed": seed})
    console.print(f"wrote {out / 'metrics.json'}; report: {report.resolve()}")


@obstacle_app.command("study")
def study(
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (metrics.json, trials.csv, concern/, plots, report.html)."),
    obstacle: str = choice_option("both", "--obstacle", choices=("safe", "precarious", "both"), help="Obstacle kind(s) (both: paired on the same seeds)."),
    users: int = ranged_option(DEFAULTS["users"], "--users", lo=1, help="Simulated users in the evaluation (training users are extra)."),
    trials: int = ranged_option(DEFAULTS["trials"], "--trials", lo=1, help="Trials per user, condition and obstacle kind."),
    conditions: Optional[str] = list_choice_option(None, "--conditions", choices=OBSTACLE_STUDY_CONDITIONS, help="Conditions (default: none, fixed, distance, gaze)."),
    gaze_link: str = choice_option("linked", "--gaze-link", choices=("linked", "unrelated"), help="linked: worried glances only at a precarious obstacle; unrelated: glances depend on closeness only (the honesty check)."),
    workers: int = ranged_option(DEFAULTS["workers"], "--workers", lo=0, help="Local worker processes (0 = one per available CPU, 1 = serial)."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Dask scheduler address (runs the trials there instead of locally)."),
    seed: int = ranged_option(0, "--seed", lo=0, help="Master seed (users, sessions, trials)."),
    scenario: str = typer.Option(DEFAULTS["scenario"], "--scenario", help="Scene with an obstacle (shipped name or TOML); its box is made safe or precarious."),
    train_users: int = ranged_option(DEFAULTS["train_users"], "--train-users", lo=1, help="Held-out users that fit the gaze baseline and the learned score."),
    scene: str = choice_option(DEFAULTS["scene"], "--scene", choices=("single", "pair"), help=SCENE_HELP),
    overwrite: bool = overwrite_option(),
) -> None:
    """Run the obstacle study: conditions x obstacle kinds x simulated users, paired statistics.

    Conditions: none (teleoperation), fixed (goal assistance + fixed obstacle cost),
    distance (beta from the end-effector distance), gaze (beta from the gaze concern score),
    learned (beta from the logistic concern score), gaze+distance (beta from the larger of
    the gaze and distance scores: gaze adds to distance). Writes OUT/metrics.json with per-condition
    and per-kind knockovers, collisions, min_clearance_m_mean, completion_time_s_mean,
    success_rate, n_trials and the paired tests; OUT/trials.csv; OUT/concern/<trial>.csv
    (r and beta per control step); OUT/obstacle_study.png and OUT/beta_over_time.png.
    """
    study_command(out, overwrite=overwrite, obstacle=obstacle, users=users, trials=trials, conditions=conditions, gaze_link=gaze_link,
                  workers=workers, dask=dask, seed=seed, scenario=scenario, train_users=train_users, scene=scene)


def _seed_list(text: str, flag: str) -> list[int]:
    """Comma-separated non-negative integer seeds; a clear error naming the flag otherwise."""
    try:
        seeds = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        seeds = []
    if not seeds or any(s < 0 for s in seeds):
        raise GazeassistError(f"{flag} takes comma-separated non-negative integers, got '{text}'", column=flag)
    if len(set(seeds)) != len(seeds):
        raise GazeassistError(f"{flag} repeats a seed: '{text}'", column=flag)
    return seeds


#: Sweep grids by name: ``default`` (:data:`~gazeassist.study.obstacle_sweep.DEFAULT_GRID`) and
#: ``small`` (two fixed margins, one distance reference, one gamma: quick checks and tests).
SWEEP_GRIDS = ("default", "small")


def _grid(name: str) -> dict:
    from gazeassist.study.obstacle_sweep import DEFAULT_GRID

    if name == "small":
        return {"fixed": [{"margin_m": 0.02}, {"margin_m": 0.06}], "distance": [{"distance_reference_m": 0.10}],
                "gaze": [{"gamma": 1.05}]}
    return DEFAULT_GRID


@obstacle_app.command("sweep")
def sweep(
    out: Path = typer.Option(..., "--out", "-o", help="Output folder (trials.csv, points.csv, pareto.csv, matched_cost.csv, cost_harm.png, metrics.json)."),
    design_seeds: str = typer.Option("100", "--design-seeds", help="Master seeds the settings are chosen on (comma-separated)."),
    seeds: str = typer.Option("101,102,103", "--seeds", help="Fresh master seeds the chosen settings and the fronts are reported on (comma-separated, none of the design seeds)."),
    users: int = ranged_option(DEFAULTS["users"], "--users", lo=1, help="Simulated users per seed (training users are extra)."),
    trials: int = ranged_option(DEFAULTS["trials"], "--trials", lo=1, help="Trials per user, setting and obstacle kind."),
    train_users: int = ranged_option(DEFAULTS["train_users"], "--train-users", lo=1, help="Held-out users per seed that fit the gaze baseline share."),
    gaze_link: str = choice_option("linked", "--gaze-link", choices=("linked", "unrelated"), help="linked: worried glances only at a precarious obstacle; unrelated: closeness alone (the honesty control)."),
    grid: str = choice_option("default", "--grid", choices=SWEEP_GRIDS, help="Settings swept: default (fixed margin 2-8 cm, distance reference 6-15 cm, gamma 1.02-1.1) or small."),
    slack: float = ranged_option(1.2, "--slack", lo=1.0, help="A setting is affordable on the design seeds when its safe time is within this factor of the fastest assisted setting's."),
    workers: int = ranged_option(DEFAULTS["workers"], "--workers", lo=0, help="Local worker processes (0 = one per available CPU, 1 = serial)."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Dask scheduler address (runs the trials there instead of locally)."),
    scenario: str = typer.Option(DEFAULTS["scenario"], "--scenario", help="Scene with an obstacle (shipped name or TOML); its box is made safe or precarious."),
    scene: str = choice_option(DEFAULTS["scene"], "--scene", choices=("single", "pair"), help=SCENE_HELP),
    overwrite: bool = overwrite_option(),
) -> None:
    """Sweep each condition's setting on design seeds, choose there, report on fresh seeds at matched cost.

    Every setting of the grid (fixed: margin; distance: reference distance; gaze: gamma) and
    no assistance run on the same users, trials, hidden margins and obstacle places (both
    kinds, paired) on every seed. Each condition's setting is chosen on the design seeds
    (fewest precarious knock-overs among the settings whose safe-obstacle time is within
    --slack of the fastest assisted one); the report seeds give the held-out results of the
    chosen settings (paired tests across users), each condition's Pareto front of safe time
    (cost) against knock-over rate (harm), and the lowest knock-over rate each condition
    reaches within time budgets (matched cost). Writes OUT/trials.csv (every trial, with
    seed_set, master_seed, setting, hidden_margin_m, start_clearance_m), points.csv,
    pareto.csv, matched_cost.csv, cost_harm.png, metrics.json and manifest.json.
    """
    import json

    from gazeassist.base.atomic_files import write_text_atomic
    from gazeassist.base.jsonable import json_default
    from gazeassist.cli._outputs import claim_output_dir
    from gazeassist.study.obstacle_study import ObstacleStudyConfig
    from gazeassist.study.obstacle_sweep import run_obstacle_sweep, sweep_arms

    claim = claim_output_dir(out, "-o/--out", command="obstacle sweep", overwrite=overwrite)
    design, report = _seed_list(design_seeds, "--design-seeds"), _seed_list(seeds, "--seeds")
    both = sorted(set(design) & set(report))
    if both:
        raise GazeassistError(f"--seeds must be fresh: {both} also in --design-seeds", column="--seeds")
    the_grid = _grid(grid)
    cfg = ObstacleStudyConfig(n_users=users, n_trials=trials, gaze_link=gaze_link, scenario=scenario, n_train_users=train_users,
                              conditions=tuple(the_grid), scene=scene)
    res = run_with_progress(claim, "obstacle sweep", workers,
                            lambda w, on_done: run_obstacle_sweep(cfg, design, report, grid=the_grid, slack=slack, workers=w,
                                                                  dask_address=dask, on_done=on_done))
    write_sweep_tables(out, res)
    metrics = res["metrics"]
    metrics["config"] = {"users": users, "trials": trials, "train_users": train_users, "gaze_link": gaze_link, "scenario": scenario,
                         "scene": scene,
                         "grid": grid, "grid_settings": the_grid, "design_seeds": design, "report_seeds": report,
                         "n_arms": len(sweep_arms(the_grid, cfg.params)), "workers": workers, "dask": dask}
    write_text_atomic(out / "metrics.json", json.dumps(metrics, indent=2, default=json_default))
    claim.stamp_json("metrics.json", seeds={"design_seeds": design, "report_seeds": report})
    tab = Table(title=f"obstacle sweep ({gaze_link} gaze): chosen on seeds {design}, held out on {report}")
    for col in ("condition", "chosen setting", "knock-overs (precarious)", "safe time s"):
        tab.add_column(col)
    for cond, kinds_d in metrics["held_out"]["summary"].items():
        # the pair scene has both boxes in every trial: its knock-overs and its time are the same trials'
        pre, safe = kinds_d.get("precarious", kinds_d.get("pair", {})), kinds_d.get("safe", kinds_d.get("pair", {}))
        tab.add_row(cond, metrics["chosen_names"].get(cond, "-"), f"{pre.get('knockovers', 0)}/{pre.get('n_trials', 0)}",
                    f"{safe.get('completion_time_s_mean', float('nan')):.2f}")
    console.print(tab)
    claim.finish(seeds={"design_seeds": design, "report_seeds": report})
    console.print(f"wrote {out / 'metrics.json'} ({metrics['n_trials']} trials, {metrics['wall_time_s']:.0f} s); plot: {out / 'cost_harm.png'}")


def write_sweep_tables(out: Path, res: dict) -> None:
    """A sweep's tables and plot (:func:`~gazeassist.study.obstacle_sweep.run_obstacle_sweep`'s or
    :func:`~gazeassist.study.obstacle_sweep.summarize_sweep`'s result): trials.csv, points.csv,
    pareto.csv, matched_cost.csv and cost_harm.png in ``out``."""
    import json

    from gazeassist.report.obstacle_plots import plot_cost_harm

    out.mkdir(parents=True, exist_ok=True)
    res["trials"].to_csv(out / "trials.csv", index=False)
    as_json = lambda df: df.assign(setting_values=[json.dumps(v, sort_keys=True) for v in df["setting_values"]])  # noqa: E731
    as_json(res["points"]).to_csv(out / "points.csv", index=False)
    if len(res["pareto"]):
        as_json(res["pareto"]).to_csv(out / "pareto.csv", index=False)
    else:
        (out / "pareto.csv").write_text("seed_set,condition,setting,safe_time_s,knockover_rate\n")
    res["matched_cost"].to_csv(out / "matched_cost.csv", index=False)
    scene = "pair" if "pair" in set(res["trials"]["kind"]) else "single"
    plot_cost_harm(res["points"], res["pareto"], res["metrics"]["chosen_names"], out / "cost_harm.png", scene=scene)


@obstacle_app.command("infer")
def infer(
    trial_dir: Path = typer.Argument(..., help="A trial folder of canonical files (gaze, keypoints, camera, joystick, robot, trial.json)."),
    out: Path = file_option(Path("concern.csv"), "--out", "-o", example="concern.csv", help="Output CSV: timestamp_s, r, beta, margin_m, tip_distance_m, clearance_m, obstacle_fixation."),
    score: str = choice_option("window", "--score", choices=("window", "learned", "distance"), help="window (share vs baseline), learned (needs --model-file) or distance."),
    model_file: Optional[Path] = typer.Option(None, "--model-file", help="A saved concern model (JSON from WindowShareConcern/LearnedConcern.save)."),
    baseline_share: Optional[float] = typer.Option(None, "--baseline-share", help="Usual share of fixation time on the obstacle (window score)."),
    obstacle_center: Optional[str] = vector_option(None, "--obstacle-center-m", "--obstacle-center", help="x,y,z of the obstacle box centre (m, base frame) when the trial's scenario has none."),
    obstacle_size: Optional[str] = vector_option(None, "--obstacle-size-m", "--obstacle-size", positive=True, help="x,y,z full size of the obstacle box (m)."),
    plot: Optional[Path] = file_option(None, "--plot", example="concern.png", help="Also write the concern/beta-over-time plot (PNG)."),
) -> None:
    """Concern score and beta per control step of a recorded or simulated trial (offline, as the closed loop computes them)."""
    from gazeassist.study.obstacle_study import infer_concern

    def vec(s, name):
        if s is None:
            return None
        try:
            v = [float(x) for x in s.split(",")]
        except ValueError:
            v = []
        if len(v) != 3:
            raise GazeassistError(f"{name} takes three comma-separated numbers, got '{s}'", column=name)
        return v

    df = infer_concern(trial_dir, score=score, model_file=model_file, baseline_share=baseline_share,
                       obstacle_center_m=vec(obstacle_center, "--obstacle-center-m"), obstacle_size_m=vec(obstacle_size, "--obstacle-size-m"))
    out.parent.mkdir(parents=True, exist_ok=True)
    df.to_csv(out, index=False)
    console.print(f"wrote {out} ({len(df)} control steps; beta {df['beta'].min():.3f}..{df['beta'].max():.3f})")
    if plot is not None:
        from gazeassist.report.obstacle_plots import plot_concern_timeline
        from gazeassist.sim.trial import load_trial

        plot_concern_timeline(df.rename(columns={"timestamp_s": "t_s"}), load_trial(trial_dir), None, plot,
                              title=f"{trial_dir.name} ({score})")
        console.print(f"wrote {plot}")
