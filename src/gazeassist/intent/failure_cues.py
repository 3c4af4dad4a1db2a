"""Failure cues from gaze (seed Sec. 4.4.2): a stuck joint draws the eye; an occluded goal moves the head.

Two gaze cues and one gaze-independent baseline, each a per-time-step score (causal) and
events with onset times from that score (hysteresis: an event starts when the score
reaches ``threshold`` and ends when it falls below ``release``):

- :class:`KinematicCue`: fixations on a robot joint (rare in normal operation) are
  evidence of a kinematic problem. The score at ``t`` is the recent time spent looking at
  joints, ``sum_f d_f exp(-(t - e_f) / tau)`` over the joint fixations ``f`` that ended by
  ``t`` (durations ``d_f``, ends ``e_f``, seconds) — a fixation counts once it has closed,
  as a streaming labeler reports it. The event names the joint looked at most.
- :class:`OcclusionCue`: strong head motion while the goal is occluded (not visible in
  the world camera) is evidence of an occlusion problem: the person leans to see past the
  arm. The score integrates ``max(0, head speed - speed_ref) / speed_ref`` over time
  while the goal is hidden, leaking with ``tau``.
- :class:`RobotStateCue`: the robot-state-only baseline: low manipulability or a joint
  near its hard limit, ``max(1 - m / m_ref, 1 - d / d_ref)`` clipped to [0, 1].

Each cue has ``push(...)`` for streaming use and ``run(...)`` over arrays that calls the
same ``push``; :func:`score_events` turns a score series into events.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gazeassist.base.mico_kinematics import JOINT_LIMITS_RAD


@dataclass(frozen=True)
class FailureEvent:
    """An episode flagged by a cue: ``onset_s`` (first step at or above threshold), ``end_s``, ``peak`` score, ``detail`` (e.g. the joint)."""

    onset_s: float
    end_s: float
    peak: float
    detail: str = ""


def score_events(timestamp_s: np.ndarray, score: np.ndarray, *, threshold: float, release: float | None = None, details=None) -> list[FailureEvent]:
    """Events of a score series with hysteresis (``release`` default: half the threshold)."""
    t = np.asarray(timestamp_s, dtype=np.float64)
    s = np.asarray(score, dtype=np.float64)
    rel = threshold / 2 if release is None else release
    out: list[FailureEvent] = []
    on = None
    peak = 0.0
    for i in range(len(t)):
        if on is None and s[i] >= threshold:
            on, peak = i, s[i]
        elif on is not None:
            peak = max(peak, s[i])
            if s[i] < rel:
                out.append(FailureEvent(float(t[on]), float(t[i]), float(peak), "" if details is None else str(details[on])))
                on = None
    if on is not None:
        out.append(FailureEvent(float(t[on]), float(t[-1]), float(peak), "" if details is None else str(details[on])))
    return out


class KinematicCue:
    """Joint fixations -> kinematic-problem score (see the module docstring).

    Parameters
    ----------
    tau_s: memory of the score, s.
    joint_prefix: labels starting with it are joints.
    """

    def __init__(self, *, tau_s: float = 2.0, joint_prefix: str = "joint_") -> None:
        self.tau_s = float(tau_s)
        self.joint_prefix = joint_prefix
        self.reset()

    def reset(self) -> None:
        self._t = -np.inf
        self._score: dict[str, float] = {}

    def _decay_to(self, t_s: float) -> None:
        if np.isfinite(self._t) and t_s > self._t:
            f = np.exp(-(t_s - self._t) / self.tau_s)
            for k in self._score:
                self._score[k] *= f
        self._t = max(self._t, t_s)

    def push_fixation(self, start_s: float, end_s: float, label: str) -> None:
        """A fixation has closed (at ``end_s``)."""
        self._decay_to(float(end_s))
        if str(label).startswith(self.joint_prefix):
            self._score[str(label)] = self._score.get(str(label), 0.0) + max(float(end_s) - float(start_s), 0.0)

    def score(self, t_s: float) -> tuple[float, str]:
        """(score at ``t_s``, the joint contributing most or "") — no state change besides decay."""
        self._decay_to(float(t_s))
        if not self._score:
            return 0.0, ""
        joint = max(self._score, key=self._score.get)
        return float(sum(self._score.values())), joint

    def run(self, timestamp_s: np.ndarray, start_s: np.ndarray, end_s: np.ndarray, labels) -> tuple[np.ndarray, np.ndarray]:
        """Scores (T,) and leading joints (T,) at ``timestamp_s`` from fixations in time order."""
        self.reset()
        order = np.argsort(np.asarray(end_s, dtype=np.float64), kind="stable")
        ends = np.asarray(end_s, dtype=np.float64)[order]
        starts = np.asarray(start_s, dtype=np.float64)[order]
        labs = np.asarray(labels).astype(str)[order]
        out = np.zeros(len(timestamp_s))
        who = np.empty(len(timestamp_s), dtype=object)
        k = 0
        for i, t in enumerate(np.asarray(timestamp_s, dtype=np.float64)):
            while k < len(ends) and ends[k] <= t:
                self.push_fixation(starts[k], ends[k], labs[k])
                k += 1
            out[i], who[i] = self.score(t)
        return out, who


class OcclusionCue:
    """Head motion while the goal is hidden -> occlusion score (see the module docstring).

    Parameters
    ----------
    speed_ref_deg_s: head angular speed taken as normal (sway), deg/s.
    tau_s: leak of the integrated score, s.
    """

    def __init__(self, *, speed_ref_deg_s: float = 15.0, tau_s: float = 1.0) -> None:
        self.speed_ref_deg_s = float(speed_ref_deg_s)
        self.tau_s = float(tau_s)
        self.reset()

    def reset(self) -> None:
        self._t: float | None = None
        self._score = 0.0

    def push(self, t_s: float, head_speed_deg_s: float, goal_visible: bool) -> float:
        """Advance to ``t_s`` with the head's angular speed and whether the goal is in view; the score."""
        t_s = float(t_s)
        dt = 0.0 if self._t is None else max(t_s - self._t, 0.0)
        self._t = t_s
        self._score *= np.exp(-dt / self.tau_s)
        if not goal_visible and np.isfinite(head_speed_deg_s):
            self._score += dt * max(0.0, float(head_speed_deg_s) - self.speed_ref_deg_s) / self.speed_ref_deg_s
        return self._score

    def run(self, timestamp_s: np.ndarray, head_speed_deg_s: np.ndarray, goal_visible: np.ndarray) -> np.ndarray:
        self.reset()
        return np.array([self.push(t, w, v) for t, w, v in zip(timestamp_s, head_speed_deg_s, goal_visible)])


def head_speed_deg_s(timestamp_s: np.ndarray, rotations_xyzw: np.ndarray) -> np.ndarray:
    """(n,) angular speed of a rotation track, deg/s (backward differences; the first sample 0; NaN rows give NaN)."""
    from scipy.spatial.transform import Rotation

    t = np.asarray(timestamp_s, dtype=np.float64)
    q = np.asarray(rotations_xyzw, dtype=np.float64)
    out = np.zeros(len(t))
    if len(t) < 2:
        return out
    ok = np.all(np.isfinite(q), axis=1)
    qq = np.where(ok[:, None], q, [0.0, 0.0, 0.0, 1.0])
    R = Rotation.from_quat(qq)
    ang = (R[1:] * R[:-1].inv()).magnitude()
    dt = np.diff(t)
    with np.errstate(invalid="ignore", divide="ignore"):
        out[1:] = np.rad2deg(np.where(dt > 0, ang / dt, 0.0))
    out[1:][~(ok[1:] & ok[:-1])] = np.nan
    return out


class RobotStateCue:
    """The gaze-independent baseline: manipulability and distance to the joints' hard limits.

    Parameters
    ----------
    manipulability_ref: manipulability taken as comfortably non-singular.
    limit_ref_rad: distance to a hard joint limit taken as comfortable, rad.
    """

    def __init__(self, *, manipulability_ref: float = 0.01, limit_ref_rad: float = 0.2) -> None:
        self.manipulability_ref = float(manipulability_ref)
        self.limit_ref_rad = float(limit_ref_rad)

    def push(self, q_rad: np.ndarray, manipulability: float) -> float:
        """Score of one robot state (0 fine .. 1 at a singularity or limit)."""
        lo, hi = JOINT_LIMITS_RAD[:, 0], JOINT_LIMITS_RAD[:, 1]
        finite = np.isfinite(lo)
        q = np.asarray(q_rad, dtype=np.float64)
        qm = np.mod(q, 2 * np.pi)  # limits are given on Kinova angles in [0, 2 pi)
        d = np.min(np.minimum(qm[finite] - lo[finite], hi[finite] - qm[finite])) if finite.any() else np.inf
        s_lim = np.clip(1 - d / self.limit_ref_rad, 0, 1) if np.isfinite(d) else 0.0
        s_man = np.clip(1 - manipulability / self.manipulability_ref, 0, 1) if np.isfinite(manipulability) else 0.0
        return float(max(s_lim, s_man))

    def run(self, q_rad: np.ndarray, manipulability: np.ndarray) -> np.ndarray:
        return np.array([self.push(q, m) for q, m in zip(np.asarray(q_rad), np.asarray(manipulability, dtype=np.float64))])
