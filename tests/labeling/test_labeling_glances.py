"""Fusing adjacent same-label fixations into glances."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.base.types import Fixations
from gazeassist.labeling import fuse_glances


def test_fuse_runs_with_duration_weighted_means():
    f = Fixations(
        np.array([0.0, 1.0, 2.0, 4.0]),
        np.array([0.5, 1.5, 3.0, 4.2]),
        np.array([10.0, 20.0, 50.0, 70.0]),
        np.array([0.0, 0.0, 5.0, 5.0]),
        {"label": np.array(["a", "a", "b", "a"]), "p_a": np.array([1.0, 0.5, 0.0, 1.0]), "p_b": np.array([0.0, 0.5, 1.0, 0.0]), "fixation_id": np.arange(4)},
    )
    g = fuse_glances(f)
    assert g.extra["label"].tolist() == ["a", "b", "a"]
    assert g.extra["n_fixations"].tolist() == [2, 1, 1]
    assert g.extra["first_fixation"].tolist() == [0, 2, 3]
    np.testing.assert_allclose(g.start_s, [0.0, 2.0, 4.0])
    np.testing.assert_allclose(g.end_s, [1.5, 3.0, 4.2])
    np.testing.assert_allclose(g.extra["duration_s"], [1.5, 1.0, 0.2])
    np.testing.assert_allclose(g.x_px, [15.0, 50.0, 70.0])  # equal durations: plain mean
    np.testing.assert_allclose(g.extra["p_a"], [0.75, 0.0, 1.0])
    assert "fixation_id" not in g.extra


def test_fuse_needs_labels():
    with pytest.raises(GazeassistError, match="'label'"):
        fuse_glances(Fixations.empty())


def test_no_fixations_fuse_to_no_glances_with_every_column():
    empty = Fixations(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), {"label": np.zeros(0, dtype=str)})
    g = fuse_glances(empty)
    assert len(g) == 0
    assert set(g.extra) >= {"label", "n_fixations", "duration_s", "first_fixation"}
    assert g.extra["label"].dtype.kind == "U"  # strings, as for a non-empty input
    assert g.extra["n_fixations"].dtype.kind == "i" and g.extra["first_fixation"].dtype.kind == "i"


def test_zero_duration_runs_take_the_plain_mean():
    """All durations zero in a run: x, y and p_ are the plain means of its fixations."""
    f = Fixations(
        np.array([0.0, 1.0, 1.0, 2.0]),
        np.array([0.0, 1.0, 1.0, 2.5]),
        np.array([10.0, 20.0, 50.0, 70.0]),
        np.array([1.0, 2.0, 6.0, 5.0]),
        {"label": np.array(["a", "b", "b", "a"]), "p_b": np.array([0.0, 0.4, 0.8, 0.0])},
    )
    g = fuse_glances(f)
    assert g.extra["label"].tolist() == ["a", "b", "a"]
    np.testing.assert_allclose(g.x_px, [10.0, 35.0, 70.0])
    np.testing.assert_allclose(g.y_px, [1.0, 4.0, 5.0])
    np.testing.assert_allclose(g.extra["p_b"], [0.0, 0.6, 0.0])


def test_short_unequal_durations_are_weighted():
    """Weights are the durations however short: 0.2 s and 0.6 s (total under 1 s)."""
    f = Fixations(np.array([0.0, 0.3]), np.array([0.2, 0.9]), np.array([10.0, 50.0]), np.array([0.0, 4.0]),
                  {"label": np.array(["a", "a"]), "p_a": np.array([1.0, 0.6])})
    g = fuse_glances(f)
    np.testing.assert_allclose(g.x_px, [(0.2 * 10.0 + 0.6 * 50.0) / 0.8])
    np.testing.assert_allclose(g.y_px, [3.0])
    np.testing.assert_allclose(g.extra["p_a"], [(0.2 * 1.0 + 0.6 * 0.6) / 0.8])
