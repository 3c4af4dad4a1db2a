"""``gazeassist study``: the simulated goal-assistance study (study/goal_study.py, report/goal_plots.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from gazeassist.base.errors import GazeassistError
from gazeassist.cli._app import (GOAL_STUDY_CONDITIONS, OBSTACLE_STUDY_CONDITIONS, app, check_trial_count, choice_option, console,
                                 list_choice_option, number_list_option, ranged_option)
from gazeassist.cli._outputs import claim_output_dir, overwrite_option
from gazeassist.cli._progress import progress as progress_lines


def _levels(text: str | None, option: str = "sweep") -> list[float]:
    if not text:
        return []
    try:
        out = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise GazeassistError(f"--{option} must be comma-separated numbers in [0, 1], got '{text}'", column=option) from None
    if any(not 0.0 <= x <= 1.0 for x in out):
        raise GazeassistError(f"--{option} levels must be in [0, 1], got '{text}'", column=option)
    return out


def _fmt_ci(c: dict) -> str:
    import math

    lo, hi = c.get("ci95", [float("nan")] * 2)
    mean = f"{c.get('mean_diff', float('nan')):+.3f}"
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo == hi:
        return f"{mean} (no interval at n = {c.get('n', '?')})"  # never a zero-width interval
    return f"{mean} [{lo:+.3f}, {hi:+.3f}]"


@app.command("study")
def study_command(
    out: Path = typer.Option(..., "-o", "--out", help="Output folder: metrics.json, trials.csv, report.html (and sweep.csv, trials/ when asked)."),
    design: str = choice_option("goal", "--design", choices=("goal", "obstacle"), help="Study design; 'goal' = the goal-assistance study (seed Sec. 5.3.3): teleoperation and the assistance conditions; 'obstacle' = the obstacle-avoidance study (seed Sec. 5.4.3, see `gazeassist obstacle study --help`)."),
    obstacle: str = choice_option("both", "--obstacle", choices=("safe", "precarious", "both"), help="--design obstacle only: obstacle kind(s)."),
    users: int = ranged_option(6, "--users", lo=1, help="Simulated users evaluated (each does every condition)."),
    trials: Optional[int] = ranged_option(None, "--trials", lo=1, help="Trials per user and condition (same seeds in every condition); default 2 (goal design), 1 (obstacle design, per obstacle kind)."),
    conditions: str = list_choice_option("teleoperation,joystick,gaze,joystick+gaze,policy-blend", "--conditions",
                                         choices=tuple(dict.fromkeys(GOAL_STUDY_CONDITIONS + OBSTACLE_STUDY_CONDITIONS)),
                                         help="Conditions; goal design: teleoperation, joystick, gaze, joystick+gaze, policy-blend, goal-agnostic (the baseline without goal inference: turn to fork-down and descend); obstacle design: none, fixed, distance, gaze, learned, gaze+distance."),
    gaze_informativeness: float = ranged_option(1.0, "--gaze-informativeness", lo=0.0, hi=1.0, help="How much which morsel a glance goes to says about the goal: 1 = thesis level, 0 = uninformative (every morsel equally likely)."),
    control: bool = typer.Option(True, "--control/--no-control", help="Also run the same study with uninformative gaze (informativeness 0), the check that gaze gains are not rigged."),
    sweep: Optional[str] = number_list_option(None, "--sweep", lo=0.0, hi=1.0, help="Comma-separated informativeness levels for the sensitivity sweep (teleoperation trials, beliefs offline), e.g. 0,0.25,0.5,0.75,1."),
    gaze_model: str = choice_option("constant", "--gaze-model", choices=("constant", "hmm", "duration"), help="Gaze goal model, fitted on held-out simulated users."),
    train_users: Optional[int] = ranged_option(None, "--train-users", lo=1, help="Default 4 (goal design), 3 (obstacle design). " + "Simulated users (other people than the evaluated ones) whose teleoperation trials fit the gaze model."),
    train_trials: int = ranged_option(2, "--train-trials", lo=1, help="Training trials per training user."),
    scenario: Optional[str] = typer.Option(None, "--scenario", help="Shipped scenario name or a TOML path (default: default for the goal design, precarious for the obstacle design)."),
    seed: int = ranged_option(0, "--seed", lo=0, help="Master seed: users, sessions and trial seeds derive from it (training users from seed + 10000)."),
    workers: int = ranged_option(0, "--workers", lo=0, help="Local worker processes (0 = one per available CPU, 1 = serial)."),
    dask: Optional[str] = typer.Option(None, "--dask", help="Dask scheduler address (e.g. tcp://host:8786): run the trials on that cluster instead of local processes."),
    trial_files: bool = typer.Option(False, "--trial-files", help="Write every trial's canonical files and belief tables under OUT/trials/."),
    no_trial_limit: bool = typer.Option(False, "--no-trial-limit", help="Allow more than 100 000 simulated trials (otherwise refused before any work)."),
    overwrite: bool = overwrite_option(),
    gaze_generator: str = choice_option("taskstate", "--gaze-generator", choices=("taskstate", "glance"), help="Simulated gaze generator of every user (sim/gaze_generators.py): taskstate (task-state process, the default) or glance (independent glances: the constant gaze model's own form). Recorded as config.gaze_generator."),
    mismatch: Optional[str] = typer.Option(None, "--mismatch", help="Mismatch control: comma-separated informativeness levels (e.g. 0,0.25,0.5) at which users are tested with the gaze model trained at --gaze-informativeness; metrics.json mismatch.<level>.conditions.<name>."),
    mismatch_conditions: Optional[str] = typer.Option(None, "--mismatch-conditions", help="Comma-separated conditions of the mismatch control (default: --conditions)."),
    trust: str = choice_option("checked", "--trust", choices=("checked", "calibrated", "none"), help="Trust in gaze: checked (the calibrated weight, and the fused belief checked online against what the joystick does next: gaze that does not predict the stick loses its weight; intent/fusion.py), calibrated (each user's gaze fusion weight fitted on calibration trials of their own) or none (the exact rule, weight 1). The weight-1 fused belief is scored beside it either way (fused_uncal_*), and with checked the calibrated weight alone (fused_nocheck_*)."),
    calibration_trials: int = ranged_option(2, "--calibration-trials", lo=1, help="--trust checked|calibrated: calibration trials per evaluated user (teleoperation, seeded apart from the study)."),
    preregister: Optional[Path] = typer.Option(None, "--preregister", help="A pre-registration JSON (hypotheses, metrics, users, trials, seeds, tests, alpha; `gazeassist study --design goal` writes OUT/preregistration.json from its arguments when not given) copied into metrics.json before any work."),
) -> None:
    """Run the simulated goal-assistance study and write metrics, per-trial table and report.

    Within subject: every simulated user does every condition, trial k with the same
    seed in each, condition order counterbalanced. Beliefs for the metrics are replayed
    on each trial's logs by the same streaming machinery the policies use, so
    teleoperation trials are scored too. H1: the gaze belief's log-loss integral is
    lower than the joystick belief's; H2: the fused belief's is lower than both (paired
    one-sided Wilcoxon signed-rank across users, rank-biserial effect, bootstrap 95 %
    interval of the mean per-user difference).
    """
    # before any work; `study --design obstacle` and `obstacle study` are one command and own the same outputs
    claim = claim_output_dir(out, "-o/--out", command="obstacle study" if design == "obstacle" else "study",
                             overwrite=overwrite, owned_dirs=("trials", "concern"))
    from dataclasses import replace

    from gazeassist.report.html import write_goal_report
    from gazeassist.study.goal_study import GoalStudyConfig, default_workers, goal_study_trial_count, informativeness_sweep, run_goal_study

    if design == "obstacle":
        from gazeassist.cli.obstacle import DEFAULTS as OBSTACLE_DEFAULTS

        trials = OBSTACLE_DEFAULTS["trials"] if trials is None else trials
        train_users = OBSTACLE_DEFAULTS["train_users"] if train_users is None else train_users
        scenario = OBSTACLE_DEFAULTS["scenario"] if scenario is None else scenario
    trials = 2 if trials is None else trials
    train_users = 4 if train_users is None else train_users
    scenario = "default" if scenario is None else scenario
    n_conds = len([c for c in conditions.split(",") if c.strip()])
    check_trial_count((users * trials * n_conds + train_users * train_trials) * (2 if control else 1), allow=no_trial_limit)
    if design == "obstacle":
        from gazeassist.cli.obstacle import study_command as obstacle_study

        default = "teleoperation,joystick,gaze,joystick+gaze,policy-blend"
        obstacle_study(out, claim=claim, obstacle=obstacle, users=users, trials=trials, workers=workers, dask=dask, seed=seed,
                       conditions=None if conditions == default else conditions,
                       gaze_link="linked" if gaze_informativeness > 0 else "unrelated",
                       scenario=scenario, train_users=train_users)
        return
    if design != "goal":
        raise GazeassistError(f"unknown --design '{design}' (available: goal, obstacle)", column="design")
    conds = tuple(c.strip() for c in conditions.split(",") if c.strip())
    levels = _levels(sweep)
    mismatch_levels = tuple(_levels(mismatch, "mismatch"))
    cfg = GoalStudyConfig(n_users=users, n_trials=trials, conditions=conds, gaze_informativeness=gaze_informativeness,
                          scenario=scenario, seed=seed, gaze_model=gaze_model, n_train_users=train_users,
                          n_train_trials=train_trials, trial_files=trial_files, gaze_generator=gaze_generator,
                          trust=trust, n_calibration_trials=calibration_trials, mismatch=mismatch_levels,
                          mismatch_conditions=tuple(c.strip() for c in (mismatch_conditions or "").split(",") if c.strip()))
    from gazeassist.study.preregistration import load_preregistration, preregistration_for

    prereg = load_preregistration(preregister) if preregister is not None else preregistration_for(cfg, control=control)
    out.mkdir(parents=True, exist_ok=True)
    import json as _json

    (out / "preregistration.json").write_text(_json.dumps(prereg, indent=2))
    n_workers = default_workers() if workers == 0 else workers
    ctrl_cfg = replace(cfg, gaze_informativeness=0.0, trial_files=False, mismatch=())
    total = goal_study_trial_count(cfg) + (goal_study_trial_count(ctrl_cfg) if control and gaze_informativeness > 0 else 0)
    total += sum(goal_study_trial_count(replace(cfg, gaze_informativeness=float(lam), conditions=("teleoperation",),
                                                mismatch=())) for lam in levels)
    where = f"Dask at {dask}" if dask else f"{n_workers} local process(es)"
    console.print(f"goal study: {users} users x {trials} trials x {len(conds)} conditions, gaze informativeness "
                  f"{gaze_informativeness:g}{' + uninformative control' if control and gaze_informativeness > 0 else ''}"
                  f"{f' + sweep {levels}' if levels else ''}; {total} trials on {where}")
    claim.begin()
    done = [0]  # every trial of every part (study, control, mismatch levels, sweep) counts once
    with progress_lines("study", TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                        TimeRemainingColumn(), console=console) as progress:
        task = progress.add_task("starting", total=total)

        def tick(k: int, n: int, what: str) -> None:
            done[0] += 1
            progress.update(task, completed=min(done[0], total), description=what[:70])

        main = run_goal_study(cfg, out=out, workers=n_workers, dask_address=dask, on_trial=tick)
        ctrl = None
        if control and gaze_informativeness > 0:
            ctrl = run_goal_study(ctrl_cfg, workers=n_workers, dask_address=dask, on_trial=tick)

        def tick_sweep(k: int, n: int, what: str) -> None:
            tick(k, n, "sweep: " + what)

        sweep_df = None
        if levels:
            sweep_df = informativeness_sweep(cfg, levels, workers=n_workers, dask_address=dask, on_trial=tick_sweep)
        progress.update(task, completed=total, description="writing report")
    main.sweep = sweep_df
    main.control = ctrl
    main.preregistration = prereg
    main.save(out)
    seeds = {"seed": seed, "train_seed": seed + 10000}
    claim.stamp_json("metrics.json", seeds=seeds)
    report = write_goal_report(main, out, control=ctrl, provenance=claim.provenance(seeds=seeds))
    _print_tables(main, ctrl)
    for n in main.notes + (ctrl.notes if ctrl else []):
        console.print(f"[yellow]note:[/yellow] {n}")
    claim.finish(seeds={"seed": seed, "train_seed": seed + 10000})
    from gazeassist.base.provenance import process_wall_time_s

    whole = process_wall_time_s()
    console.print(f"wall time {whole if whole is not None else main.wall_time_s:.0f} s (trials {main.wall_time_s + (ctrl.wall_time_s if ctrl else 0):.0f} s); "
                  f"metrics: {(out / 'metrics.json').resolve()}; report: [bold]{report.resolve()}[/bold]")


def _print_tables(main, ctrl) -> None:
    t = Table(title="Conditions (mean over trials; completion time over successful trials)")
    for c in ("condition", "belief", "n", "success", "completion s", "input s", "LL∫ time", "LL∫ distance"):
        t.add_column(c, justify="left" if c in ("condition", "belief") else "right")
    for name, d in main.summary.items():
        t.add_row(name, d["belief"], str(d["n_trials"]), f"{d['success_rate']:.0%}", f"{d['completion_time_s_mean']:.1f}",
                  f"{d.get('input_time_s', float('nan')):.1f}", f"{d['log_loss_integral_time']:.3f}",
                  f"{d['log_loss_integral_distance']:.3f}")
    console.print(t)
    h = Table(title="Hypotheses (per-user paired, one-sided Wilcoxon; Δ = mean difference [bootstrap 95 %])")
    for c in ("hypothesis", "gaze", "holds", "p", "effect (r)", "Δ", "n users"):
        h.add_column(c, justify="left" if c in ("hypothesis", "gaze") else "right")
    for label, res in (("thesis", main), ("uninformative", ctrl)):
        if res is None:
            continue
        for k, v in res.hypotheses.items():
            if k.endswith("_distance"):
                continue
            delta = _fmt_ci(v) if "ci95" in v else f"vs joy {_fmt_ci(v['vs_joystick'])}"
            cannot = v.get("can_hold") is False
            h.add_row(k, label, "cannot at this n" if cannot else ("yes" if v["holds"] else "no"), f"{v['p_value']:.3g}",
                      f"{v['effect']:+.2f}", delta, str(v["n"]))
    console.print(h)
    if ctrl is not None:
        from gazeassist.study.goal_study import no_gain

        ok = no_gain(ctrl.hypotheses)
        console.print(f"uninformative control: gaze brings {'no' if ok else '[red]a significant[/red]'} gain"
                      f"{'' if ok else ' (the study may be rigged: check the gaze model and simulator)'}")
