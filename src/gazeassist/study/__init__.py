"""study layer (see DESIGN.md): simulated users x trials x conditions -> metrics.

- :class:`StudyConfig`, :func:`run_study` -> :class:`StudyResult` (``.table`` per trial,
  ``.summary`` per condition, ``.save(out)``);
- :func:`register_condition` to add a control policy (shared autonomy) beside teleoperation;
- :mod:`gazeassist.study.metrics`: the per-trial metrics and their definitions.
"""

from gazeassist.study.conditions import CONDITIONS, make_policy, register_condition
from gazeassist.study.metrics import summarize, trial_metrics
from gazeassist.study.pipeline import Analysis, analyse_trial, available_stages
from gazeassist.study.runner import StudyConfig, StudyResult, run_study, study_plan

__all__ = [
    "Analysis",
    "CONDITIONS",
    "StudyConfig",
    "StudyResult",
    "analyse_trial",
    "available_stages",
    "make_policy",
    "register_condition",
    "run_study",
    "study_plan",
    "summarize",
    "trial_metrics",
]
