"""Simulated and recorded trials as GazeGoalTrials; the goal-blind permutation."""

import dataclasses

import numpy as np
import pytest

from gazeassist.io import write_fixations
from gazeassist.sim.trial import TrialConfig, run_trial
from gazeassist.study.gaze_training import (
    LABELED_FIXATIONS_FILE,
    gaze_goal_trial,
    load_gaze_goal_trial,
    permute_goals,
    simulate_gaze_goal_trials,
)
from gazeassist.study.pipeline import analyse_trial


@pytest.fixture(scope="module")
def simulated():
    return simulate_gaze_goal_trials(2, 1, seed=31)


def test_simulated_trials_carry_labels_goals_and_seeded_user_ids(simulated):
    assert [t.user_id for t in simulated] == ["s31_user_0", "s31_user_1"]
    for t in simulated:
        assert len(t.fixations) > 5 and "label" in t.fixations.extra
        assert any(k.startswith("p_morsel_") for k in t.fixations.extra)
        assert t.goal in t.goals.names and t.end_s > t.fixations.end_s[-1] - 1e-9


def test_users_of_different_seeds_are_different_people(simulated):
    other = simulate_gaze_goal_trials(2, 1, seed=32)
    assert not {t.user_id for t in other} & {t.user_id for t in simulated}
    assert [len(t.fixations) for t in other] != [len(t.fixations) for t in simulated]


def test_permuting_goals_keeps_gaze_and_maps_goal_changes(simulated):
    tr = dataclasses.replace(simulated[0], goal_changes=[])
    tr.goal_changes = [(1.0, tr.goals.names[(tr.goals.names.index(tr.goal) + 1) % 3])]
    perms = permute_goals([tr] * 30, seed=0)
    assert all(p.fixations is tr.fixations for p in perms)
    assert len({p.goal for p in perms}) == 3  # the permuted goal is any goal
    assert all(p.goal_changes[0][1] != p.goal for p in perms)  # a change stays a change


def test_trial_folder_with_and_without_labeled_fixations(tmp_path):
    res = run_trial(TrialConfig(seed=3))
    an = analyse_trial(res)
    direct = gaze_goal_trial(res, an.fixations)
    folder = res.save(tmp_path / "t")
    detected, how = load_gaze_goal_trial(folder)
    assert how == "detected"
    write_fixations(an.fixations, folder / LABELED_FIXATIONS_FILE)
    from_file, how = load_gaze_goal_trial(folder)
    assert how == "file"
    for t in (detected, from_file):
        assert t.goal == direct.goal and t.goals == direct.goals
        np.testing.assert_allclose(t.fixations.end_s, direct.fixations.end_s, atol=1e-9)
        assert list(t.fixations.extra["label"]) == list(direct.fixations.extra["label"])


def test_uninformative_gaze_keeps_users_and_goals_and_changes_only_gaze(simulated):
    flat = simulate_gaze_goal_trials(2, 1, seed=31, goal_informativeness=0.0)
    assert [t.user_id for t in flat] == [t.user_id for t in simulated]
    assert [t.goal for t in flat] == [t.goal for t in simulated]
    assert any(list(a.fixations.extra["label"]) != list(b.fixations.extra["label"]) for a, b in zip(flat, simulated))
