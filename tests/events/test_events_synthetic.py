"""The synthetic gaze generators' truth and profiles (the detector tests rely on them: a wrong
truth or saccade shape would move every score computed against it)."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.base import CameraModel
from gazeassist.events.postprocess import FIX, SAC
from gazeassist.events.synthetic import main_sequence_duration_s, synthetic_head_free_gaze, synthetic_vor_gaze

CAM = CameraModel.pinhole(1280, 960, 900.0)


def _runs(mask):
    """(starts, ends) inclusive indices of the True runs of ``mask``."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_vor_truth_fixations_are_the_fix_runs_of_the_labels(seed):
    gaze, truth = synthetic_vor_gaze(8.0, 120.0, CAM, seed=seed)
    s, e = _runs(truth.labels == FIX)
    assert len(s) >= 2
    np.testing.assert_array_equal(truth.fixation_start_s, gaze.timestamp_s[s])
    np.testing.assert_array_equal(truth.fixation_end_s, gaze.timestamp_s[e])
    assert set(np.unique(truth.labels)) <= {FIX, SAC}


def test_vor_truth_when_the_recording_starts_in_a_saccade_or_a_fixation():
    starts = set()
    for seed in range(40):
        gaze, truth = synthetic_vor_gaze(3.0, 120.0, CAM, seed=seed)
        s, e = _runs(truth.labels == FIX)
        assert len(truth.fixation_start_s) == len(truth.fixation_end_s) == len(s)
        np.testing.assert_array_equal(truth.fixation_start_s, gaze.timestamp_s[s])
        starts.add(int(truth.labels[0]))
    assert FIX in starts  # at least the usual case


def test_head_free_saccades_follow_the_minimum_jerk_profile():
    """Each saccade moves monotonically from its start to its end ray, reaches half way at its
    middle (minimum jerk: 10τ³ − 15τ⁴ + 6τ⁵ is symmetric) and lands without overshoot; its
    duration is the main sequence's for its amplitude."""
    from gazeassist.events.synthetic import HeadFreeTruth

    rate = 2000.0
    gaze, truth = synthetic_head_free_gaze(6.0, rate, CAM, seed=3, noise_deg=0.0)
    assert isinstance(truth, HeadFreeTruth)
    rays = CAM.pixels_to_rays(np.column_stack([gaze.x_px, gaze.y_px]))
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    s, e = _runs(truth.labels == SAC)
    assert len(s) >= 5
    checked = 0
    for a, b in zip(s, e):
        if a == 0 or b + 1 >= len(rays):
            continue
        r0, r1 = rays[a - 1], rays[b + 1]  # the fixations either side
        total = np.degrees(np.arccos(np.clip(r0 @ r1, -1, 1)))
        prog = np.degrees(np.arccos(np.clip(rays[a:b + 1] @ r0, -1, 1)))
        assert np.all(np.diff(prog) >= -1e-9), "a saccade turns back"
        assert prog.max() <= total + 1e-6, "a saccade overshoots its target"
        mid = prog[len(prog) // 2] / total
        assert 0.4 < mid < 0.6, f"half way at {mid:.2f} of the amplitude at the saccade's middle"
        assert (b - a + 1) / rate == pytest.approx(float(main_sequence_duration_s(total)), abs=3 / rate)
        checked += 1
    assert checked >= 5
