r"""Per-goal cost-to-go in closed form for straight-line motion, vectorised over goals x poses.

The user is modelled as a noisy-rational agent moving the tool in a straight line to a
target pose. Its cost accrues per unit of distance still to go, separately for translation
(distance :math:`d = \lVert p - p_g \rVert`, m) and rotation (angle
:math:`\theta = \angle(R_g R^{-1})`, rad). Both cost models here are one family,
a rate that grows linearly inside a switch radius :math:`\delta` and is constant outside:

.. math::

    c(d) = w\,(a \min(d, \delta) + k), \qquad
    V(d) = \int_0^d c = w\left(\tfrac{a}{2}\min(d,\delta)^2 + k d + a\delta\,(d - \min(d,\delta))\right)

i.e. :math:`V = w(\tfrac a2 d^2 + k d)` for :math:`d \le \delta` and
:math:`w((a\delta + k) d - \tfrac a2 \delta^2)` outside (value and slope continuous at
:math:`\delta`).

* **Huber** (Javdani et al., ada_assistance_policy ``HuberAssistancePolicy``): linear
  multiplier :math:`L`, switch :math:`\delta`, constant :math:`k`, so :math:`a = L/\delta`;
  translation :math:`L = 2.25, \delta = 0.07` m, :math:`k = 0.2`, :math:`w = 1`; rotation
  :math:`L = 0.20, \delta = \pi/32, k = 0.01, w = 0.07` (DESIGN.md reference numbers).
* **seed** (thesis Eq. 5.2): cost constant :math:`\alpha` outside radius :math:`\delta`,
  linear to 0 inside: :math:`a = \alpha/\delta, k = 0`. Defaults (ours, documented here):
  the far-field rates equal Huber's (translation :math:`\alpha = 2.45` per m,
  :math:`\delta = 0.07` m; rotation :math:`\alpha = 0.21`, weight 0.07,
  :math:`\delta = \pi/32`), so the two models differ only near the goal, where the seed's
  cost vanishes instead of keeping a constant slope.

Values and Q-values (as ada_assistance_policy computes them): :math:`V_\kappa(x)` is the
sum of the translation and rotation values of target pose :math:`\kappa`; the one-step
cost of acting for the apply time :math:`T` (0.1 s) is the cost rate at the current
state, :math:`C_\kappa(x, u) = T\,(c_t(d) + c_r(\theta))` (it does not depend on *u*);
:math:`Q_\kappa(x, u) = C_\kappa(x, u) + V_\kappa(x')` with :math:`x' = x + D(u)\,T`
(position plus :math:`vT`, orientation turned by :math:`\exp(\omega T)` in the base frame).

A goal with several target poses takes the soft-min over them (MaxEnt):
:math:`V_g = -\tau \log \sum_\kappa \exp(-V_\kappa/\tau)`, the same for :math:`Q_g`;
:math:`\tau \to 0` is the original's hard min. Its gradient is the soft-min-weighted mean
of the poses' gradients.

Gradients are w.r.t. the tool pose: the 3 position coordinates (m) and a rotation vector
:math:`\phi` applied in the base frame, :math:`R \to \exp([\phi]_\times) R` (rad), the
same parametrisation as a twist's angular part. With :math:`n` the unit axis of the
shortest rotation from the current to the target orientation,
:math:`\partial\theta/\partial\phi = -n`, so

.. math::  \nabla_p V = c_t(d)\,\frac{p - p_g}{d}, \qquad \nabla_\phi V = -c_r(\theta)\, n .

Quaternions are scipy's (x, y, z, w). The handful of quaternion products below are
written out on arrays because building a ``scipy.spatial.transform.Rotation`` costs
about 10 µs, a tenth of the whole control step's budget; tests check them against scipy.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gazeassist.base.goals import GoalSet

#: Action apply time of ada_assistance_policy, s: the user's twist is assumed held this long.
ACTION_APPLY_TIME_S = 0.1


@dataclass(frozen=True)
class DistanceCost:
    """Cost along one distance: rate :math:`c(d) = w(a\\min(d,\\delta) + k)`, value its integral.

    Attributes
    ----------
    inside_slope: :math:`a`, growth of the rate per unit distance inside the switch radius.
    constant: :math:`k`, the rate at zero distance.
    switch: :math:`\\delta`, the switch radius (m for translation, rad for rotation).
    weight: :math:`w`, scales rate and value.
    """

    inside_slope: float
    constant: float
    switch: float
    weight: float = 1.0

    @classmethod
    def huber(cls, linear: float, switch: float, constant: float, weight: float = 1.0) -> "DistanceCost":
        """Javdani's Huber cost: linear multiplier ``linear`` reached at ``switch``, plus ``constant``."""
        return cls(linear / switch, constant, switch, weight)

    @classmethod
    def seed(cls, alpha: float, radius: float, weight: float = 1.0) -> "DistanceCost":
        """The seed's Eq. 5.2: rate ``alpha`` outside ``radius``, falling linearly to 0 at the goal."""
        return cls(alpha / radius, 0.0, radius, weight)

    @property
    def far_rate(self) -> float:
        """The rate outside the switch radius, :math:`w(a\\delta + k)`."""
        return self.weight * (self.inside_slope * self.switch + self.constant)

    def rate(self, d: np.ndarray) -> np.ndarray:
        """:math:`c(d) = dV/dd`."""
        return self.weight * (self.inside_slope * np.minimum(d, self.switch) + self.constant)

    def value(self, d: np.ndarray) -> np.ndarray:
        """:math:`V(d) = \\int_0^d c`."""
        dc = np.minimum(d, self.switch)
        a = self.inside_slope
        return self.weight * (0.5 * a * dc * dc + self.constant * d + a * self.switch * (d - dc))


@dataclass(frozen=True)
class PoseCost:
    """A cost model on poses: translation and rotation :class:`DistanceCost` added."""

    name: str
    translation: DistanceCost
    rotation: DistanceCost

    def _rows(self) -> tuple[np.ndarray, ...]:
        # (2, 1) columns: row 0 translation, row 1 rotation, so one set of array
        # operations serves both distances.
        t, r = self.translation, self.rotation
        col = lambda a, b: np.array([[a], [b]], dtype=np.float64)  # noqa: E731
        return (col(t.inside_slope, r.inside_slope), col(t.constant, r.constant), col(t.switch, r.switch),
                col(t.weight, r.weight))


#: Javdani's Huber cost (ada_assistance_policy constants, DESIGN.md).
HUBER = PoseCost(
    "huber",
    DistanceCost.huber(2.25, 0.07, 0.2),
    DistanceCost.huber(0.20, np.pi / 32, 0.01, weight=0.07),
)
#: The seed's Eq. 5.2 with far-field rates equal to Huber's (module docstring).
SEED = PoseCost(
    "seed",
    DistanceCost.seed(2.45, 0.07),
    DistanceCost.seed(0.21, np.pi / 32, weight=0.07),
)
COST_MODELS = {"huber": HUBER, "seed": SEED}


def make_pose_cost(cost: str | PoseCost) -> PoseCost:
    """A :class:`PoseCost` by name (``"huber"``, ``"seed"``) or as given."""
    if isinstance(cost, PoseCost):
        return cost
    try:
        return COST_MODELS[cost]
    except (KeyError, TypeError):
        raise ValueError(f"unknown cost model {cost!r} (have {sorted(COST_MODELS)})") from None


# ---------------------------------------------------------------------- quaternion helpers
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` of (..., 4) quaternions (x, y, z, w) (rotation a after b)."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    v = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([v, w], axis=-1)


def rotvec_to_quat(phi: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors (rad) -> (..., 4) unit quaternions (x, y, z, w)."""
    angle = np.sqrt(np.sum(phi * phi, axis=-1, keepdims=True))
    # sin(angle/2)/angle -> 1/2 as angle -> 0 (series below 1e-8 rad)
    half = 0.5 * angle
    s = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5 - angle * angle / 48.0)
    return np.concatenate([s * phi, np.cos(half)], axis=-1)


def apply_twist(position_m: np.ndarray, rotation_xyzw: np.ndarray, twist: np.ndarray, dt_s: float):
    """Pose after holding a base-frame twist for ``dt_s``: :math:`x' = x + D(u)\\,T`.

    Position :math:`p + v\\,T`; orientation :math:`\\exp(\\omega T) \\cdot q` (turned in the
    base frame about the fork tip, as :meth:`EatingWorld.step` does).

    Returns
    -------
    (position_m (3,), rotation_xyzw (4,))
    """
    p = position_m + twist[:3] * dt_s
    w = twist[3:]
    if not w.any():
        return p, rotation_xyzw
    return p, quat_multiply(rotvec_to_quat(w * dt_s), rotation_xyzw)


def pose_distances(position_m, rotation_xyzw, target_positions_m, target_rotations_xyzw):
    """Distances from one pose to P target poses, and their directions.

    Parameters
    ----------
    position_m: (3,) tool position, m. rotation_xyzw: (4,) tool orientation.
    target_positions_m: (P, 3). target_rotations_xyzw: (P, 4) unit quaternions.

    Returns
    -------
    dist (2, P): row 0 translation distance m, row 1 rotation angle rad in [0, pi];
    diff_m (P, 3): ``p - p_g``; axis (P, 3): unit axis n of the shortest rotation from the
    tool's to the target's orientation (base frame), 0 where the angle is 0.
    """
    diff = position_m - target_positions_m
    # e = q_g * q^-1 (q unit: inverse = conjugate): rotation from current to target
    conj = rotation_xyzw * np.array([-1.0, -1.0, -1.0, 1.0])
    e = quat_multiply(target_rotations_xyzw, conj)
    ev, ew = e[:, :3], e[:, 3]
    s = np.sqrt(np.sum(ev * ev, axis=1))
    dist = np.empty((2, len(diff)))
    dist[0] = np.sqrt(np.sum(diff * diff, axis=1))
    # 2 atan2(|v|, |w|): the shortest angle, accurate near 0 and pi (unlike 2 acos w)
    dist[1] = 2.0 * np.arctan2(s, np.abs(ew))
    sign = np.where(ew < 0, -1.0, 1.0)
    axis = ev * (sign / np.where(s > 0, s, 1.0))[:, None]
    return dist, diff, axis


def pose_values(cost_rows, dist: np.ndarray) -> np.ndarray:
    """(P,) value :math:`V_\\kappa = V_t(d) + V_r(\\theta)` from :func:`pose_distances`' ``dist``."""
    a, k, delta, w = cost_rows
    dc = np.minimum(dist, delta)
    v = w * (0.5 * a * dc * dc + k * dist + a * delta * (dist - dc))
    return v[0] + v[1]


def pose_rates(cost_rows, dist: np.ndarray) -> np.ndarray:
    """(2, P) cost rates :math:`c_t(d), c_r(\\theta)` (dV/dd, dV/dθ)."""
    a, k, delta, w = cost_rows
    return w * (a * np.minimum(dist, delta) + k)


def pose_gradients(rates: np.ndarray, dist: np.ndarray, diff: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(P, 6) gradient of each pose's value: ``[c_t (p - p_g)/d, -c_r n]`` (module docstring).

    At d = 0 the translation part is 0 (the value's cone has no gradient there); the same
    for the rotation part at angle 0 (``axis`` is 0).
    """
    d = dist[0]
    g = np.empty((len(d), 6))
    g[:, :3] = diff * (rates[0] / np.where(d > 0, d, 1.0))[:, None]
    g[:, 3:] = axis * -rates[1][:, None]
    return g


# ---------------------------------------------------------------------- per-goal reduction
class _SoftMin:
    """Soft-min of per-pose quantities within each goal (contiguous pose blocks).

    :math:`m_g = -\\tau \\log \\sum_{\\kappa \\in g} e^{-x_\\kappa/\\tau}`, computed around the
    block minimum for stability; ``tau = 0`` is the hard min. One pose per goal is the
    identity (no work).
    """

    def __init__(self, counts: np.ndarray, temperature: float) -> None:
        if temperature < 0:
            raise ValueError(f"pose temperature must be >= 0, got {temperature}")
        self.tau = float(temperature)
        self.counts = counts
        self.starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
        self.identity = bool(np.all(counts == 1))
        # equal blocks reshape to (n, k): one axis reduction instead of reduceat
        self.k = int(counts[0]) if np.all(counts == counts[0]) else None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.identity:
            return x
        if self.k is not None:
            xs = x.reshape(-1, self.k)
            m = xs.min(axis=1)
            if self.tau == 0:
                return m
            return m - self.tau * np.log(np.exp((m[:, None] - xs) / self.tau).sum(axis=1))
        m = np.minimum.reduceat(x, self.starts)
        if self.tau == 0:
            return m
        rep = np.repeat(m, self.counts)
        return m - self.tau * np.log(np.add.reduceat(np.exp((rep - x) / self.tau), self.starts))

    def weights(self, x: np.ndarray, reduced: np.ndarray) -> np.ndarray:
        """(P,) d softmin / d x_κ: :math:`e^{-(x_\\kappa - m_g)/\\tau}` (sums to 1 per goal)."""
        if self.identity:
            return np.ones_like(x)
        rep = np.repeat(reduced, self.counts)
        if self.tau == 0:
            w = (x == rep).astype(float)
            return w / np.repeat(np.add.reduceat(w, self.starts), self.counts)
        return np.exp((rep - x) / self.tau)

    def sum(self, x: np.ndarray) -> np.ndarray:
        """Per-goal sum of (P, ...) rows."""
        if self.identity:
            return x
        if self.k is not None:
            return x.reshape(-1, self.k, *x.shape[1:]).sum(axis=1)
        return np.add.reduceat(x, self.starts, axis=0)

    def argmin(self, x: np.ndarray) -> np.ndarray:
        """(n,) index (into the P poses) of each goal's smallest entry."""
        if self.identity:
            return np.arange(len(x))
        if self.k is not None:
            return x.reshape(-1, self.k).argmin(axis=1) + self.starts
        return np.array([s + int(np.argmin(x[s:s + c])) for s, c in zip(self.starts, self.counts)])


@dataclass(frozen=True)
class StepCosts:
    """Everything one control step needs from the costs (per goal, n goals; per pose, P poses).

    Attributes
    ----------
    value: (n,) :math:`V_g(x)`.
    q_user: (n,) :math:`Q_g(x, u)`.
    q_zero: (n,) :math:`Q_g(x, 0) = C_g(x) + V_g(x)` (pose-wise, then soft-min).
    next_position_m, next_rotation_xyzw: :math:`x' = x + D(u) T`.
    """

    value: np.ndarray
    q_user: np.ndarray
    q_zero: np.ndarray
    next_position_m: np.ndarray
    next_rotation_xyzw: np.ndarray


class GoalCosts:
    """A goal set's cost-to-go, vectorised over goals x target poses.

    Parameters
    ----------
    goals: the goal set (each goal one or more target poses).
    cost: ``"huber"``, ``"seed"`` or a :class:`PoseCost`.
    apply_time_s: :math:`T`, how long the user's twist is assumed held (0.1 s, the original's).
    pose_temperature: :math:`\\tau` of the soft-min over a goal's poses (same units as the
        values); 0 = hard min.
    """

    def __init__(self, goals: GoalSet, cost: str | PoseCost = "huber", *, apply_time_s: float = ACTION_APPLY_TIME_S,
                 pose_temperature: float = 1.0) -> None:
        if not apply_time_s > 0:
            raise ValueError(f"apply_time_s must be positive, got {apply_time_s}")
        self.goals = goals
        self.cost = make_pose_cost(cost)
        self.apply_time_s = float(apply_time_s)
        self._rows = self.cost._rows()
        pos, rot, idx = goals.stacked()
        self.target_positions_m = pos
        self.target_rotations_xyzw = rot
        self.goal_index = idx
        self._softmin = _SoftMin(np.array([g.n_poses for g in goals]), pose_temperature)

    @property
    def n_goals(self) -> int:
        return len(self.goals)

    def _distances(self, position_m, rotation_xyzw):
        return pose_distances(np.asarray(position_m, dtype=np.float64), np.asarray(rotation_xyzw, dtype=np.float64),
                              self.target_positions_m, self.target_rotations_xyzw)

    # -------------------------------------------------------------- per pose
    def pose_values(self, position_m, rotation_xyzw) -> np.ndarray:
        """(P,) value of every target pose at the tool pose."""
        return pose_values(self._rows, self._distances(position_m, rotation_xyzw)[0])

    def pose_value_gradients(self, position_m, rotation_xyzw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(values (P,), gradients (P, 6), distances (2, P)) of every target pose."""
        dist, diff, axis = self._distances(position_m, rotation_xyzw)
        return pose_values(self._rows, dist), pose_gradients(pose_rates(self._rows, dist), dist, diff, axis), dist

    # -------------------------------------------------------------- per goal
    def values(self, position_m, rotation_xyzw) -> np.ndarray:
        """(n,) :math:`V_g(x)`, soft-min over each goal's poses."""
        return self._softmin(self.pose_values(position_m, rotation_xyzw))

    def value_gradients(self, position_m, rotation_xyzw) -> tuple[np.ndarray, np.ndarray]:
        """(V_g (n,), ∇V_g (n, 6)): soft-min values and their gradients (position m, rotation vector rad)."""
        v, g, _ = self.pose_value_gradients(position_m, rotation_xyzw)
        vg = self._softmin(v)
        w = self._softmin.weights(v, vg)
        return vg, self._softmin.sum(g * w[:, None])

    def best_pose_gradients(self, position_m, rotation_xyzw) -> tuple[np.ndarray, np.ndarray]:
        """Gradient (n, 6) and distances (2, n) of each goal's lowest-value pose (for policies)."""
        v, g, dist = self.pose_value_gradients(position_m, rotation_xyzw)
        best = self._softmin.argmin(v)
        return g[best], dist[:, best]

    def step(self, position_m, rotation_xyzw, user_twist) -> StepCosts:
        """:math:`V_g(x)`, :math:`Q_g(x,u)`, :math:`Q_g(x,0)` for one control step (module docstring).

        Parameters
        ----------
        position_m: (3,) tool position, m. rotation_xyzw: (4,) tool orientation.
        user_twist: (6,) D(u), base frame, m/s and rad/s.
        """
        p = np.asarray(position_m, dtype=np.float64)
        q = np.asarray(rotation_xyzw, dtype=np.float64)
        u = np.asarray(user_twist, dtype=np.float64)
        p1, q1 = apply_twist(p, q, u, self.apply_time_s)
        dist0 = self._distances(p, q)[0]
        v0 = pose_values(self._rows, dist0)
        # C(x, u) = T c(x): the rate at the current state, whatever u (ada_assistance_policy)
        c = self.apply_time_s * pose_rates(self._rows, dist0).sum(axis=0)
        v1 = pose_values(self._rows, self._distances(p1, q1)[0])
        sm = self._softmin
        return StepCosts(sm(v0), sm(c + v1), sm(c + v0), p1, q1)
