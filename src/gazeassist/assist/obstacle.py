"""Responsive obstacle avoidance (seed Sec. 5.4): an obstacle cost whose height beta follows concern.

- :class:`ObstacleCost`: ``C_obs(x) = 0`` for clearance ``d >= margin_m`` and
  ``beta (1 - d / margin_m)`` inside (the seed's hinge), or the potential-field variant
  (Khatib's FIRAS form) ``beta * margin_m / 2 * (1/d - 1/margin_m)^2`` inside, which
  grows without bound toward contact. ``d`` is the clearance between the *arm* (every
  sample point of every link, minus its capsule radius: :class:`~gazeassist.base.obstacles.ArmSamples`)
  and the robot's model of the obstacle (a box), not the fork tip's distance alone.
- :class:`MarginBeta`: ``beta_{t+1} = beta_t * gamma ** r_t`` clamped to
  ``[beta_min, beta_max]``, one update per concern reading ``r_t`` (streaming
  :meth:`MarginBeta.update`; batch :meth:`MarginBeta.run` is the same loop).
- the margin may widen with beta (``margin_exponent`` > 0, :meth:`ObstacleCost.margin_at`);
  the seed's fixed Δ is the default.
- :func:`obstacle_twist`: the cost's gradient as a fork-tip twist: the closest arm point
  is moved down the gradient at ``gain_m_s * Δ * |dC/dd|`` m/s (hinge: ``gain_m_s * beta``)
  by the smallest tip twist that does it, through the point's and the tip's Jacobians.
- :class:`ObstacleAwareAssistance`: a goal-assistance policy (anything with
  ``action(position_m, rotation_xyzw, user_twist, belief) -> (6,)``, e.g.
  :class:`~gazeassist.assist.shared_autonomy.HindsightAssistance`) plus the obstacle term.
  Why adding is right: ``C_obs`` is added to *every* goal's cost, so in the blend
  ``sum_g b(g) a_g`` it contributes ``-grad C_obs`` with weight ``sum_g b(g) = 1``; and in
  the belief update it cancels (the same term in every goal's Q), so beliefs are unchanged.
"""

from __future__ import annotations

import math

import numpy as np

from gazeassist.base.errors import GazeassistError
from gazeassist.base.obstacles import ArmSamples, BoxObstacle

#: Radians count like this many metres when a twist must move a point with the least motion (m/rad).
ANGULAR_WEIGHT_M = 0.25
#: The potential field is evaluated no closer than this (it is infinite in contact), m.
_MIN_CLEARANCE_M = 1e-3
FORMS = ("hinge", "potential")


class ObstacleCost:
    """Cost of the arm's clearance to one obstacle.

    Parameters
    ----------
    obstacle: the robot's model of the obstacle.
    margin_m: Δ, the clearance beyond which the cost is 0, m.
    form: ``hinge`` (the seed's linear cost) or ``potential`` (FIRAS potential field).
    """

    def __init__(self, obstacle: BoxObstacle, *, margin_m: float = 0.08, form: str = "hinge",
                 margin_exponent: float = 0.0, beta_ref: float = 1.0,
                 margin_range_m: tuple[float, float] | None = None) -> None:
        if not (math.isfinite(margin_m) and margin_m > 0):
            raise GazeassistError(f"margin_m must be positive, got {margin_m}", column="margin_m")
        if form not in FORMS:
            raise GazeassistError(f"form must be one of {', '.join(FORMS)}, got '{form}'", column="form")
        if not (margin_exponent >= 0 and beta_ref > 0):
            raise GazeassistError("margin_exponent must be >= 0 and beta_ref > 0", column="margin_exponent")
        self.obstacle = obstacle
        self.margin_m = float(margin_m)
        self.form = form
        self.margin_exponent = float(margin_exponent)
        self.beta_ref = float(beta_ref)
        lo, hi = margin_range_m if margin_range_m is not None else (0.0, math.inf)
        if not 0 <= lo <= self.margin_m <= hi:
            raise GazeassistError(f"margin_range_m must hold margin_m, got {margin_range_m}", column="margin_range_m")
        self.margin_range_m = (float(lo), float(hi))

    def margin_at(self, beta: float) -> float:
        """Δ(beta), m: ``margin_m * (beta / beta_ref) ** margin_exponent`` within ``margin_range_m``.

        With the default exponent 0 the margin is the seed's fixed Δ; a positive exponent
        lets concern widen the margin as well as raise the cost ("the robot keeps further
        away from what worries the user"), which matters when the danger reaches beyond
        the robot's ordinary margin (a precarious obstacle's hidden radius).
        """
        if self.margin_exponent == 0.0:
            return self.margin_m
        D = self.margin_m * (max(beta, 1e-12) / self.beta_ref) ** self.margin_exponent
        return min(max(D, self.margin_range_m[0]), self.margin_range_m[1])

    def clearances(self, arm: ArmSamples) -> tuple[np.ndarray, np.ndarray]:
        """(m,) clearance of each arm sample (m) and (m, 3) its gradient w.r.t. the point."""
        d, g = self.obstacle.signed_distance(arm.points_m)
        return d - np.asarray(arm.radii_m, dtype=np.float64), g

    def clearance(self, arm: ArmSamples) -> tuple[float, int]:
        """(the arm's clearance d, m; index of the closest sample)."""
        d, _ = self.clearances(arm)
        k = int(np.argmin(d))
        return float(d[k]), k

    def value_of_clearance(self, d_m: float, beta: float) -> float:
        """C_obs as a function of the clearance d (m) at height ``beta``."""
        D = self.margin_at(beta)
        if d_m >= D:
            return 0.0
        if self.form == "hinge":
            return beta * (1.0 - d_m / D)
        d = max(d_m, _MIN_CLEARANCE_M)
        return beta * D / 2.0 * (1.0 / d - 1.0 / D) ** 2

    def slope(self, d_m: float, beta: float) -> float:
        """dC_obs / dd at clearance ``d_m`` (<= 0: the cost falls as clearance grows)."""
        D = self.margin_at(beta)
        if d_m >= D:
            return 0.0
        if self.form == "hinge":
            return -beta / D
        if d_m < _MIN_CLEARANCE_M:
            d_m = _MIN_CLEARANCE_M
            return -beta * D * (1.0 / d_m - 1.0 / D) / d_m**2  # held at the floor's slope
        return -beta * D * (1.0 / d_m - 1.0 / D) / d_m**2

    def value(self, arm: ArmSamples, beta: float) -> float:
        """C_obs of the arm configuration at height ``beta``."""
        d, _ = self.clearance(arm)
        return self.value_of_clearance(d, beta)

    def gradient(self, arm: ArmSamples, beta: float) -> np.ndarray:
        """(m, 3) dC_obs / d(point) for each arm sample: non-zero at the closest sample only
        (the clearance is a minimum over samples)."""
        d, g = self.clearances(arm)
        out = np.zeros_like(g)
        k = int(np.argmin(d))
        out[k] = self.slope(float(d[k]), beta) * g[k]
        return out


def point_velocity_map(point_jacobian: np.ndarray, tip_jacobian: np.ndarray) -> np.ndarray:
    """(3, 6) map from a fork-tip twist to an arm point's velocity, ``J_p J_tip^+``."""
    return np.linalg.lstsq(tip_jacobian.T, point_jacobian.T, rcond=None)[0].T


def obstacle_twist(cost: ObstacleCost, arm: ArmSamples, beta: float, *, gain_m_s: float = 0.2,
                   damping: float = 0.02) -> np.ndarray:
    """(6,) fork-tip twist that moves the closest arm point down the cost's gradient.

    The desired point velocity is ``v = -gain_m_s * Δ(beta) * dC/dp`` (m/s; for the hinge
    ``gain_m_s * beta`` along the obstacle's outward normal). With Jacobians, the twist is
    the least-motion (angular rows weighted :data:`ANGULAR_WEIGHT_M`) damped solution of
    ``M xi = v`` with ``M = J_p J_tip^+`` the point's velocity per tip twist; without them
    (a tip-only arm) it is the translation ``v``.
    """
    grad = cost.gradient(arm, beta)
    k = int(np.argmax(np.einsum("ij,ij->i", grad, grad)))
    v = -gain_m_s * cost.margin_at(beta) * grad[k]
    out = np.zeros(6)
    if not v.any():
        return out
    if arm.point_jacobians is None or arm.tip_jacobian is None:
        out[:3] = v
        return out
    M = point_velocity_map(np.asarray(arm.point_jacobians[k]), np.asarray(arm.tip_jacobian))
    W = np.array([1.0, 1.0, 1.0, ANGULAR_WEIGHT_M, ANGULAR_WEIGHT_M, ANGULAR_WEIGHT_M])
    Mw = M / W  # in the weighted twist coordinates xi_w = W xi
    xi_w = Mw.T @ np.linalg.solve(Mw @ Mw.T + damping**2 * np.eye(3), v)
    return xi_w / W


class MarginBeta:
    """The height of the obstacle cost, driven by concern: ``beta <- clip(beta * gamma ** r)``.

    Parameters
    ----------
    beta0: start value (each :meth:`reset`).
    gamma: base of the update (> 1: concern raises beta); one update per concern reading.
    beta_min, beta_max: clamps.
    """

    def __init__(self, *, beta0: float = 0.5, gamma: float = 1.05, beta_min: float = 0.05, beta_max: float = 3.0) -> None:
        if not gamma > 0:
            raise GazeassistError(f"gamma must be positive, got {gamma}", column="gamma")
        if not 0 < beta_min <= beta0 <= beta_max:
            raise GazeassistError(f"need 0 < beta_min <= beta0 <= beta_max, got {beta_min}, {beta0}, {beta_max}",
                                  column="beta0")
        self.beta0, self.gamma = float(beta0), float(gamma)
        self.beta_min, self.beta_max = float(beta_min), float(beta_max)
        self._log_gamma = math.log(self.gamma)
        self.reset()

    def reset(self) -> None:
        self.beta = self.beta0

    def update(self, r: float) -> float:
        """One reading of the concern score; returns the new beta (NaN readings leave it unchanged)."""
        if math.isfinite(r):
            self.beta = min(max(self.beta * math.exp(self._log_gamma * r), self.beta_min), self.beta_max)
        return self.beta

    def run(self, r: np.ndarray) -> np.ndarray:
        """(T,) beta after each reading of ``r`` (T,), from ``beta0`` (resets first)."""
        self.reset()
        return np.array([self.update(float(x)) for x in np.asarray(r, dtype=np.float64).ravel()])


class ObstacleAwareAssistance:
    """Goal assistance plus the obstacle term (see the module docstring for why it adds).

    Parameters
    ----------
    goal_assistance: object with ``action(position_m, rotation_xyzw, user_twist, belief) -> (6,)``,
        or ``None`` for the obstacle term on top of the user's own twist only.
    cost: the obstacle cost.
    gain_m_s: speed of the push per unit beta (hinge), m/s.
    """

    def __init__(self, goal_assistance, cost: ObstacleCost, *, gain_m_s: float = 0.2) -> None:
        self.goal_assistance = goal_assistance
        self.cost = cost
        self.gain_m_s = float(gain_m_s)

    def action(self, position_m, rotation_xyzw, user_twist, belief, *, beta: float,
               arm: ArmSamples | None = None) -> np.ndarray:
        """(6,) assisted twist: the goal assistance's action plus the obstacle twist at ``beta``."""
        if self.goal_assistance is None:
            base = np.asarray(user_twist, dtype=np.float64).copy()
        else:
            base = np.asarray(self.goal_assistance.action(position_m, rotation_xyzw, user_twist, belief), dtype=np.float64)
        arm = arm if arm is not None else ArmSamples.tip_only(position_m)
        return base + obstacle_twist(self.cost, arm, beta, gain_m_s=self.gain_m_s)
