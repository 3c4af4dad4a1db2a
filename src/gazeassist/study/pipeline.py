"""The offline analysis run on every simulated trial: event detection, then gaze labeling.

The detector (:func:`gazeassist.events.detect_fixations`) and the labeler
(:func:`gazeassist.labeling.label_fixations`) come from their own layers. If either is
missing from this installation the stage is skipped and the reason is returned, so a
study still runs (task metrics and ground-truth gaze statistics need neither).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

from gazeassist.base.errors import DataWarning
from gazeassist.base.types import Fixations, SampleEvents


@dataclass
class Analysis:
    """Pipeline output for one trial.

    Attributes
    ----------
    fixations: detected fixations, with ``extra["label"]`` and ``p_<name>`` when labeled.
    events: per-sample detected events.
    labeled: whether labeling ran.
    """

    fixations: Fixations | None
    events: SampleEvents | None
    labeled: bool


def available_stages() -> dict[str, str | None]:
    """Stage -> ``None`` if importable, else the reason it is not."""
    out: dict[str, str | None] = {}
    try:
        from gazeassist.events import detect_fixations  # noqa: F401
        out["detection"] = None
    except ImportError as exc:
        out["detection"] = f"event detection not available ({exc})"
    try:
        from gazeassist.labeling import label_fixations  # noqa: F401
        out["labeling"] = None
    except ImportError as exc:
        out["labeling"] = f"gaze labeling not available ({exc})"
    return out


def analyse_trial(result, *, detector: str = "ibmm", labeler: str | None = None) -> Analysis:
    """Detect fixations in a trial's measured gaze and label them against its keypoints.

    Parameters
    ----------
    result: a :class:`~gazeassist.sim.trial.TrialResult`.
    detector: ``gazeassist.events`` method name.
    labeler: ``gazeassist.labeling`` method name; default the library's default
        (:data:`gazeassist.labeling.DEFAULT_METHOD`).
    """
    stages = available_stages()
    if stages["detection"] is not None:
        return Analysis(None, None, False)
    from gazeassist.events import detect_fixations

    with warnings.catch_warnings():
        # lost samples (blinks, dropouts) are expected in simulated gaze; trial.json counts them
        warnings.simplefilter("ignore", DataWarning)
        det = detect_fixations(result.gaze, result.camera, method=detector)
        if stages["labeling"] is not None or len(det.fixations) == 0:
            return Analysis(det.fixations, det.events, False)
        from gazeassist.labeling import label_fixations

        kwargs = {} if labeler is None else {"method": labeler}
        labeled = label_fixations(det.fixations, result.gaze, result.keypoints, result.camera, **kwargs)
    return Analysis(labeled, det.events, True)
