"""Hand-made labeled-fixation trials for the gaze goal model tests (not the simulator).

A deliberately simple generator: tool fixations alternate with off-tool glances that
land on the wanted goal with probability ``p_goal`` and otherwise on another goal, a
joint or nothing; the labeler's soft output puts ``confidence`` on the looked-at keypoint
and the rest on a random other keypoint. ``long_goal_looks`` makes goal glances long and
other-goal glances short, with goal and other-goal glances equally frequent (gaze is then
goal-informative through duration only).
"""

from __future__ import annotations

import numpy as np

from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.types import Fixations
from gazeassist.intent.gaze_features import GazeGoalTrial

KEYPOINTS = ["joint_1", "joint_2", "end_effector", "fork_tip", "morsel_0", "morsel_1", "morsel_2"]


def goal_set(n: int = 3) -> GoalSet:
    return GoalSet([Goal(f"morsel_{i}", [0.1 * i, 0.3, 0.05], [0.0, 0.0, 0.0, 1.0], f"morsel_{i}") for i in range(n)])


def fixations_from(rows, keypoints=KEYPOINTS) -> Fixations:
    """rows: (start_s, end_s, {keypoint: p}) -> labeled Fixations with label = argmax (or none)."""
    start = np.array([r[0] for r in rows], dtype=float)
    end = np.array([r[1] for r in rows], dtype=float)
    extra = {}
    P = np.array([[r[2].get(k, 0.0) for k in keypoints] for r in rows], dtype=float).reshape(len(rows), len(keypoints))
    extra["label"] = np.array([keypoints[int(np.argmax(p))] if p.sum() > 0 else "none" for p in P], dtype=object)
    for j, k in enumerate(keypoints):
        extra["p_" + k] = P[:, j]
    return Fixations(start, end, np.zeros(len(rows)), np.zeros(len(rows)), extra)


def synthetic_trial(rng, *, goal: int, user: str, n_glances: int = 12, p_goal: float = 0.6,
                    confidence: float = 0.85, long_goal_looks: bool = False, goals: GoalSet | None = None) -> GazeGoalTrial:
    goals = goals or goal_set()
    names = goals.names
    t = 0.0
    rows = []

    def look(kp: str, d: float) -> None:
        nonlocal t
        p = {kp: confidence}
        other = KEYPOINTS[int(rng.integers(len(KEYPOINTS)))]
        p[other] = p.get(other, 0.0) + (1.0 - confidence)
        rows.append((t, t + d, p))
        t += d + 0.05

    for _ in range(n_glances):
        look("fork_tip" if rng.random() < 0.5 else "end_effector", float(rng.uniform(0.2, 1.0)))
        u = rng.random()
        others = [n for i, n in enumerate(names) if i != goal]
        if long_goal_looks:
            if u < 0.45:
                look(names[goal], float(rng.uniform(0.6, 1.0)))
            elif u < 0.9:
                look(others[int(rng.integers(len(others)))], float(rng.uniform(0.2, 0.4)))
            else:
                look("joint_2", float(rng.uniform(0.2, 0.6)))
        elif u < p_goal:
            look(names[goal], float(rng.uniform(0.2, 0.8)))
        elif u < p_goal + 0.2:
            look(others[int(rng.integers(len(others)))], float(rng.uniform(0.2, 0.8)))
        elif u < p_goal + 0.3:
            look("joint_1", float(rng.uniform(0.2, 0.6)))
        else:
            rows.append((t, t + 0.3, {}))  # a look at nothing: the labeler's none (all-zero row)
            t += 0.35
    return GazeGoalTrial(fixations_from(rows), goals, names[goal], duration_s=t + 0.5, trial_id=f"{user}_{goal}",
                         user_id=user)


def synthetic_trials(seed: int, n_users: int = 6, n_trials: int = 3, **kw) -> list[GazeGoalTrial]:
    rng = np.random.default_rng(seed)
    return [synthetic_trial(rng, goal=int(rng.integers(3)), user=f"s{seed}_u{u}", **kw)
            for u in range(n_users) for _ in range(n_trials)]


def streamed_beliefs(model, trial: GazeGoalTrial, times_s) -> np.ndarray:
    """(T, n_goals) beliefs of ``model.stream`` fed ``trial``'s fixations as they end, read at ``times_s``."""
    s = model.stream(trial.goals)
    fx = trial.fixations
    keys = [k for k in fx.extra if k.startswith("p_")]
    out, j = [], 0
    for ti in times_s:
        while j < len(fx) and fx.end_s[j] <= ti:
            s.push(fx.start_s[j], fx.end_s[j], fx.extra["label"][j], {k[2:]: fx.extra[k][j] for k in keys})
            j += 1
        out.append(s.belief(ti))
    return np.array(out)
