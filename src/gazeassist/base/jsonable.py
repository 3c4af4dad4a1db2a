"""JSON for the numbers gazeassist writes (``metrics.json``, ``trial.json``, score files).

``json.dumps(obj, default=json_default)`` writes numpy scalars as numbers, arrays and
tuples as lists and paths as strings; anything else is still a ``TypeError``, so a value
that cannot be written is never turned into text silently.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def json_default(o):
    """``default=`` hook for :func:`json.dumps`: numpy scalars, arrays, tuples, paths."""
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, (np.ndarray, tuple)):
        return np.asarray(o).tolist() if isinstance(o, np.ndarray) else list(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
