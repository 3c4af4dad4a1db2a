"""Helpers shared by the events tests (not fixtures).

A uniquely named module, not ``conftest``: with several test folders on ``sys.path``
``from conftest import ...`` picks whichever conftest was imported first.
"""

import numpy as np


def boundary_errors(fix, truth) -> np.ndarray:
    """Per true fixation: max |start/end error| (s) of the best-overlapping detection (NaN: missed)."""
    errs = []
    for s, e in zip(truth.fixation_start_s, truth.fixation_end_s):
        ov = np.minimum(fix.end_s, e) - np.maximum(fix.start_s, s)
        if len(fix) == 0 or ov.max() <= 0:
            errs.append(np.nan)
            continue
        j = int(np.argmax(ov))
        errs.append(max(abs(fix.start_s[j] - s), abs(fix.end_s[j] - e)))
    return np.array(errs)


def intervals(fix):
    return list(zip(fix.extra["start_index"].tolist(), fix.extra["end_index"].tolist()))
