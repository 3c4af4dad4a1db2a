"""What every column of a study's ``trials.csv`` and every key of its ``metrics.json`` means.

One place for the descriptions, so that the documentation page (``docs/schema.md``,
written by ``gazeassist schema -o docs/schema.md``) is generated from the code and cannot
drift: a test runs real studies and fails when one of their columns or keys has no
description here, when a description here matches nothing they write, or when the
committed page differs from :func:`render_markdown`.

Three studies write these files:

- ``demo`` (the control study of :mod:`gazeassist.study.runner`): ``OUT/trials.csv``,
  ``OUT/metrics.json``;
- the goal-assistance study (``study --design goal``; the demo's ``OUT/goal/``):
  :mod:`gazeassist.study.goal_study`;
- the obstacle study (``study --design obstacle`` = ``obstacle study``):
  :mod:`gazeassist.study.obstacle_study`.

Names are patterns: ``{belief}`` stands for each belief's prefix, ``{condition}`` for a
condition name, and so on (:data:`PLACEHOLDERS`). Configuration and simulated-user keys
take their descriptions from the ``Attributes`` sections of the dataclasses that hold
them (:func:`attribute_docs`), so a new field without a docstring line fails the test too.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

#: Placeholders in names: what each stands for (shown on the page) and the regular expression it matches.
PLACEHOLDERS: dict[str, tuple[str, str]] = {
    "belief": ("a belief's prefix: `joystick_`, `gaze_`, `fused_` (the study's trust in gaze: calibrated weight and, "
               "with trust = checked, the joystick check), `fused_nocheck_` (the calibrated weight without the check), "
               "`fused_uncal_` (weight 1, the exact rule) or nothing (the condition's own belief, named in `belief`; "
               "`uncal_` / `nocheck_` = its variants)", r"(?:joystick_|gaze_|fused_uncal_|fused_nocheck_|fused_|uncal_|nocheck_|)"),
    "pct": ("a progress level in percent: 10, 25, 50, 75", r"(?:10|25|50|75)"),
    "progress": ("`time` (fraction of the trial's time) or `distance` (fraction of the start-to-goal distance covered)",
                 r"(?:time|distance)"),
    "condition": ("a condition name (e.g. `teleoperation`, `joystick+gaze`, `fixed`, `gaze`)", r"[^.\[\]]+"),
    "kind": ("an obstacle kind: `safe` or `precarious`", r"(?:safe|precarious)"),
    "hypothesis": ("a hypothesis name (e.g. `H1_teleoperation`, `H2_teleoperation_distance`)", r"H[0-9][^.\[\]]*"),
    "versus": ("a pairwise comparison of H2: `vs_joystick` or `vs_gaze`", r"vs_(?:joystick|gaze)"),
    "level": ("an informativeness level of the mismatch control (e.g. `0.25`)", r"[0-9.]+"),
    "test": ("a paired test's name (condition pair and obstacle kind)", r"[^.\[\]]+"),
    "key": ("any key (a name chosen by the data)", r"[^.\[\]]+"),
}


@dataclass(frozen=True)
class Field:
    """One documented column or key: a name pattern (with ``{placeholders}``), its meaning (units in it).

    ``optional``: written only by some runs (a control, a sweep, a pre-registration), so a
    run without it does not make the description look stale.
    """

    name: str
    description: str
    optional: bool = False

    @property
    def regex(self) -> re.Pattern:
        parts = re.split(r"(\{[a-z]+\})", self.name)
        rx = "".join(PLACEHOLDERS[p[1:-1]][1] if p.startswith("{") and p[1:-1] in PLACEHOLDERS else re.escape(p)
                     for p in parts)
        return re.compile(rx)


# --------------------------------------------------------------------------- dataclass docs
def attribute_docs(cls) -> dict[str, str]:
    """``{field: description}`` from the ``Attributes`` section of a dataclass's docstring.

    Entries are ``name: text`` (or ``a, b: text`` for several fields) at the section's
    indentation; deeper-indented lines continue the entry above.
    """
    doc = (cls.__doc__ or "").expandtabs()
    lines = doc.splitlines()
    try:
        start = next(i for i, ln in enumerate(lines) if ln.strip() == "Attributes")
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    indent, names, text = None, [], []

    def flush() -> None:
        for n in names:
            out[n] = " ".join(text).strip()

    for ln in lines[start + 2:]:
        if not ln.strip():
            continue
        ind = len(ln) - len(ln.lstrip())
        if indent is None:
            indent = ind
        m = re.match(r"\s*([A-Za-z_][\w, ]*):\s*(.*)$", ln)
        if ind == indent and m:
            flush()
            names, text = [n.strip() for n in m.group(1).split(",")], [m.group(2)]
        elif ind > indent:
            text.append(ln.strip())
        else:
            break
    flush()
    return out


#: Fields whose dataclass docstring has no line of their own yet (in modules this one may not
#: edit); each names the class, so that the line can move into its docstring.
DOCSTRING_GAPS: dict[tuple[str, str], str] = {
    ("GoalStudyConfig", "n_calibration_trials"): "teleoperation trials per evaluated user that fit their gaze fusion weight (trust = checked or calibrated)",
    ("ObstacleAssistParams", "extra"): "further keyword settings passed to the obstacle term (empty by default)",
}


def dataclass_fields(prefix: str, cls, *, what: str, nested: dict[str, tuple[type, str]] | None = None) -> list[Field]:
    """Fields ``prefix.<field>`` of dataclass ``cls`` described by its docstring (nested dataclasses recursed).

    A field with no docstring line (and none in :data:`DOCSTRING_GAPS`) gets no entry, so
    that the test names it as undocumented.
    """
    docs = {**{f: d for (c, f), d in DOCSTRING_GAPS.items() if c == cls.__name__}, **attribute_docs(cls)}
    nested = nested or {}
    out = []
    for f in fields(cls):
        if f.name in nested:
            sub_cls, sub_what = nested[f.name]
            out += dataclass_fields(f"{prefix}.{f.name}", sub_cls, what=sub_what)
        elif f.name in docs:
            out.append(Field(f"{prefix}.{f.name}", f"{docs[f.name]} ({what})"))
    return out


# --------------------------------------------------------------------------- trials.csv
_COMMON_TRIAL = [
    Field("trial_id", "trial name: `<user>_trial<k>_<condition>` (goal and control studies) or with the obstacle kind; also the folder under `trials/`"),
    Field("user_id", "simulated user (`user_<i>`)"),
    Field("condition", "control condition the trial ran under (assistance policy)"),
    Field("seed", "the trial's seed: the same in every condition for one user and trial index (paired design)"),
    Field("goal", "the morsel the user wanted at the start"),
    Field("success", "the fork tip reached the final goal within 1 cm and π/48 rad before the user gave up (bool)"),
    Field("completion_time_s", "time from the start to the user pressing done, s (the give-up time for a failed trial, except in the obstacle study: NaN there)"),
    Field("collision_steps", "control steps in which the arm touched the table, plate or obstacle"),
    Field("trial_index", "index k of the trial within its user (0-based; the same seed in every condition)"),
]

DEMO_TRIALS = _COMMON_TRIAL + [
    Field("scenario", "scenario name or TOML path"),
    Field("goal_changed", "the user changed their mind during the trial (final goal ≠ first goal, bool)"),
    Field("gave_up", "the user gave up (patience ran out, bool)"),
    Field("n_mode_switches", "joystick mode switches in the trial"),
    Field("stuck_steps", "control steps with the arm stuck (kinematic failure, a joint at its limit)"),
    Field("configured_tool_share", "the user's configured share of fixations on the end-effector or fork (`p_tool`; the thesis' 68.1 % is its centre) — an input, not a finding"),
    Field("truth_n_fixations", "fixations the simulated eye made (simulator truth)"),
    Field("truth_tool_share", "share of the true fixations on the end-effector or fork"),
    Field("truth_planning_glance", "the true fixations hold a planning glance (tool → goal → tool while still, before the first input; bool)"),
    Field("gaze_lost_share", "share of gaze samples lost by the simulated tracker (NaN position)"),
    Field("detected_n_fixations", "fixations found by the event detector"),
    Field("detected_tool_share", "share of detected fixations labeled end-effector or fork"),
    Field("detected_planning_glance", "the detected and labeled fixations hold a planning glance (same rule as the truth; bool)"),
    Field("label_accuracy", "share of detected fixations whose label is the object the simulated eye looked at for most of the fixation"),
    Field("label_accuracy_tool_merged", "label accuracy with end-effector and fork tip counted as one object"),
    Field("event_agreement", "share of gaze samples where detector and truth agree on fixation / not fixation"),
]

GOAL_TRIALS = _COMMON_TRIAL + [
    Field("final_goal", "the morsel the user wanted at the end (differs from `goal` after a change of mind)"),
    Field("goal_changed", "the user changed their mind during the trial (bool)"),
    Field("gaze_informativeness", "the user's gaze goal informativeness (1 = thesis level, 0 = gaze unrelated to the goal)"),
    Field("gave_up", "the user gave up (patience ran out, bool)"),
    Field("n_mode_switches", "joystick mode switches in the trial"),
    Field("n_steps", "control steps from the start to done (the rows the beliefs are scored on)"),
    Field("n_fixations_streamed", "fixations the streaming detector closed while replaying the trial"),
    Field("goal_glance_share", "simulator truth, for reporting only: the wanted goal's share of the true fixations on morsels"),
    Field("input_time_s", "time with the stick deflected (beyond the deadzone), s"),
    Field("path_length_m", "fork-tip path length from the start to done, m"),
    Field("disagreement", "mean 1 − cos between the user's commanded twist and the twist the fork made, over steps with input (0 agree, 1 orthogonal, 2 opposite; 1 cm = π/48 rad)"),
    Field("{belief}log_loss_integral_{progress}", "integral over progress (0–1) of the log loss −ln p(wanted goal), nats; lower is better, a uniform belief over 3 goals scores ln 3 = 1.10 (the H1/H2 number)"),
    Field("{belief}log_loss_mean", "mean log loss over the control steps, nats"),
    Field("{belief}top_accuracy_{pct}_{progress}", "1 if the belief's top goal is the wanted goal when the trial is {pct} % through, else 0"),
    Field("{belief}true_goal_leads_s", "time from which the final goal is the belief's top goal for good, s (the trial's duration if it does not lead at the end)"),
    Field("{belief}true_goal_leads_fraction", "`true_goal_leads_s` as a fraction of the trial's duration"),
    Field("{belief}true_goal_leads_at_end", "the final goal is the belief's top goal at done (bool)"),
    Field("gaze_weight", "the gaze exponent w1 of the fused belief (calibrated trust: fitted on the user's own calibration trials; 1 = the exact rule)"),
    Field("trust_check_prior", "the joystick check's starting weight of the gaze-informed model (trust = checked; empty: no check)"),
    Field("belief", "the belief the condition's assistance acts on and that the un-prefixed columns repeat (`joystick`, `gaze` or `fused`; teleoperation: joystick)"),
    Field("user_index", "index of the simulated user (0-based)"),
    Field("order_index", "position of the condition in the user's counterbalanced order"),
    Field("online_offline_max_diff", "largest difference between the belief the closed loop acted on and the replayed one (0 = the same code; inf = different lengths)"),
]

OBSTACLE_TRIALS = _COMMON_TRIAL + [
    Field("kind", "obstacle kind: `safe` (contact is harmless) or `precarious` (knocked over within its hidden margin)"),
    Field("knockover", "1.0 if the precarious obstacle was knocked over, else 0.0"),
    Field("knockover_time_s", "time of the knock-over, s (empty if none)"),
    Field("obstacle_contact", "1.0 if the arm came within 1 mm of the obstacle, else 0.0"),
    Field("min_clearance_m", "smallest arm–obstacle clearance over the trial, m"),
    Field("path_length_m", "fork-tip path length, m"),
    Field("disagreement_mean", "mean disagreement between the user's command and the assisted command over steps with input (1 − cos)"),
    Field("assist_speed_mean_m_s", "mean speed of the obstacle term's push, m/s"),
    Field("beta_max", "largest obstacle-term height beta over the trial"),
    Field("n_obstacle_glances_truth", "true fixations on the obstacle (simulator truth)"),
    Field("hidden_margin_m", "the precarious obstacle's hidden knock-over margin, drawn per user and trial, m (0 for a safe obstacle)"),
    Field("start_clearance_m", "arm–obstacle clearance at the start, m"),
    Field("obstacle_shift_m", "sideways (x) shift of the obstacle drawn per user and trial, m"),
]


# --------------------------------------------------------------------------- metrics.json
_PROVENANCE = [
    Field("provenance.gazeassist_version", "gazeassist version that wrote the file"),
    Field("provenance.commit", "git commit of the checkout (null outside a git checkout)"),
    Field("provenance.python", "Python version"),
    Field("provenance.command_line", "the command line as typed"),
    Field("provenance.started_utc", "when the command started (UTC, ISO 8601)"),
    Field("provenance.wall_time_s", "wall time from the command's start to this stamp, s"),
    Field("provenance.process_wall_time_s", "wall time since the process started (imports included), s"),
    Field("provenance.seeds.{key}", "the seeds the run used, by option name"),
    Field("wall_time_s", "wall time of the trials (simulation and analysis, without imports and report), s"),
    Field("notes", "plain-language notes about the run (e.g. skipped stages, too few users), list of strings"),
]


def _user_fields(prefix: str) -> list[Field]:
    from gazeassist.sim.gaze_model import GazeParams
    from gazeassist.sim.gaze_taskstate import TaskStateParams
    from gazeassist.sim.user import UserParams

    return dataclass_fields(prefix, UserParams, what="simulated user", nested={
        "gaze": (GazeParams, "simulated user's gaze"), "taskstate": (TaskStateParams, "simulated user's task-state gaze generator")})


def _demo_metrics() -> list[Field]:
    from gazeassist.study.runner import StudyConfig

    summary = [
        Field("n_trials", "trials"),
        Field("success_rate", "share of successful trials"),
        Field("completion_time_s_mean", "mean completion time of the successful trials, s"),
        Field("completion_time_s_median", "median completion time of the successful trials, s"),
        Field("mode_switches_mean", "mean mode switches per trial"),
        Field("truth_tool_share", "share of all true fixations on the end-effector or fork (pooled over trials)"),
        Field("truth_planning_glance_rate", "share of trials with a planning glance in the true fixations"),
        Field("detected_tool_share", "share of all detected fixations labeled end-effector or fork (pooled; `analyze` prints the same number)"),
        Field("detected_planning_glance_rate", "share of trials with a planning glance in the detected fixations (the rule `analyze` uses)"),
        Field("label_accuracy", "fixation label accuracy pooled over fixations"),
        Field("label_accuracy_tool_merged", "label accuracy with end-effector = fork"),
        Field("event_agreement", "mean sample agreement fixation / not, detector vs truth"),
    ]
    out = dataclass_fields("config", StudyConfig, what="study configuration")
    for scope, what in (("summary.overall", "all trials"), ("summary.by_condition.{condition}", "one condition's trials")):
        out += [Field(f"{scope}.{f.name}", f"{f.description} ({what})") for f in summary]
    return out + _user_fields("users[]") + _PROVENANCE


_TEST_FIELDS = [
    ("statement", "the hypothesis in words (metric and the order claimed)"),
    ("metric", "the metric compared"),
    ("comparison", "which beliefs or conditions: 'beliefs on teleoperation trials' (the clean paired test) or 'across conditions'"),
    ("n", "users in the paired test (per-user means)"),
    ("mean_a", "mean of the first belief's per-user values"),
    ("mean_b", "mean of the second belief's per-user values"),
    ("mean_diff", "mean per-user difference a − b"),
    ("median_diff", "median per-user difference a − b"),
    ("ci95", "BCa bootstrap 95 % interval of the mean difference, [low, high] (NaN when too few users)"),
    ("ci95_note", "why there is no interval (e.g. fewer than 3 users)"),
    ("p_value", "one-sided Wilcoxon signed-rank p"),
    ("effect", "matched-pairs rank-biserial correlation (−1: lower for every user)"),
    ("holds", "p < 0.05 in the claimed direction (bool)"),
    ("min_possible_p", "the smallest p the test can give at this n: 1/2^n (every user better)"),
    ("can_hold", "min_possible_p < 0.05: the hypothesis can hold at this n at all (bool)"),
]

_GOAL_CONDITION_FIELDS = [
    ("n_trials", "trials"),
    ("n_users", "users"),
    ("belief", "the belief the condition acts on (and its un-prefixed numbers score)"),
    ("success_rate", "share of successful trials"),
    ("completion_time_s_mean", "mean completion time of the successful trials, s"),
    ("completion_time_s_median", "median completion time of the successful trials, s"),
    ("{belief}log_loss_integral_{progress}", "mean over trials of the trials.csv column of that name, nats"),
    ("input_time_s", "mean joystick input time, s"),
    ("n_mode_switches", "mean mode switches per trial"),
    ("path_length_m", "mean fork-tip path length, m"),
    ("disagreement", "mean assistance–user disagreement (1 − cos)"),
    ("true_goal_leads_s", "mean time from which the final goal leads for good, s"),
    ("top_accuracy_{pct}_{progress}", "share of trials whose own belief's top goal is right at that progress"),
    ("gaze_weight_mean", "mean fused-belief gaze weight over the trials"),
]


#: Fields of a test that H2's two pairwise comparisons (``vs_joystick``, ``vs_gaze``) do not repeat.
_TEST_ONLY_TOP = ("statement", "metric", "comparison")


def _test_fields(prefix: str, *, optional: bool = False) -> list[Field]:
    return [Field(f"{prefix}.{n}", d, optional) for n, d in _TEST_FIELDS]


def _goal_block(prefix: str, *, optional: bool = False) -> list[Field]:
    """Per-condition numbers and hypotheses (the study's, or its control's / a mismatch level's)."""
    out = [Field(f"{prefix}conditions.{{condition}}.{n}", d + " (per condition)", optional) for n, d in _GOAL_CONDITION_FIELDS]
    out += _test_fields(f"{prefix}hypotheses.{{hypothesis}}", optional=optional)
    out += [Field(f"{prefix}hypotheses.{{hypothesis}}.{{versus}}.{n}", d + " (one of H2's two comparisons)", optional)
            for n, d in _TEST_FIELDS if n not in _TEST_ONLY_TOP]
    return out


def _goal_metrics() -> list[Field]:
    from gazeassist.study.goal_study import GoalStudyConfig

    out = [Field("design", "study design: `goal`")] + dataclass_fields("config", GoalStudyConfig, what="study configuration")
    out += _goal_block("")
    out += [
        Field("gaze_model.kind", "class of the gaze goal model"),
        Field("gaze_model.trained_on", "where its parameters came from (`given` defaults, or the training users)"),
        Field("gaze_model.params.{key}", "the gaze goal model's fitted or given parameters (see the model class)"),
        Field("gaze_model.{key}", "further facts about the gaze goal model's fit (e.g. alpha, training sizes)", True),
        Field("sweep", "informativeness sweep, one record per level, belief and metric (null when not run)"),
        Field("sweep[].{key}", "a sweep record's field (as the columns of sweep.csv)", True),
        Field("trust.mode", "`checked` (calibrated weight and the online joystick check), `calibrated` (per-user fusion weight fitted on calibration trials) or `none`"),
        Field("trust.n_calibration_trials", "calibration trials per user"),
        Field("trust.gaze_weight_per_user", "each user's fitted gaze weight (0 = gaze ignored for that user)"),
        Field("trust.gaze_weight_mean", "mean fitted gaze weight"),
        Field("trust.{key}", "further facts about the trust calibration", True),
        Field("no_harm.threshold_nats", "the fused belief may be worse than the joystick belief by at most this, nats"),
        Field("no_harm.metric", "metric of the no-harm check"),
        Field("no_harm.{key}.fused_minus_joystick", "mean fused − joystick difference on teleoperation trials, nats (`trusted`: the study's trust; `weight_only`: calibrated weight, no check; `uncalibrated`: weight 1)"),
        Field("no_harm.{key}.worst_user", "the worst user's fused − joystick difference, nats"),
        Field("no_harm.{key}.n_users", "users in the check"),
        Field("no_harm.{key}.holds", "no user is worse than the threshold (bool)"),
        Field("preregistration.{key}", "the pre-registration (hypotheses, metrics, users, seeds, tests, alpha) copied in before any work", True),
        Field("preregistration.{key}.{key}", "the pre-registration, nested entries", True),
        Field("mismatch.{level}.gaze_informativeness", "informativeness of the tested users (mismatch control)", True),
        Field("mismatch.{level}.trained_at", "informativeness the gaze model was trained at", True),
        Field("mismatch.{level}.notes", "notes of that run", True),
        Field("mismatch.{level}.trust.{key}", "trust calibration of the mismatch run (as `trust`)", True),
        Field("mismatch.{level}.no_harm.{key}", "no-harm check of the mismatch run (as `no_harm`)", True),
        Field("mismatch.{level}.no_harm.{key}.{key}", "no-harm check of the mismatch run (as `no_harm`)", True),
        Field("control.gaze_informativeness", "informativeness of the uninformative control (0)", True),
        Field("control.notes", "notes of the control run", True),
        Field("control.gaze_brings_no_gain", "no hypothesis holds in the control (bool): gaze brings no gain when it carries no information", True),
        Field("control.gaze_model.{key}", "the control's gaze model (as `gaze_model`)", True),
        Field("control.gaze_model.params.{key}", "the control's gaze model parameters", True),
    ]
    for pre in ("mismatch.{level}.", "control."):
        out += _goal_block(pre, optional=True)
    return out + _PROVENANCE


def _obstacle_metrics() -> list[Field]:
    from gazeassist.study.obstacle_policies import ObstacleAssistParams
    from gazeassist.study.obstacle_study import ObstacleStudyConfig

    per = [("n_trials", "trials"), ("knockovers", "knock-overs"), ("knockover_rate", "share of trials knocked over"),
           ("collisions", "collision steps, summed"), ("obstacle_contacts", "trials with contact"),
           ("min_clearance_m_mean", "mean minimum clearance, m"), ("completion_time_s_mean", "mean completion time of successful trials, s"),
           ("success_rate", "share of successful trials"), ("path_length_m_mean", "mean fork-tip path, m"),
           ("disagreement_mean", "mean disagreement (1 − cos)")]
    out = [Field("design", "study design: `obstacle`")]
    out += dataclass_fields("config", ObstacleStudyConfig, what="study configuration",
                            nested={"params": (ObstacleAssistParams, "obstacle term setting")})
    out += [Field(f"conditions.{{condition}}.{{kind}}.{n}", f"{d} (per condition and obstacle kind)") for n, d in per]
    out += [Field(f"tests.{{test}}.{{key}}.{n}", f"{d} (a paired test of two conditions, e.g. `gaze_vs_fixed`, on one "
                  "outcome, e.g. `knockover_rate_precarious`; a = the first condition)") for n, d in _TEST_FIELDS
            if n not in _TEST_ONLY_TOP]
    out += [
        Field("tests.{test}.{key}.ratio_of_means", "completion-time tests: mean of a / mean of b"),
        Field("notes.training.train_users", "users that fitted the gaze baseline and the learned concern score (held out from the evaluation)"),
        Field("notes.training.train_trials", "training trials"),
        Field("notes.training.baseline_share", "the obstacle's baseline share of fixations (the gaze score's r = 0 level)"),
        Field("notes.training.learned_coef.{key}", "the learned concern score's logistic coefficient per feature", True),
        Field("notes.training.learned_error", "why the learned concern score could not be fitted", True),
        Field("notes.concern_auc.{condition}.auc_gaze_score", "ROC AUC of the gaze concern score for 'the user is worried' (precarious and close), per step"),
        Field("notes.concern_auc.{condition}.auc_distance_score", "ROC AUC of the distance-only score, per step (the baseline)"),
        Field("notes.concern_auc.{condition}.n_steps", "control steps scored"),
        Field("notes.concern_auc.{condition}.concerned_share", "share of steps at which the user is worried"),
        Field("notes.targets.{key}.{key}", "the design's success targets (gaze halves knock-overs vs fixed; safe-obstacle time within 10 % of fixed): the numbers and `holds`"),
        Field("notes.users[].{key}", "the evaluated users' obstacle behaviour (care, buffer, worry weight and clearance, kind link)"),
        Field("notes.params.{key}", "the obstacle term's settings (as `config.params`)"),
    ]
    return out + [f for f in _PROVENANCE if f.name != "notes"]


# --------------------------------------------------------------------------- the documents
@dataclass(frozen=True)
class Document:
    """One documented file: a title, which commands write it, its fields."""

    key: str
    title: str
    written_by: str
    fields: tuple[Field, ...]
    kind: str  # "columns" or "keys"


def documents() -> list[Document]:
    """Every documented file, in the order of the page."""
    return [
        Document("demo_trials", "demo: `trials.csv`", "`gazeassist demo` (OUT/trials.csv): one row per trial of the control study", tuple(DEMO_TRIALS), "columns"),
        Document("demo_metrics", "demo: `metrics.json`", "`gazeassist demo` (OUT/metrics.json)", tuple(_demo_metrics()), "keys"),
        Document("goal_trials", "goal study: `trials.csv`", "`gazeassist study --design goal` and the demo's OUT/goal/trials.csv: one row per trial", tuple(GOAL_TRIALS), "columns"),
        Document("goal_metrics", "goal study: `metrics.json`", "`gazeassist study --design goal` and the demo's OUT/goal/metrics.json", tuple(_goal_metrics()), "keys"),
        Document("obstacle_trials", "obstacle study: `trials.csv`", "`gazeassist study --design obstacle` (= `obstacle study`): one row per trial", tuple(OBSTACLE_TRIALS), "columns"),
        Document("obstacle_metrics", "obstacle study: `metrics.json`", "`gazeassist study --design obstacle` (= `obstacle study`)", tuple(_obstacle_metrics()), "keys"),
    ]


def document(key: str) -> Document:
    """The document called ``key`` (see :func:`documents`)."""
    for d in documents():
        if d.key == key:
            return d
    raise KeyError(key)


# --------------------------------------------------------------------------- checking real files
def json_paths(obj, prefix: str = "") -> list[str]:
    """Leaf paths of a JSON value: ``a.b`` for mappings, ``a[]`` for the elements of a list of objects.

    A list of plain values (or an empty list) and ``null`` are leaves.
    """
    if isinstance(obj, dict):
        if not obj and prefix:
            return [prefix]
        out: list[str] = []
        for k, v in obj.items():
            out += json_paths(v, f"{prefix}.{k}" if prefix else str(k))
        return list(dict.fromkeys(out))
    if isinstance(obj, list) and obj and any(isinstance(v, (dict, list)) for v in obj):
        out = []
        for v in obj:
            out += json_paths(v, prefix + "[]")
        return list(dict.fromkeys(out))
    return [prefix]


def _describe(name: str, doc: Document) -> Field | None:
    for f in doc.fields:
        if f.regex.fullmatch(name):
            return f
    return None


def undocumented(names, doc: Document) -> list[str]:
    """Names (columns or JSON paths) that no field of ``doc`` describes."""
    return [n for n in names if _describe(n, doc) is None]


def unused(names_seen, doc: Document) -> list[str]:
    """Field patterns of ``doc`` that match none of ``names_seen`` (stale descriptions, or outputs not exercised)."""
    seen = list(names_seen)
    return [f.name for f in doc.fields if not f.optional and not any(f.regex.fullmatch(n) for n in seen)]


def document_for_folder(folder: str | Path) -> tuple[Document, Document]:
    """The (trials.csv, metrics.json) documents that fit a study's output folder (by metrics.json's ``design``)."""
    from gazeassist.base.errors import GazeassistError

    path = Path(folder) / "metrics.json"
    try:
        design = json.loads(path.read_text(encoding="utf-8")).get("design", "demo")
    except FileNotFoundError:
        raise GazeassistError("no metrics.json: not a study's output folder", file=path) from None
    except (ValueError, AttributeError) as exc:
        raise GazeassistError(f"not a study's metrics.json: {exc}", file=path) from None
    if design not in ("demo", "goal", "obstacle"):
        raise GazeassistError(f"unknown design '{design}'", file=path, column="design")
    return document(f"{design}_trials"), document(f"{design}_metrics")


def check_folder(folder: str | Path) -> dict[str, list[str]]:
    """Undocumented columns of ``trials.csv`` and keys of ``metrics.json`` in a study's output folder."""
    import csv

    folder = Path(folder)
    tdoc, mdoc = document_for_folder(folder)
    with open(folder / "trials.csv", newline="", encoding="utf-8") as fh:
        columns = next(csv.reader(fh), [])
    keys = json_paths(json.loads((folder / "metrics.json").read_text(encoding="utf-8")))
    return {"trials.csv": undocumented(columns, tdoc), "metrics.json": undocumented(keys, mdoc)}


# --------------------------------------------------------------------------- the page
def _md(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def render_markdown() -> str:
    """The schema page (``docs/schema.md``), generated from the descriptions above."""
    parts = [
        "# Output schema: `trials.csv` and `metrics.json`",
        "",
        "<!-- generated by `gazeassist schema -o docs/schema.md` from src/gazeassist/report/schema.py; "
        "do not edit by hand (tests/report/test_report_schema.py fails when this page is stale) -->",
        "",
        "Every study writes one row per trial to `trials.csv` and its summary numbers to `metrics.json`. "
        "This page says what each column and key means, with units (names carry them: `_s` seconds, `_m` metres, "
        "`_m_s` metres per second; shares and rates are fractions 0–1; log losses in nats). "
        "Check a folder of your own against it with `gazeassist schema --check OUT`.",
        "",
        "Names are patterns; a `{placeholder}` stands for:",
        "",
    ]
    parts += [f"- `{{{k}}}`: {v[0]}" for k, v in PLACEHOLDERS.items()]
    parts.append("")
    parts.append("In `metrics.json` paths, `a.b` is key `b` inside `a` and `a[]` an element of the list `a`.")
    for d in documents():
        parts += ["", f"## {d.title}", "", f"Written by {d.written_by}.", "",
                  f"| {'column' if d.kind == 'columns' else 'key'} | meaning |", "|---|---|"]
        parts += [f"| `{_md(f.name)}` | {_md(f.description)} |" for f in d.fields]
    return "\n".join(parts) + "\n"
