"""Pre-registration of a simulated goal study: what is tested, how, on what, decided before running.

:func:`preregistration_for` states it from a :class:`~gazeassist.study.goal_study.GoalStudyConfig`
(the CLI writes it to ``OUT/preregistration.json`` before any trial runs, and copies it
into ``metrics.json``); :data:`PROTOCOL` is the registered protocol of the fair goal study
(issue 19): the numbers below were fixed before any of its seeds ran, and its seeds
(:data:`FRESH_SEEDS`) were never used while designing the generator or the estimators
(design used seeds 0-11 and the test-suite seeds).
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from gazeassist.base.errors import GazeassistError

#: Seeds of the registered protocol, never used while designing.
FRESH_SEEDS = (90101, 90202, 90303)
#: One-sided tests at this level, per hypothesis (no correction across generators: each is
#: reported on its own, and the table says which hold under which generator).
ALPHA = 0.05

HYPOTHESES = {
    "H1": "gaze belief's log-loss integral (time) < joystick belief's (paired one-sided Wilcoxon across users; "
          "teleoperation trials, offline beliefs: H1_teleoperation; and across conditions: H1)",
    "H2": "fused belief's log-loss integral (time) < both the joystick's and the gaze belief's (same tests)",
    "H3_goal_inference": "joystick+gaze assistance completes faster than goal-agnostic assistance "
                         "(completion time over successful trials; paired per user)",
    "C_uninformative": "with gaze unrelated to the goal (informativeness 0, model retrained) no gaze-based belief "
                       "is significantly better than the joystick's",
    "C_mismatch": "model trained at the thesis level, users tested at informativeness 0, 0.25, 0.5: the fused "
                  "belief's log-loss integral is never worse than the joystick's by more than 0.05 nats "
                  "(mean over users, teleoperation trials), with the study's trust in gaze (trust = checked: calibrated weight "
                  "and the online joystick check)",
}
METRICS = ("log_loss_integral_time", "log_loss_integral_distance", "completion_time_s", "success_rate",
           "n_mode_switches")
#: The registered size (the minimum the issue asks for). Amended on 22 Dec 2026 before any
#: of its runs had produced a result (the first run was stopped after 3 minutes, at 1 of
#: 1184 trials): 1 trial per user and condition (was 2) and the mismatch control on
#: teleoperation trials only (its criterion is scored there), so that both generators x 3
#: seeds fit one session on 2 shared cores (584 trials per run instead of 1184).
PROTOCOL = {"users": 24, "trials": 1, "seeds": list(FRESH_SEEDS), "generators": ["taskstate", "glance"],
            "mismatch": [0.0, 0.25, 0.5], "mismatch_conditions": ["teleoperation"], "train_users": 8,
            "train_trials": 2, "calibration_trials": 2,
            "conditions": ["teleoperation", "joystick", "gaze", "joystick+gaze", "goal-agnostic"]}


def preregistration_for(config, *, control: bool = True, seeds=None) -> dict:
    """The pre-registration of a goal study configuration (hypotheses, metrics, size, seeds, tests, α)."""
    cfg = {**asdict(config), "conditions": list(config.conditions), "mismatch": list(config.mismatch)}
    return {
        "hypotheses": HYPOTHESES,
        "metrics": list(METRICS),
        "users": config.n_users,
        "trials_per_condition": config.n_trials,
        "seeds": list(seeds) if seeds is not None else [config.seed],
        "tests": "paired one-sided Wilcoxon signed-rank across users (per-user means), rank-biserial effect, "
                 "percentile-bootstrap 95 % interval of the mean per-user difference",
        "alpha": ALPHA,
        "controls": {"uninformative_retrained": bool(control), "mismatch": list(config.mismatch),
                     "goal_agnostic": "goal-agnostic" in config.conditions},
        "meets_registered_size": bool(config.n_users >= PROTOCOL["users"]),
        "config": cfg,
    }


def load_preregistration(path: str | Path) -> dict:
    """A pre-registration JSON file (an object with at least ``hypotheses`` and ``alpha``)."""
    p = Path(path)
    try:
        d = json.loads(p.read_text())
    except FileNotFoundError:
        raise GazeassistError("pre-registration file not found", file=p) from None
    except json.JSONDecodeError as exc:
        raise GazeassistError(f"not JSON ({exc.msg})", file=p, row=exc.lineno, column=exc.colno) from None
    if not isinstance(d, dict) or "hypotheses" not in d or "alpha" not in d:
        raise GazeassistError("a pre-registration needs 'hypotheses' and 'alpha'", file=p)
    return d
