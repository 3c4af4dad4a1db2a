"""report.html for a simulated study: the summary numbers and the plots, one self-contained page.

Images are PNG files beside the page (relative links), so the folder can be zipped,
served or opened straight from disk.
"""

from __future__ import annotations

import html
from pathlib import Path

import numpy as np

from gazeassist.report.goal_plots import goal_figures, trial_belief_figures
from gazeassist.report.plots import (
    plot_gaze_statistics,
    plot_gaze_timeline,
    plot_label_accuracy,
    plot_outcomes,
    plot_top_view,
)
from gazeassist.sim.scenario import load_scenario
from gazeassist.study.gaze_statistics import gaze_statistics

_CSS = """
body { font-family: -apple-system, 'Segoe UI', Helvetica, Arial, sans-serif; margin: 2em auto; max-width: 1100px; color: #222; }
h1 { font-size: 1.6em; } h2 { font-size: 1.2em; margin-top: 1.8em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { padding: 4px 10px; border-bottom: 1px solid #eee; text-align: right; }
th { background: #f5f5f5; } td:first-child, th:first-child { text-align: left; }
img { max-width: 100%; border: 1px solid #eee; margin: 0.4em 0; } .note { color: #a15c00; } .small { color: #666; font-size: 0.9em; }
"""

_ROWS = [
    ("n_trials", "trials", "{:.0f}"),
    ("success_rate", "success rate", "{:.0%}"),
    ("completion_time_s_mean", "completion time, mean (s, successful)", "{:.1f}"),
    ("completion_time_s_median", "completion time, median (s)", "{:.1f}"),
    ("mode_switches_mean", "mode switches per trial", "{:.1f}"),
    ("truth_tool_share", "fixations on end-effector/fork, simulated truth (configured, not a finding)", "{:.1%}"),
    ("detected_tool_share", "fixations on end-effector/fork, measured (detected + labeled)", "{:.1%}"),
    ("truth_planning_glance_rate", "trials with a planning glance, simulated truth (configured)", "{:.0%}"),
    ("detected_planning_glance_rate", "trials with a planning glance, measured (detected + labeled)", "{:.0%}"),
    ("label_accuracy", "fixation label accuracy", "{:.1%}"),
    ("label_accuracy_tool_merged", "label accuracy, end-effector = fork", "{:.1%}"),
    ("event_agreement", "sample agreement fixation / not (detector vs truth)", "{:.1%}"),
]


_GS_FMT = {"tool_share": "{:.1%}", "planning_glance_rate": "{:.0%}", "fixation_duration_median_s": "{:.2f} s",
           "fixation_duration_in_range": "{:.1%}"}


def provenance_html(prov: dict | None) -> str:
    """A small table of where the results came from (``base.provenance.provenance``)."""
    if not prov:
        return ""
    rows = [("gazeassist", prov.get("gazeassist_version")), ("commit", prov.get("commit") or "not a git checkout"),
            ("command line", prov.get("command_line")), ("started (UTC)", prov.get("started_utc")),
            ("wall time", None if prov.get("process_wall_time_s") is None else f"{prov['process_wall_time_s']:.1f} s from the command's start to this page (imports included)"),
            ("seeds", ", ".join(f"{k} {v}" for k, v in (prov.get("seeds") or {}).items()) or None)]
    body = "".join(f"<tr><td>{html.escape(k)}</td><td style='text-align:left'><code>{html.escape(str(v))}</code></td></tr>"
                   for k, v in rows if v is not None)
    return f"<h2>Provenance</h2><table>{body}</table>"


#: Columns of the per-trial table on the page (all columns: trials.csv).
_TRIAL_COLS = (("trial_id", "trial", "{}"), ("user_id", "user", "{}"), ("condition", "condition", "{}"), ("success", "success", "{}"),
               ("completion_time_s", "time (s)", "{:.1f}"), ("n_mode_switches", "mode switches", "{}"),
               ("detected_n_fixations", "fixations", "{}"), ("detected_tool_share", "tool share", "{:.0%}"),
               ("detected_planning_glance", "planning glance", "{}"), ("label_accuracy", "label accuracy", "{:.0%}"),
               ("event_agreement", "event agreement", "{:.0%}"))


def per_trial_table(table) -> str:
    """HTML table, one row per trial (the main columns of trials.csv), and per user below it."""
    cols = [c for c in _TRIAL_COLS if c[0] in table.columns]
    head = "".join(f"<th>{html.escape(t)}</th>" for _, t, _ in cols)
    rows = "".join("<tr>" + "".join(f"<td>{_fmt(r[c], f) if not isinstance(r[c], str) else html.escape(r[c])}</td>" for c, _, f in cols)
                   + "</tr>" for r in table.to_dict(orient="records"))
    out = f"<table><tr>{head}</tr>{rows}</table>"
    if "user_id" in table.columns:
        num = [c for c, _, _ in cols if c not in ("trial_id", "user_id", "condition") and c in table.columns]
        g = table.groupby("user_id")[num].mean(numeric_only=False) if num else None
        if g is not None:
            uh = "".join(f"<th>{html.escape(t)}</th>" for c, t, _ in cols if c in num)
            ur = "".join(f"<tr><td>{html.escape(str(u))}</td>" + "".join(f"<td>{_fmt(float(row[c]), '{:.2f}')}</td>" for c in num) + "</tr>"
                         for u, row in g.iterrows())
            out += f"<h3>Per user (means over trials)</h3><table><tr><th>user</th>{uh}</tr>{ur}</table>"
    return out


def _fmt(v, f: str) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "–"
    return f.format(v)


def write_report(study, out: str | Path, *, n_timelines: int = 2, goal=None, goal_control=None, provenance: dict | None = None,
                 obstacle_pair: dict | None = None, demo: bool = False) -> Path:
    """Draw the plots of a :class:`~gazeassist.study.runner.StudyResult` and write ``report.html``.

    Parameters
    ----------
    study: the study result (in memory).
    out: output folder (created).
    n_timelines: how many gaze timelines to draw (one per trial, first trials first).
    goal, goal_control: a goal-assistance study result (and its uninformative control) to
        add as a section (:func:`goal_section`).
    obstacle_pair: the demo's obstacle trial pair (``obstacle_demo_pair``'s rows by condition),
        shown with ``beta_over_time.png`` and what one pair can and cannot show.
    demo: the page is the demo's: say at the top that its sample is too small to conclude
        anything about assistance, and why its goal numbers can look the wrong way round.

    Returns
    -------
    Path of ``report.html``.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario(study.config.scenario)
    figs: list[tuple[str, str, str]] = []  # (file, title, caption)
    plot_top_view(study.trials, scenario, out / "top_view.png")
    figs.append(("top_view.png", "Scene from above", "Fork-tip paths of the first trials over the table and plate; the star is the morsel the user wanted."))
    # one timeline per user first (different people look differently), then more trials
    pairs = list(zip(study.trials, study.analyses))
    seen: set[str] = set()
    firsts = []
    for i, (tr, _) in enumerate(pairs):
        if tr.info["user"]["user_id"] not in seen:
            seen.add(tr.info["user"]["user_id"])
            firsts.append(i)
    order = firsts + [i for i in range(len(pairs)) if i not in firsts]
    for k, (tr, an) in enumerate([pairs[i] for i in order[:n_timelines]]):
        name = f"gaze_timeline_{k}.png"
        plot_gaze_timeline(tr, out / name, events=an.events if an is not None else None,
                           fixations=an.fixations if an is not None and an.labeled else None)
        figs.append((name, f"Gaze timeline: {tr.info['trial_id']}",
                     "Vertical gaze position in the world camera over time (as in the seed's Fig. 3.4), coloured by the "
                     "detected event type, over the joystick mode in force; the lines are the fork tip, the hand and the goal "
                     "morsel in the image. Below: the object really looked at (black) and the fixation labels (red)."))
    for k, (tr, an) in enumerate([pairs[i] for i in order[:1]]):
        if an is None or an.events is None or an.fixations is None:
            continue
        from gazeassist.report.event_plots import plot_event_diagnostics

        name = f"event_diagnostics_{k}.png"
        plot_event_diagnostics(tr.gaze, tr.camera, an.events, an.fixations, out / name, ground_truth=tr.ground_truth,
                               fixations_truth=tr.fixations_truth, title=f"Event detection: {tr.info['trial_id']}")
        figs.append((name, f"Event detection diagnostics: {tr.info['trial_id']}",
                     "Velocity histogram with the two-component mixture I-BMM fitted on this recording and the threshold it "
                     "learned; the main sequence (amplitude vs peak velocity) of the saccades and of the candidates the "
                     "main-sequence rule turned into pursuit, beside the rule's bound; fixation durations (detected and the "
                     "simulator's truth) against the thesis's 200–1200 ms; Cohen's kappa per event type against the truth."))
    if plot_label_accuracy(study.trials, study.analyses, out / "label_accuracy.png") is not None:
        figs.append(("label_accuracy.png", "Labeling against ground truth",
                     "Each detected fixation's label against the object the simulated eye looked at for most of it."))
    plot_outcomes(study.table, out / "outcomes.png")
    figs.append(("outcomes.png", "Task outcome", "Success within 1 cm and π/48, completion time and mode switches per condition."))
    plot_gaze_statistics(study.table, out / "gaze_statistics.png")
    figs.append(("gaze_statistics.png", "Gaze statistics",
                 "Share of fixations on the end-effector or fork, and trials with a planning glance (end-effector → goal → "
                 "end-effector before moving). The simulated truth follows the users' configured behaviour (drawn around the "
                 "thesis' numbers), so its closeness to the thesis line is by construction; the measured bars are what the "
                 "detector and labeler recover from the simulated tracker."))
    modes_html = ""
    measured, truth = monitoring_by_mode(study)
    if measured is not None and len(measured):
        from gazeassist.report.glance_plots import plot_mode_bars

        plot_mode_bars(measured, None, out / "monitoring_modes.png", truth=truth, source="detected + labeled")
        modes_html = monitoring_section(measured, truth)
    gs = gaze_statistics(study.trials, study.analyses)
    gs_rows = "".join(
        f"<tr><td>{html.escape(r.statistic.replace('_', ' '))}</td><td>{html.escape(r.source)}</td>"
        f"<td>{_fmt(r.value, _GS_FMT[r.statistic])}</td>"
        f"<td>{_fmt(r.ci_low, _GS_FMT[r.statistic])} – {_fmt(r.ci_high, _GS_FMT[r.statistic])}</td>"
        f"<td>{r.n}</td><td>{r.n_trials}</td><td>{html.escape(r.thesis)}</td></tr>"
        for r in gs.itertuples()
    )

    conds = list(study.summary["by_condition"])
    head = "".join(f"<th>{html.escape(c)}</th>" for c in conds)
    body = []
    for key, label, f in _ROWS:
        vals = [study.summary["by_condition"][c].get(key) for c in conds]
        if all(v is None for v in vals):
            continue
        body.append(f"<tr><td>{html.escape(label)}</td>" + "".join(f"<td>{_fmt(v, f)}</td>" for v in vals) + "</tr>")
    cfg = study.config
    notes = "".join(f"<p class='note'>{html.escape(n)}</p>" for n in study.notes)
    sections = "".join(f"<h2>{html.escape(t)}</h2><p class='small'>{html.escape(c)}</p><img src='{f}' alt='{html.escape(t)}'>"
                       for f, t, c in figs)
    goal_html = goal_section(goal, out, control=goal_control, demo=demo) if goal is not None else ""
    pair_html = obstacle_pair_section(obstacle_pair) if obstacle_pair else ""
    banner = demo_banner(study, goal, obstacle_pair) if demo else ""
    page = f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>gazeassist simulated study</title><style>{_CSS}</style></head>
<body>
<h1>gazeassist: simulated eating study</h1>
<p>{cfg.n_users} simulated user(s) × {cfg.n_trials} trial(s) × {len(cfg.conditions)} condition(s) in scenario
<b>{html.escape(str(cfg.scenario))}</b>, seed {cfg.seed}; events by <b>{html.escape(cfg.detector)}</b>, labels by
<b>{html.escape(cfg.labeler)}</b>. Simulation and analysis took {study.wall_time_s:.1f} s of wall time
{'' if not provenance or provenance.get('process_wall_time_s') is None else f"(the whole command, imports and this page included: {provenance['process_wall_time_s']:.1f} s)"}.</p>
{banner}
{notes}
<h2>Summary</h2>
<table><tr><th>metric</th>{head}</tr>{''.join(body)}</table>
<h2>Gaze statistics against the thesis</h2>
<p class="small">Measured on the generated trials (all conditions). "Simulated truth (configured)": the gaze model's own dwells,
whose tool share and planning rate the users were configured to produce; "measured": what detection and labeling recover.
95 % intervals: bootstrap over trials (tool share, durations), Wilson over trials (planning). n: fixations, or trials for planning.</p>
<table><tr><th>statistic</th><th>source</th><th>value</th><th>95 % interval</th><th>n</th><th>trials</th><th>thesis</th></tr>{gs_rows}</table>
<p class="small">Per-trial numbers: <a href="trials.csv">trials.csv</a>; all fixations with labels and truth:
<a href="fixations.csv">fixations.csv</a>; every trial's canonical files: <code>trials/&lt;trial&gt;/</code>;
all numbers: <a href="metrics.json">metrics.json</a>.</p>
{modes_html}
{sections}
<h2>Per trial</h2>
{per_trial_table(study.table)}
{goal_html}
{pair_html}
{provenance_html(provenance)}
</body></html>
"""
    from gazeassist.base.atomic_files import write_text_atomic

    return write_text_atomic(out / "report.html", page)


def demo_banner(study, goal, pair) -> str:
    """The demo page's first words: what its size can show (the pipeline runs) and what it cannot (any effect)."""
    n_goal = goal.config.n_users if goal is not None else 0
    parts = [f"{study.config.n_users} user(s) × {study.config.n_trials} trial(s) in the gaze study"]
    if goal is not None:
        parts.append(f"{n_goal} user(s) × {goal.config.n_trials} trial(s) per condition in the goal-assistance part "
                     f"(the smallest one-sided Wilcoxon p at n = {n_goal} is {0.5 ** n_goal:.3g})")
    if pair:
        parts.append("one obstacle trial pair")
    return ("<p class='note' id='demo_sample_note'><b>This demo is too small to conclude anything about assistance.</b> "
            f"It has {html.escape('; '.join(parts))}. It shows that the whole pipeline runs and what each figure looks like; "
            "its goal and obstacle numbers can point either way by chance (see the notes in those sections). "
            "For conclusions run <code>gazeassist study</code> (goal design: 6 users × 2 trials × 5 conditions by default) and "
            "<code>gazeassist study --design obstacle</code>; the README gives their results.</p>")


def goal_demo_note(result) -> str:
    """Why, at the demo's size, joystick+gaze can show a worse log-loss integral than teleoperation (numbers from this run).

    Two reasons, both visible in trials.csv: (1) across conditions each belief is scored on
    its own closed-loop trials, which assistance makes shorter and different (DESIGN.md: the
    clean H1/H2 are the beliefs replayed on the same teleoperation trials); (2) the
    calibrated trust fits each user's gaze weight on a few calibration trials, and a weight
    of 0 makes that user's fused belief the joystick belief (the joystick check then only
    ever mixes the joystick belief with itself).
    """
    t = result.table
    if "condition" not in t or "log_loss_integral_time" not in t:
        return ""
    own = t.groupby("condition")["log_loss_integral_time"].mean()
    tele = t[t["condition"] == "teleoperation"]
    items = []
    if len(tele) and {"joystick_log_loss_integral_time", "gaze_log_loss_integral_time", "fused_log_loss_integral_time"} <= set(t):
        rep = {b: float(tele[f"{b}_log_loss_integral_time"].mean()) for b in ("joystick", "gaze", "fused")}
        unc = float(tele["fused_uncal_log_loss_integral_time"].mean()) if "fused_uncal_log_loss_integral_time" in tele else float("nan")
        items.append("On the same teleoperation trials (the paired comparison H1/H2 use) the beliefs score: joystick "
                     f"{rep['joystick']:.3f}, gaze {rep['gaze']:.3f}, fused {rep['fused']:.3f}"
                     + (f" (fused with weight 1: {unc:.3f})" if np.isfinite(unc) else "") + " nats.")
    if len(own) > 1:
        items.append("Across conditions each condition's own belief is scored on its own closed-loop trials ("
                     + ", ".join(f"{html.escape(str(c))} {v:.3f}" for c, v in own.items())
                     + " nats): assistance shortens the trials and changes the user's input, so these numbers are not "
                     "paired and can rank the conditions either way at this size.")
    if "gaze_weight" in t and "user_id" in t:
        w = t.groupby("user_id")["gaze_weight"].first()
        zero = [str(u) for u, v in w.items() if np.isfinite(v) and v <= 1e-9]
        n_cal = getattr(result.config, "n_calibration_trials", None)
        if zero:
            items.append(f"The calibrated trust gave {', '.join(map(html.escape, zero))} a gaze weight of 0 (fitted on "
                         f"{n_cal} calibration trial(s) per user): for them the fused belief is the joystick belief, so their "
                         "joystick+gaze trial is their joystick trial. Gaze weights: "
                         + ", ".join(f"{html.escape(str(u))} {v:.2f}" for u, v in w.items()) + ".")
    if not items:
        return ""
    return ("<p class='note' id='goal_demo_note'><b>Why joystick+gaze can look no better (or worse) here:</b> "
            + " ".join(items) + "</p>")


def obstacle_pair_section(rows: dict) -> str:
    """The demo's obstacle trial pair: the β-over-time figure and what one pair can (not) show, with its numbers."""
    lines = []
    for cond, r in rows.items():
        ko = "knocked over" + (f" at {r['knockover_time_s']:.1f} s" if r.get("knockover_time_s") is not None else "") \
            if r.get("knockover") else "still standing"
        lines.append(f"{html.escape(cond)}: {ko}, min clearance {100 * r['min_clearance_m']:.1f} cm, β max {r['beta_max']:.2f}, "
                     f"obstacle fixations (truth) {int(r.get('n_obstacle_glances_truth', 0))}")
    why = []
    g = rows.get("gaze")
    if g is not None and int(g.get("n_obstacle_glances_truth", 0)) == 0:
        why.append("In the gaze trial the user made no fixation on the obstacle (simulator truth: 0), so the concern score "
                   "stayed at 0 and β at its start value: gaze-based avoidance had nothing to act on and behaved as the "
                   "fixed one.")
    hm = [r.get("hidden_margin_m") for r in rows.values() if r.get("hidden_margin_m")]
    if hm:
        from gazeassist.study.obstacle_policies import ObstacleAssistParams

        robot_m = ObstacleAssistParams().margin_m  # Δ at the start β (the demo pair runs the default settings)
        inside = ", so at the start β the arm may pass inside the hidden margin" if float(hm[0]) > robot_m else ""
        why.append(f"The obstacle's hidden knock-over margin here is {100 * float(hm[0]):.1f} cm; the robot's margin at the "
                   f"start β is {100 * robot_m:.1f} cm{inside}.")
    return ("<h2 id='obstacle_pair'>Obstacle trial pair</h2>"
            "<p class='small'>One precarious-obstacle trial pair, the same user and seed: fixed vs gaze-based avoidance. "
            + "; ".join(lines) + ".</p>"
            "<p class='note'><b>One pair shows the mechanism, not the effect:</b> whether gaze-based avoidance reduces "
            "knock-overs needs many users (<code>gazeassist study --design obstacle</code>). " + " ".join(why) + "</p>"
            "<img src='beta_over_time.png' alt='Obstacle pair: concern and beta over time'>")


def monitoring_by_mode(study):
    """Monitoring glances per joystick mode over the study's trials: (measured, simulated truth) tables.

    Measured: each trial's detected and labeled fixations; truth: the simulator's planned
    fixations; both through :func:`gazeassist.analysis.glances.analyze_glances` and
    :func:`~gazeassist.analysis.glances.pool_modes` (what ``gazeassist analyze`` runs), with
    the goal of the planning-glance figure (:func:`gazeassist.study.metrics.glance_goal`).
    ``(None, None)`` when no trial was labeled.
    """
    from gazeassist.analysis.glances import analyze_glances, pool_modes
    from gazeassist.study.metrics import glance_goal

    meas, truth = ([], []), ([], [])
    for tr, an in zip(study.trials, study.analyses):
        goal = glance_goal(tr.info)
        if an is not None and an.labeled and an.fixations is not None:
            f = an.fixations
            g = analyze_glances(f.start_s, f.end_s, f.extra["label"], goal, tr.joystick, tr.robot)
            meas[0].append(g.modes)
            meas[1].append(g.segments)
        ft = tr.fixations_truth
        if len(ft):
            g = analyze_glances(ft["start_s"].to_numpy(), ft["end_s"].to_numpy(), ft["target"].astype(str).to_numpy(), goal,
                                tr.joystick, tr.robot)
            truth[0].append(g.modes)
            truth[1].append(g.segments)
    if not meas[0]:
        return None, None
    return pool_modes(*meas), (pool_modes(*truth) if truth[0] else None)


def monitoring_section(measured, truth) -> str:
    """The report's monitoring-glances-per-mode section: figure and table (measured beside the simulated truth)."""
    t = truth.set_index("mode") if truth is not None else None
    rows = []
    for r in measured.itertuples():
        tr = t.loc[r.mode] if t is not None and r.mode in t.index else None
        rows.append(f"<tr><td>{int(r.mode)}: {html.escape(str(r.mode_name))}</td><td>{int(r.n_segments)}</td>"
                    f"<td>{r.input_time_s:.1f}</td><td>{int(r.n_monitoring)}</td><td>{_fmt(r.monitoring_per_min, '{:.1f}')}</td>"
                    f"<td>{'–' if tr is None else int(tr['n_monitoring'])}</td>"
                    f"<td>{'–' if tr is None else _fmt(float(tr['monitoring_per_min']), '{:.1f}')}</td>"
                    f"<td>{_fmt(r.share_segments_repeated_monitoring, '{:.0%}')}</td></tr>")
    return ("<h2 id='monitoring_modes'>Monitoring glances per joystick mode</h2>"
            "<p class='small'>A monitoring glance is tool → goal → tool while the robot moves; counted in each control "
            "segment (the input between two mode switches) and pooled over trials per mode: glances per minute of input "
            "in that mode. The thesis saw more monitoring in translation than in rotation (Sec. 3.2.4); the simulated users "
            "were configured so (goal weight in translation above rotation), so the truth column shows the configuration; "
            "the measured column is what detection and labeling recover. The same numbers as <code>gazeassist analyze "
            "trials/*</code> (modes.csv).</p>"
            "<img src='monitoring_modes.png' alt='Monitoring glances per joystick mode'>"
            "<table><tr><th>mode</th><th>segments</th><th>input time (s)</th><th>monitoring, measured</th><th>per min</th>"
            "<th>monitoring, simulated truth</th><th>per min</th><th>segments with ≥ 2 (measured)</th></tr>"
            + "".join(rows) + "</table>")


# ---------------------------------------------------------------------------- goal study
_GOAL_ROWS = [
    ("n_trials", "trials", "{:.0f}"),
    ("n_users", "users", "{:.0f}"),
    ("belief", "belief acted on / scored", "{}"),
    ("success_rate", "success rate", "{:.0%}"),
    ("completion_time_s_mean", "completion time, mean (s, successful)", "{:.1f}"),
    ("input_time_s", "joystick input time (s)", "{:.1f}"),
    ("n_mode_switches", "mode switches per trial", "{:.1f}"),
    ("path_length_m", "fork-tip path (m)", "{:.2f}"),
    ("disagreement", "assistance–user disagreement (1 − cos)", "{:.3f}"),
    ("log_loss_integral_time", "log-loss integral over time progress", "{:.3f}"),
    ("log_loss_integral_distance", "log-loss integral over distance progress", "{:.3f}"),
    ("top_accuracy_25_time", "top goal right at 25 % of time", "{:.0%}"),
    ("top_accuracy_50_time", "top goal right at 50 % of time", "{:.0%}"),
    ("true_goal_leads_s", "true goal leads for good from (s)", "{:.1f}"),
]


def _cell(v, f: str) -> str:
    if isinstance(v, str):
        return html.escape(v)
    return _fmt(v, f)


def goal_summary_table(summary: dict) -> str:
    """HTML table of per-condition numbers of a goal study."""
    conds = list(summary)
    head = "".join(f"<th>{html.escape(c)}</th>" for c in conds)
    body = []
    for key, label, f in _GOAL_ROWS:
        vals = [summary[c].get(key) for c in conds]
        if all(v is None for v in vals):
            continue
        body.append(f"<tr><td>{html.escape(label)}</td>" + "".join(f"<td>{_cell(v, f)}</td>" for v in vals) + "</tr>")
    return f"<table><tr><th>metric</th>{head}</tr>{''.join(body)}</table>"


def _ci(c: dict) -> str:
    lo, hi = c.get("ci95", [float("nan"), float("nan")])
    mean = f"{c.get('mean_diff', float('nan')):+.3f}"
    if not (np.isfinite(lo) and np.isfinite(hi)) or lo == hi:
        return f"{mean} (no interval at n = {c.get('n', '?')})"  # never a zero-width interval
    return f"{mean} [{lo:+.3f}, {hi:+.3f}]"


def small_n_note(hyps: dict) -> str:
    """A plain warning when the number of users cannot give p < 0.05 (exact one-sided Wilcoxon: p >= 1/2^n)."""
    ns = sorted({int(v["n"]) for v in hyps.values() if isinstance(v, dict) and v.get("can_hold") is False})
    if not ns:
        return ""
    n = ns[-1]
    return (f"<p class='note'><b>Too few users to conclude anything:</b> with n = {n} user(s) the smallest p a one-sided "
            f"Wilcoxon signed-rank test can give is 1/2^{n} = {0.5 ** n:.3g} (every user better), above 0.05, so no "
            "hypothesis can hold here whatever the data; at least 5 users are needed. The numbers below describe this "
            "sample only.</p>")


def hypotheses_table(hyps: dict, label: str) -> str:
    """HTML table of H1/H2 results (holds, p, effect, mean difference with its bootstrap interval)."""
    rows = []
    for k, v in hyps.items():
        if "ci95" in v:
            delta = _ci(v)
        else:
            delta = f"vs joystick {_ci(v['vs_joystick'])}<br>vs gaze {_ci(v['vs_gaze'])}"
        verdict = "cannot at this n" if v.get("can_hold") is False else ("<b>yes</b>" if v["holds"] else "no")
        rows.append(f"<tr><td>{html.escape(k)}</td><td>{html.escape(label)}</td><td>{html.escape(v.get('statement', ''))}</td>"
                    f"<td>{html.escape(v.get('comparison', ''))}</td><td>{verdict}</td>"
                    f"<td>{v['p_value']:.3g}</td><td>{v['effect']:+.2f}</td><td>{delta}</td><td>{v['n']}</td></tr>")
    return ("<table><tr><th>hypothesis</th><th>gaze</th><th>statement</th><th>comparison</th><th>holds</th><th>p</th>"
            "<th>effect r</th><th>Δ mean [95 % CI]</th><th>n users</th></tr>" + "".join(rows) + "</table>")


def goal_section(result, out, *, control=None, prefix: str = "goal_", demo: bool = False) -> str:
    """The goal-study section (tables and plots) of a report page; draws the PNGs into ``out``."""
    figs = goal_figures(result, out, prefix=prefix)
    cfg = result.config
    gm = result.gaze_model_info
    alpha = "" if gm.get("alpha") is None else f", α = {gm['alpha']:.3g}"
    parts = [
        "<h2>Goal-assistance study</h2>",
        f"<p>{cfg.n_users} simulated users × {cfg.n_trials} trial(s) × {len(cfg.conditions)} conditions, within subject "
        f"(same seeds per condition, order counterbalanced), gaze goal informativeness <b>{cfg.gaze_informativeness:g}</b> "
        f"(1 = thesis level). Gaze model: {html.escape(str(gm.get('kind')))}"
        f"{alpha}, fitted on {html.escape(str(gm.get('trained_on')))}. "
        "Beliefs for the metrics are replayed on each trial's logs by the same streaming detector, labeler and belief "
        "code the policies run.</p>",
        goal_summary_table(result.summary),
        "<h3>Hypotheses</h3><p class='small'>H1: gaze belief's log-loss integral &lt; joystick belief's; H2: fused &lt; both. "
        "Paired across users (per-user means), one-sided Wilcoxon signed-rank, effect = matched-pairs rank-biserial "
        "correlation (−1: lower for every user), Δ = mean per-user difference with a BCa bootstrap 95 % interval. "
        "'across conditions': each condition's own belief in its own closed loop; 'teleoperation trials': the three "
        "beliefs replayed on the same teleoperation trials.</p>",
        small_n_note(result.hypotheses),
        goal_demo_note(result) if demo else "",
        hypotheses_table(result.hypotheses, f"{cfg.gaze_informativeness:g}"),
    ]
    if control is not None:
        parts += [f"<h3>Control: uninformative gaze (informativeness {control.config.gaze_informativeness:g})</h3>",
                  "<p class='small'>The same users, seeds and conditions with goal glances as likely as glances at any other "
                  "morsel; the gaze model re-fitted on training users at that level. Gaze must bring no gain here.</p>",
                  goal_summary_table(control.summary),
                  hypotheses_table(control.hypotheses, f"{control.config.gaze_informativeness:g}")]
    for n in result.notes + (control.notes if control is not None else []):
        parts.append(f"<p class='note'>{html.escape(n)}</p>")
    parts += [f"<h3>{html.escape(t)}</h3><p class='small'>{html.escape(c)}</p><img src='{f}' alt='{html.escape(t)}'>"
              for f, t, c in figs]
    parts.append(trial_belief_selector(trial_belief_figures(result, out, prefix=prefix), len(result.table), prefix=prefix))
    return "\n".join(parts)


def trial_belief_selector(figs: list[tuple[str, str]], n_trials: int, *, prefix: str = "goal_") -> str:
    """One trial's belief over time at a time: a ``<select>`` that switches the image (links when scripts are off)."""
    if not figs:
        return ""
    sel_id, img_id = f"{prefix}trial_select", f"{prefix}trial_img"
    options = "".join(f"<option value='{html.escape(f)}'>{html.escape(t)}</option>" for f, t in figs)
    links = " · ".join(f"<a href='{html.escape(f)}'>{html.escape(t.split(' — ')[0])}</a>" for f, t in figs)
    more = "" if len(figs) >= n_trials else f" (the first {len(figs)} of {n_trials} trials; every trial's numbers: trials.csv)"
    return (f"<h3 id='{prefix}trial_beliefs'>Belief over time, one trial at a time</h3>"
            "<p class='small'>The joystick, gaze and fused beliefs in the goal the user wanted, over the trial's own time; "
            f"the bold line is the belief the condition's assistance acts on (teleoperation: none acts; joystick shown){html.escape(more)}.</p>"
            f"<p><label for='{sel_id}'>trial: </label><select id='{sel_id}' "
            f"onchange=\"document.getElementById('{img_id}').src = this.value\">{options}</select></p>"
            f"<img id='{img_id}' src='{html.escape(figs[0][0])}' alt='belief over time of the chosen trial'>"
            f"<details><summary class='small'>all trials as links</summary><p class='small'>{links}</p></details>")


def goal_page(result, out, *, control=None, provenance: dict | None = None) -> str:
    """A whole report page for a goal study."""
    body = goal_section(result, out, control=control)
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>gazeassist goal-assistance study</title><style>{_CSS}</style></head>
<body>
<h1>gazeassist: simulated goal-assistance study</h1>
<p class="small">Trials took {result.wall_time_s + (control.wall_time_s if control is not None else 0):.0f} s of wall time
{'' if not provenance or provenance.get('process_wall_time_s') is None else f"(the whole command to this page, imports included: {provenance['process_wall_time_s']:.0f} s)"}. Per-trial numbers:
<a href="trials.csv">trials.csv</a>; all numbers: <a href="metrics.json">metrics.json</a>.</p>
{body}
{provenance_html(provenance)}
</body></html>
"""


def write_goal_report(result, out, *, control=None, provenance: dict | None = None) -> Path:
    """``report.html`` of a goal study: summary, hypotheses (thesis level and uninformative control), plots."""
    from gazeassist.base.atomic_files import write_text_atomic

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    return write_text_atomic(out / "report.html", goal_page(result, out, control=control, provenance=provenance))
