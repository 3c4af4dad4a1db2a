"""Failure cues on simulated trials with stuck episodes (``gazeassist bench failure-cues``).

Simulated users (drawn like ``gazeassist simulate --user U --seed S``) drive the ``stuck``
scenario to morsel_1, where the arm folds onto itself (the world flags ``stuck`` per
control step), and the ``default`` scenario (normal operation). Stuck episodes are runs of
the flag, merged across gaps shorter than ``merge_gap_s``.

Scores per control step (100 Hz), from fixations detected and labeled from the trial's
gaze (I-BMM + offset Viterbi) — or the simulator's planned fixations with ``truth`` —
and from the robot log:

- ``gaze``: :class:`~gazeassist.intent.failure_cues.KinematicCue` (joint fixations);
- ``gaze_shuffled``: the same with the fixation labels permuted within each trial: the
  informative signal (when the joints are looked at) removed, the label counts kept;
- ``robot_state``: :class:`~gazeassist.intent.failure_cues.RobotStateCue`, the baseline.

An event is a hit when its onset lies in an episode or up to ``late_s`` after it; delay =
onset - episode start. Precision = hits / events; recall = episodes hit / episodes; false
alarms per minute of normal operation (time outside episodes). Each cue's threshold is
chosen on the training users (best F1 over a grid) and reported on held-out users.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from gazeassist.intent.failure_cues import KinematicCue, RobotStateCue, score_events

CUES = ("gaze", "gaze_shuffled", "robot_state")


def episodes(timestamp_s: np.ndarray, flag: np.ndarray, *, merge_gap_s: float = 1.0) -> list[tuple[float, float]]:
    """Runs of a 0/1 flag as (start_s, end_s), merged across gaps shorter than ``merge_gap_s``."""
    t = np.asarray(timestamp_s, dtype=np.float64)
    f = np.asarray(flag).astype(bool)
    d = np.diff(np.r_[0, f.astype(int), 0])
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1
    out: list[list[float]] = []
    for a, b in zip(starts, ends):
        if out and t[a] - out[-1][1] < merge_gap_s:
            out[-1][1] = float(t[b])
        else:
            out.append([float(t[a]), float(t[b])])
    return [tuple(e) for e in out]


def match(events, eps: list[tuple[float, float]], *, late_s: float = 1.5) -> dict:
    """Hits, misses, false alarms and delays of events against episodes."""
    hit_ep = set()
    delays = []
    n_hit_events = 0
    for ev in events:
        for k, (a, b) in enumerate(eps):
            if a <= ev.onset_s <= b + late_s:
                n_hit_events += 1
                if k not in hit_ep:
                    hit_ep.add(k)
                    delays.append(ev.onset_s - a)
                break
    return {"n_events": len(events), "n_hit_events": n_hit_events, "n_episodes": len(eps), "n_episodes_hit": len(hit_ep),
            "false_alarms": len(events) - n_hit_events, "delays_s": delays}


@dataclass
class TrialScores:
    """One trial's score series and truth."""

    name: str
    timestamp_s: np.ndarray
    scores: dict
    episodes: list
    normal_time_s: float


def trial_scores(folder: str | Path, *, source: str = "detect", seed: int = 0, merge_gap_s: float = 1.0, tau_s: float = 2.0) -> TrialScores:
    """Score series of one simulated trial folder."""
    from gazeassist.analysis.trial_dir import labeled_fixations_of
    from gazeassist.io.canonical import read_robot

    folder = Path(folder)
    robot = read_robot(folder / "robot.csv")
    t = robot.timestamp_s
    s, e, lab, _ = labeled_fixations_of(folder, source=source)
    cue = KinematicCue(tau_s=tau_s)
    gaze, _ = cue.run(t, s, e, lab)
    rng = np.random.default_rng([seed, len(lab)])
    shuffled, _ = cue.run(t, s, e, rng.permutation(lab))
    manip = np.asarray(robot.extra.get("manipulability", np.full(len(t), np.nan)), dtype=np.float64)
    robot_state = RobotStateCue().run(robot.q_rad, np.nan_to_num(manip, nan=1.0))
    flag = np.asarray(robot.extra.get("stuck", np.zeros(len(t))), dtype=float)
    eps = episodes(t, flag, merge_gap_s=merge_gap_s)
    dur = float(t[-1] - t[0]) if len(t) else 0.0
    normal = dur - sum(b - a for a, b in eps)
    return TrialScores(folder.name, t, {"gaze": gaze, "gaze_shuffled": shuffled, "robot_state": robot_state}, eps, normal)


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float] | None:
    """95 % Wilson score interval of a proportion k / n (None for n = 0)."""
    if n == 0:
        return None
    p = k / n
    den = 1 + z**2 / n
    mid = (p + z**2 / (2 * n)) / den
    half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / den
    return (float(mid - half), float(mid + half))


def evaluate(trials: list[TrialScores], cue: str, threshold: float, *, late_s: float = 1.5) -> dict:
    """Precision, recall, delay, false alarms per minute of normal operation over trials at one threshold."""
    tot = {"n_events": 0, "n_hit_events": 0, "n_episodes": 0, "n_episodes_hit": 0, "false_alarms": 0, "delays_s": []}
    normal = 0.0
    for tr in trials:
        m = match(score_events(tr.timestamp_s, tr.scores[cue], threshold=threshold), tr.episodes, late_s=late_s)
        for k in tot:
            tot[k] = tot[k] + m[k]
        normal += tr.normal_time_s
    p = tot["n_hit_events"] / tot["n_events"] if tot["n_events"] else float("nan")
    r = tot["n_episodes_hit"] / tot["n_episodes"] if tot["n_episodes"] else float("nan")
    f1 = 2 * p * r / (p + r) if np.isfinite(p) and np.isfinite(r) and p + r > 0 else 0.0
    d = np.asarray(tot["delays_s"])
    return {
        "threshold": float(threshold), "precision": p, "recall": r, "f1": f1,
        "precision_ci95": wilson_interval(tot["n_hit_events"], tot["n_events"]),
        "recall_ci95": wilson_interval(tot["n_episodes_hit"], tot["n_episodes"]),
        "n_events": tot["n_events"], "n_episodes": tot["n_episodes"], "n_episodes_hit": tot["n_episodes_hit"],
        "delay_s_median": float(np.median(d)) if d.size else None,
        "false_alarms_per_min": tot["false_alarms"] / (normal / 60) if normal > 0 else float("nan"),
        "normal_time_min": normal / 60, "n_trials": len(trials),
    }


#: Threshold grids per cue (gaze: seconds of recent joint looking; robot state: 0..1).
GRIDS = {"gaze": np.round(np.arange(0.05, 1.01, 0.05), 3), "gaze_shuffled": np.round(np.arange(0.05, 1.01, 0.05), 3),
         "robot_state": np.round(np.arange(0.05, 1.0, 0.05), 3)}


def tune_and_test(train: list[TrialScores], test: list[TrialScores]) -> dict:
    """Per cue: the best-F1 threshold on ``train``, its figures on ``train`` (in-sample) and ``test`` (held out)."""
    out = {}
    for cue in CUES:
        best = max((evaluate(train, cue, th) for th in GRIDS[cue]), key=lambda r: (r["f1"], -r["false_alarms_per_min"]))
        out[cue] = {"in_sample": best, "held_out": evaluate(test, cue, best["threshold"])}
    return out


def simulate_trials(work: Path, users: list[int], *, seed: int, scenarios=("stuck", "default"), on_trial: Callable[[str], None] | None = None) -> list[Path]:
    """Simulate ``users`` (drawn as ``gazeassist simulate --user U --seed seed``) in each scenario; stuck ones go to morsel_1."""
    from gazeassist.sim.eyetracker import sample_tracker
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.sim.user import sample_user

    folders = []
    seqs = np.random.SeedSequence(int(seed)).spawn(max(users) + 1)
    for u in users:
        rng = np.random.default_rng(seqs[u])
        params = sample_user(rng, f"user_{u}")
        tracker = sample_tracker(rng)
        trial_seed = int(rng.integers(0, 2**31 - 1, size=1)[0])
        for sc in scenarios:
            folder = work / f"{sc}_user{u}"
            if not (folder / "trial.json").exists():
                run_trial(TrialConfig(user=params, tracker=tracker, seed=trial_seed, scenario=sc, goal="morsel_1" if sc == "stuck" else None,
                                      trial_id=f"{sc}_user{u}")).save(folder)
            folders.append(folder)
            if on_trial is not None:
                on_trial(folder.name)
    return folders
