"""How the joystick check's prior weight was chosen: design data, offline (issue 19).

:func:`collect` runs teleoperation trials of evaluated users at several gaze
informativeness levels with a gaze model trained at 1 (the mismatch control's setting) and
keeps each trial's per-step beliefs (:class:`~gazeassist.intent.gaze_trust.TrustSample`);
:func:`harm_by_prior` calibrates each user's gaze weight on their first trials and scores
the fused belief with the joystick check at each prior weight on their other trials,
against the joystick belief alone (mean fused − joystick log loss per step, nats).
:data:`~gazeassist.study.goal_study.JOYSTICK_CHECK_PRIOR` is the largest prior whose worst
harm over the design sets stays within half the no-harm bound. Run on design seeds only::

    python -m gazeassist.study.trust_design 777 taskstate 778 taskstate 777 glance
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from gazeassist.intent.fusion import FusedGoalBelief
from gazeassist.intent.gaze_trust import fit_gaze_weight

#: Informativeness levels the users are tested at (the model is trained at 1).
LEVELS = (0.0, 0.25, 0.5, 1.0)
#: Prior weights compared.
PRIORS = (0.1, 0.2, 0.3, 0.4, 0.5)


def collect(seed: int, generator: str, *, n_users: int = 8, n_trials: int = 4, workers: int = 2) -> dict:
    """{level: [(user index, trial index, TrustSample or None)]} for one design seed."""
    from gazeassist.study.execution import run_tasks
    from gazeassist.study.goal_study import GoalStudyConfig, calibration_plan, fit_gaze_model, run_goal_trial, training_plan

    cfg = GoalStudyConfig(n_users=n_users, n_trials=1, conditions=("teleoperation",), n_train_users=6, n_train_trials=2,
                          seed=seed, gaze_generator=generator, n_calibration_trials=n_trials)
    train = run_tasks(run_goal_trial, training_plan(cfg), workers=workers)
    model = fit_gaze_model("constant", [o.gaze_trial for o in train if o.gaze_trial is not None and len(o.gaze_trial.fixations)])
    out = {}
    for lvl in LEVELS:
        tasks = calibration_plan(replace(cfg, gaze_informativeness=lvl), gaze_model=model)
        outs = run_tasks(run_goal_trial, tasks, workers=workers)
        out[lvl] = [(t.user_index, t.trial_index, o.trust_sample) for t, o in zip(tasks, outs)]
    return out


def _log_loss(p: np.ndarray, wanted: np.ndarray) -> float:
    return float(np.mean(-np.log(np.maximum(p[np.arange(len(p)), wanted], 1e-12))))


def harm_by_prior(samples: dict, *, priors=PRIORS, n_fit: int = 2) -> dict:
    """{level: {prior: mean over held-out trials of fused − joystick log loss per step, nats}}."""
    out = {}
    for lvl, items in samples.items():
        by_user: dict = {}
        for ui, ti, s in items:
            if s is not None and len(s.timestamp_s):
                by_user.setdefault(ui, {})[ti] = s
        harm = {g: [] for g in priors}
        for trials in by_user.values():
            order = sorted(trials)
            if len(order) <= n_fit:
                continue
            w, _ = fit_gaze_weight([trials[k] for k in order[:n_fit]])
            for k in order[n_fit:]:
                s = trials[k]
                wanted = s.wanted.astype(int)
                joy = _log_loss(s.p_joystick, wanted)
                for g in priors:
                    fb = FusedGoalBelief(s.p_gaze.shape[1], weights=(w, 1.0), joystick_check=g)
                    harm[g].append(_log_loss(fb.run(s.timestamp_s, s.p_gaze, s.gaze_last_s, s.p_joystick), wanted) - joy)
        out[lvl] = {g: float(np.mean(v)) if v else float("nan") for g, v in harm.items()}
    return out


def main(argv: list[str]) -> None:
    pairs = list(zip(argv[::2], argv[1::2]))
    for seed, generator in pairs:
        for lvl, row in harm_by_prior(collect(int(seed), generator)).items():
            print(f"seed {seed} {generator} informativeness {lvl}: "
                  + "  ".join(f"prior {g}: {h:+.3f}" for g, h in row.items()), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
