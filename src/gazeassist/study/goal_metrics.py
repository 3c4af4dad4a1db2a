"""Per-trial metrics of the goal-assistance study: goal prediction vs task progress, and task outcome.

Goal prediction (for a belief table ``timestamp_s`` + ``p_<goal>``, one row per control
step, from the trial's start to the moment the user pressed "done"):

- *log loss* ``-ln p_t(g*_t)`` of the goal the user wanted at that step (``g*`` follows
  their changes of mind), probabilities floored at :data:`P_FLOOR`;
- *task progress*, two ways: the fraction of the trial's time (``(t - t0) / (t_done -
  t0)``) and the fraction of the start-to-goal distance covered (``1 - d_t / d_0`` to the
  final goal's position, clipped to [0, 1] and made non-decreasing by a running maximum,
  so it is an axis that only moves forward);
- a curve over progress: at each grid point ``q``, the value at the first control step
  whose progress reaches ``q`` (a step function: what the belief was when the task was
  that far); its *integral* over ``q`` in [0, 1] by the trapezoid rule (the H1/H2 number;
  lower is better; the uniform belief over 3 goals scores ln 3 = 1.10 everywhere);
- accuracy of the top goal at 10/25/50/75 % progress (1 if the arg-max is the wanted goal);
- the time at which the true (final) goal first leads for good: the start of the last run
  of steps in which it is the arg-max, through to "done"; the trial's duration if it does
  not lead at the end (pessimistic, so a trial never drops out of a paired test).

Task: completion time, success, joystick input time (steps with the stick deflected),
mode switches, fork-tip path length until "done", and assistance-user disagreement: over
steps with stick input, the mean of ``1 - cos`` between the user's commanded twist D(u)
and the twist the fork really made (both tolerance-weighted: 1 cm = π/48 rad), 0 for
perfect agreement, 1 for orthogonal, 2 for opposite.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

#: Probabilities are floored here before the log: a confident miss costs ln(1e4) = 9.2, not inf.
P_FLOOR = 1e-4
#: Progress grid of the curves, 0..1.
PROGRESS_GRID = np.linspace(0.0, 1.0, 41)
#: Progress levels of the top-goal accuracy.
ACCURACY_LEVELS = (0.10, 0.25, 0.50, 0.75)
#: Tolerance weights of the twist comparison: 1 cm and π/48 rad count the same (the goal tolerance).
TWIST_WEIGHTS = np.array([100.0] * 3 + [48.0 / np.pi] * 3)


def belief_matrix(belief: pd.DataFrame, goal_names: Sequence[str]) -> np.ndarray:
    """(T, n) probabilities in ``goal_names`` order from a belief table (``p_<goal>`` columns)."""
    return np.column_stack([belief[f"p_{g}"].to_numpy(dtype=float) for g in goal_names])


def wanted_goal(times_s: np.ndarray, goal: str, changes: Sequence[dict] = ()) -> np.ndarray:
    """(T,) the goal the user wanted at each time: ``goal``, then each change ``{"t_s", "goal"}`` from its time on."""
    out = np.full(len(times_s), goal, dtype=object)
    for ch in sorted(changes, key=lambda c: c["t_s"]):
        out[np.asarray(times_s) >= float(ch["t_s"])] = ch["goal"]
    return out


def log_loss(p: np.ndarray, truth_index: np.ndarray) -> np.ndarray:
    """(T,) ``-ln max(p[t, truth_index[t]], P_FLOOR)``."""
    pt = p[np.arange(len(p)), truth_index]
    return -np.log(np.maximum(pt, P_FLOOR))


def time_progress(times_s: np.ndarray, t0_s: float, t_end_s: float) -> np.ndarray:
    """(T,) fraction of the trial's time, clipped to [0, 1]."""
    span = max(float(t_end_s) - float(t0_s), 1e-9)
    return np.clip((np.asarray(times_s, dtype=float) - t0_s) / span, 0.0, 1.0)


def distance_progress(positions_m: np.ndarray, goal_m: np.ndarray) -> np.ndarray:
    """(T,) fraction of the start-to-goal distance covered, clipped to [0, 1], non-decreasing."""
    d = np.linalg.norm(np.asarray(positions_m, dtype=float) - np.asarray(goal_m, dtype=float), axis=1)
    d0 = max(float(d[0]), 1e-9)
    return np.maximum.accumulate(np.clip(1.0 - d / d0, 0.0, 1.0))


def on_progress(progress: np.ndarray, values: np.ndarray, grid: np.ndarray = PROGRESS_GRID) -> np.ndarray:
    """Values at the first step whose progress reaches each grid point (the last value beyond the end).

    ``progress`` must be non-decreasing (both progress measures are).
    """
    idx = np.searchsorted(progress, grid - 1e-12, side="left")
    idx = np.minimum(idx, len(values) - 1)
    return np.asarray(values)[idx]


def integral(curve: np.ndarray, grid: np.ndarray = PROGRESS_GRID) -> float:
    """Trapezoid integral of a curve over the progress grid."""
    c = np.asarray(curve, dtype=float)
    return float(np.sum(0.5 * (c[1:] + c[:-1]) * np.diff(grid)))


def leads_for_good_index(p: np.ndarray, truth_index: int) -> int | None:
    """First step of the final run in which ``truth_index`` is the arg-max; None if it is not at the end."""
    top = np.argmax(p, axis=1) == truth_index
    if not len(top) or not top[-1]:
        return None
    wrong = np.flatnonzero(~top)
    return int(wrong[-1] + 1) if len(wrong) else 0


def prediction_metrics(
    times_s: np.ndarray,
    p: np.ndarray,
    goal_names: Sequence[str],
    wanted: np.ndarray,
    positions_m: np.ndarray,
    final_goal_m: np.ndarray,
) -> tuple[dict, dict]:
    """Goal-prediction metrics of one belief over one trial.

    Parameters
    ----------
    times_s: (T,) control-step times from the start to "done", seconds.
    p: (T, n) belief over ``goal_names``.
    goal_names: goal order of the columns of ``p``.
    wanted: (T,) the goal wanted at each step (:func:`wanted_goal`).
    positions_m: (T, 3) fork-tip positions, metres.
    final_goal_m: (3,) position of the final goal, metres.

    Returns
    -------
    (scalars, curves): scalars for the trial table; curves on :data:`PROGRESS_GRID` for
    plots (``log_loss_time``, ``log_loss_distance``, ``p_true_time``, ``p_true_distance``).
    """
    names = list(goal_names)
    ti = np.array([names.index(g) for g in wanted], dtype=np.int64)
    ll = log_loss(p, ti)
    p_true = p[np.arange(len(p)), ti]
    top_ok = (np.argmax(p, axis=1) == ti).astype(float)
    prog_t = time_progress(times_s, times_s[0], times_s[-1])
    prog_d = distance_progress(positions_m, final_goal_m)
    curves = {
        "log_loss_time": on_progress(prog_t, ll),
        "log_loss_distance": on_progress(prog_d, ll),
        "p_true_time": on_progress(prog_t, p_true),
        "p_true_distance": on_progress(prog_d, p_true),
    }
    out = {
        "log_loss_integral_time": integral(curves["log_loss_time"]),
        "log_loss_integral_distance": integral(curves["log_loss_distance"]),
        "log_loss_mean": float(ll.mean()),
    }
    acc_t = on_progress(prog_t, top_ok, np.array(ACCURACY_LEVELS))
    acc_d = on_progress(prog_d, top_ok, np.array(ACCURACY_LEVELS))
    for q, a, b in zip(ACCURACY_LEVELS, acc_t, acc_d):
        out[f"top_accuracy_{int(round(q * 100))}_time"] = float(a)
        out[f"top_accuracy_{int(round(q * 100))}_distance"] = float(b)
    k = leads_for_good_index(p, int(ti[-1]))
    duration = float(times_s[-1] - times_s[0])
    lead = duration if k is None else float(times_s[k] - times_s[0])
    out["true_goal_leads_s"] = lead
    out["true_goal_leads_fraction"] = lead / duration if duration > 0 else float("nan")
    out["true_goal_leads_at_end"] = k is not None
    return out, curves


def executed_twists(times_s: np.ndarray, positions_m: np.ndarray, quats_xyzw: np.ndarray) -> np.ndarray:
    """(T-1, 6) twist the fork made between consecutive log rows (m/s, rad/s, base frame)."""
    from scipy.spatial.transform import Rotation

    dt = np.diff(np.asarray(times_s, dtype=float))[:, None]
    dt = np.where(dt > 0, dt, np.nan)
    v = np.diff(np.asarray(positions_m, dtype=float), axis=0) / dt
    R = Rotation.from_quat(np.asarray(quats_xyzw, dtype=float))
    w = (R[1:] * R[:-1].inv()).as_rotvec() / dt
    return np.hstack([v, w])


def disagreement(user_twists: np.ndarray, executed: np.ndarray) -> float:
    """Mean ``1 - cos`` between commanded and executed twists over steps with a command (NaN if none)."""
    u = np.asarray(user_twists, dtype=float) * TWIST_WEIGHTS
    e = np.asarray(executed, dtype=float) * TWIST_WEIGHTS
    nu, ne = np.linalg.norm(u, axis=1), np.linalg.norm(e, axis=1)
    ok = (nu > 1e-9) & np.isfinite(ne)
    if not ok.any():
        return float("nan")
    cos = np.where(ne[ok] > 1e-9, np.einsum("ij,ij->i", u[ok], e[ok]) / (nu[ok] * np.maximum(ne[ok], 1e-12)), 0.0)
    return float(np.mean(1.0 - cos))


def task_metrics(joystick, robot, user_twists: np.ndarray, n_steps: int) -> dict:
    """Input time, path length and disagreement over the first ``n_steps`` control steps.

    ``user_twists`` (n_steps, 6) is D(u) per step; ``robot``/``joystick`` are the trial's
    logs (the executed twist of step k is from row k to row k+1).
    """
    dt = np.diff(joystick.timestamp_s[: n_steps + 1])
    moving = ((joystick.axis_0 != 0) | (joystick.axis_1 != 0))[:n_steps]
    pos = robot.ee_pos_m[: n_steps + 1]
    ex = executed_twists(robot.timestamp_s[: n_steps + 1], pos, robot.ee_quat_xyzw[: n_steps + 1])
    return {
        "input_time_s": float(np.sum(dt[moving[: len(dt)]])),
        "path_length_m": float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))),
        "disagreement": disagreement(user_twists[: len(ex)], ex),
    }
