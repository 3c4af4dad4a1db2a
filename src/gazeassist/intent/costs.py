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

import math
from dataclasses import dataclass
from typing import NamedTuple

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

    def _rows(self) -> "_Coefs":
        """Coefficients as (2, 1, 1) columns against (2, K, P) distances (row 0 translation,
        row 1 rotation), so one set of array operations serves both distances."""
        t, r = self.translation, self.rotation
        col = lambda a, b: np.array([[[a]], [[b]]], dtype=np.float64)  # noqa: E731
        w, a, k, d = col(t.weight, r.weight), col(t.inside_slope, r.inside_slope), col(t.constant, r.constant), \
            col(t.switch, r.switch)
        return _Coefs(d, w * (a * d + k), w * a * d, 0.5 * w * a, w * a, w * k)


class _Coefs(NamedTuple):
    """Precomputed :class:`PoseCost` terms: with dc = min(d, δ),
    V = F d − Wd dc + Wh dc² and c = Wa dc + K (both forms of the module docstring)."""

    delta: np.ndarray
    F: np.ndarray
    Wd: np.ndarray
    Wh: np.ndarray
    Wa: np.ndarray
    K: np.ndarray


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


def _left_matrix(q: np.ndarray) -> np.ndarray:
    """(4, 4) L with ``q * r = L @ r`` for quaternions (x, y, z, w)."""
    x, y, z, w = q
    return np.array([[w, -z, y, x], [z, w, -x, y], [-y, x, w, z], [-x, -y, -z, w]])


def twist_step(p, q, u, dt_s: float):
    """:func:`apply_twist` on plain float sequences: returns (p' tuple of 3, q' tuple of 4)."""
    px, py, pz = p
    vx, vy, vz, wx, wy, wz = u
    p1 = (px + vx * dt_s, py + vy * dt_s, pz + vz * dt_s)
    wx, wy, wz = wx * dt_s, wy * dt_s, wz * dt_s
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle == 0.0:
        return p1, tuple(q)
    s = math.sin(0.5 * angle) / angle
    ax, ay, az, aw = s * wx, s * wy, s * wz, math.cos(0.5 * angle)
    bx, by, bz, bw = q
    return p1, (aw * bx + bw * ax + ay * bz - az * by,
                aw * by + bw * ay + az * bx - ax * bz,
                aw * bz + bw * az + ax * by - ay * bx,
                aw * bw - ax * bx - ay * by - az * bz)


def apply_twist(position_m: np.ndarray, rotation_xyzw: np.ndarray, twist: np.ndarray, dt_s: float):
    """Pose after holding a base-frame twist for ``dt_s``: :math:`x' = x + D(u)\\,T`.

    Position :math:`p + v\\,T`; orientation :math:`\\exp(\\omega T) \\cdot q` (turned in the
    base frame about the fork tip, as :meth:`EatingWorld.step` does). One pose, in plain
    floats: a dozen numpy calls on 4-vectors would cost more than the arithmetic.

    Returns
    -------
    (position_m (3,), rotation_xyzw (4,))
    """
    p1, q1 = twist_step(np.asarray(position_m, dtype=np.float64).tolist(),
                         np.asarray(rotation_xyzw, dtype=np.float64).tolist(),
                         np.asarray(twist, dtype=np.float64).tolist(), float(dt_s))
    return np.array(p1), np.array(q1)


_CONJ = np.array([-1.0, -1.0, -1.0, 1.0])


class PoseTable:
    """P target poses, laid out for distances from K tool poses at once.

    Two forms, one for values and one for gradients:

    * :meth:`distances` (values only): :math:`d^2 = |p|^2 - 2 p \\cdot p_g + |p_g|^2` and
      :math:`\\theta = 2 \\arccos |q \\cdot q_g|` (the w part of :math:`q_g q^{-1}` is the
      4-D dot product), two matrix products for all targets and states;
    * :meth:`directions` (one pose, with gradient directions): :math:`p - p_g` and the
      error quaternion :math:`e = q_g q^{-1} = L_g\\,\\bar q` (:math:`L_g` the
      left-multiplication matrix of :math:`q_g`, all targets stacked into one (4, 4P)
      matrix), the angle as :math:`2\\,\\mathrm{atan2}(|e_v|, |e_w|)`.

    Both agree to ~1e-8 rad in angle near 0 (arccos's resolution) and ~1e-15 m in distance.
    """

    def __init__(self, positions_m: np.ndarray, rotations_xyzw: np.ndarray) -> None:
        g = np.asarray(positions_m, dtype=np.float64)
        q = np.asarray(rotations_xyzw, dtype=np.float64)
        self.n = len(g)
        self.positions_t = np.ascontiguousarray(g.T)  # (3, P)
        self._m2g_t = -2.0 * self.positions_t  # (3, P)
        self._g2 = np.einsum("pi,pi->p", g, g)  # (P,)
        self._q_t = np.ascontiguousarray(q.T)  # (4, P)
        L = np.stack([_left_matrix(r) for r in q])  # (P, 4, 4)
        # conj(q) folded in: e = (L_g diag(-1, -1, -1, 1)) q
        self._L_t = np.ascontiguousarray((L * _CONJ).transpose(1, 0, 2).reshape(4 * self.n, 4).T)  # (4, 4P)
        # rows [p, |p|^2, q, 1] @ M = [d^2 (P), q . q_g (P)]: both distances, one product
        M = np.zeros((9, 2 * self.n))
        M[:3, :self.n] = self._m2g_t
        M[3, :self.n] = 1.0
        M[4:8, self.n:] = self._q_t
        M[8, :self.n] = self._g2
        self._M = M

    def distances_rows(self, rows: np.ndarray) -> np.ndarray:
        """(2, K, P) distances from K tool poses given as rows ``[px, py, pz, |p|^2, qx, qy, qz, qw, 1]`` (K, 9).

        The same numbers as :meth:`distances`, in one matrix product (the control step's form).
        """
        r = (rows @ self._M).reshape(len(rows), 2, self.n).transpose(1, 0, 2)
        d, c = r[0], r[1]
        np.maximum(d, 0.0, out=d)
        np.sqrt(d, out=d)
        np.abs(c, out=c)
        np.minimum(c, 1.0, out=c)
        np.arccos(c, out=c)
        c *= 2.0
        return r

    def distances(self, positions_m: np.ndarray, rotations_xyzw: np.ndarray) -> np.ndarray:
        """(2, K, P) translation distances (m) and rotation angles (rad, [0, pi]) from K tool poses.

        Parameters
        ----------
        positions_m: (K, 3) tool positions, m. rotations_xyzw: (K, 4) unit quaternions.
        """
        dist = np.empty((2, len(positions_m), self.n))
        d2 = positions_m @ self._m2g_t
        d2 += self._g2
        d2 += np.einsum("ki,ki->k", positions_m, positions_m)[:, None]
        np.maximum(d2, 0.0, out=d2)  # rounding near a target
        np.sqrt(d2, out=dist[0])
        c = rotations_xyzw @ self._q_t
        np.abs(c, out=c)
        np.minimum(c, 1.0, out=c)
        np.arccos(c, out=dist[1])
        dist[1] *= 2.0
        return dist

    def directions(self, position_m: np.ndarray, rotation_xyzw: np.ndarray):
        """Distances and gradient directions from one tool pose.

        Returns
        -------
        dist (2, 1, P): as :meth:`distances`; diff (3, P): ``p - p_g``, m; axis (3, P):
        unit axis n of the shortest rotation from the tool to each target (base frame),
        0 where the angle is 0.
        """
        diff = position_m[:, None] - self.positions_t
        e = (rotation_xyzw @ self._L_t).reshape(4, self.n)
        ev = e[:3]
        s = np.sqrt(np.einsum("ip,ip->p", ev, ev))
        dist = np.empty((2, 1, self.n))
        np.sqrt(np.einsum("ip,ip->p", diff, diff), out=dist[0, 0])
        # 2 atan2(|v|, |w|): the shortest angle, accurate near 0 and pi (unlike 2 acos w)
        np.arctan2(s, np.abs(e[3]), out=dist[1, 0])
        dist[1] *= 2.0
        # the short way round: flip the axis with w < 0; ev = 0 where s = 0, so any finite scale
        axis = ev * np.copysign(1.0 / np.maximum(s, 1e-300), e[3])
        return dist, diff, axis


def pose_distances(position_m, rotation_xyzw, target_positions_m, target_rotations_xyzw):
    """Distances from one pose to P target poses, and their directions (convenience form of :class:`PoseTable`).

    Returns
    -------
    dist (2, P): translation distance m, rotation angle rad in [0, pi]; diff_m (P, 3):
    ``p - p_g``; axis (P, 3): unit axis n of the shortest rotation from the tool's to the
    target's orientation (base frame), 0 where the angle is 0.
    """
    table = PoseTable(target_positions_m, target_rotations_xyzw)
    dist, diff, axis = table.directions(np.asarray(position_m, dtype=np.float64), np.asarray(rotation_xyzw, dtype=np.float64))
    return dist[:, 0], diff.T, axis.T


def pose_values(coefs: _Coefs, dist: np.ndarray) -> np.ndarray:
    """(K, P) value :math:`V_\\kappa = V_t(d) + V_r(\\theta)` from a (2, K, P) ``dist``.

    :math:`w(\\tfrac a2 d_c^2 + k d + a\\delta(d - d_c)) = F d - W_d d_c + W_h d_c^2`,
    :math:`d_c = \\min(d, \\delta)`.
    """
    dc = np.minimum(dist, coefs.delta)
    v = coefs.F * dist
    v -= coefs.Wd * dc
    v += coefs.Wh * dc * dc
    return v[0] + v[1]


def pose_rates(coefs: _Coefs, dist: np.ndarray) -> np.ndarray:
    """(2, K, P) cost rates :math:`c_t(d), c_r(\\theta)` (dV/dd, dV/dθ): :math:`W_a \\min(d, \\delta) + K`."""
    r = coefs.Wa * np.minimum(dist, coefs.delta)
    r += coefs.K
    return r


def pose_gradients(rates: np.ndarray, dist: np.ndarray, diff: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(P, 6) gradient of each pose's value, ``[c_t (p - p_g)/d, -c_r n]`` (module docstring), one tool pose.

    ``rates``, ``dist``: (2, P); ``diff``, ``axis``: (3, P). At d = 0 the translation part
    is 0 (the value's cone has no gradient there); the same for rotation at angle 0.
    """
    g = np.empty((6, dist.shape[-1]))
    np.multiply(diff, rates[0] / np.maximum(dist[0], 1e-300), out=g[:3])  # diff = 0 where d = 0
    np.multiply(axis, -rates[1], out=g[3:])
    return g.T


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


class StepCosts(NamedTuple):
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
        # T Wa and T K: the one-step cost's coefficients (2, 1)
        self._rate_T = self.apply_time_s * self._rows.Wa[:, 0]
        self._K_T = self.apply_time_s * self._rows.K[:, 0]
        pos, rot, idx = goals.stacked()
        self.target_positions_m = pos
        self.target_rotations_xyzw = rot
        self.goal_index = idx
        self._table = PoseTable(pos, rot)
        self._softmin = _SoftMin(np.array([g.n_poses for g in goals]), pose_temperature)

    @property
    def n_goals(self) -> int:
        return len(self.goals)

    def _directions(self, position_m, rotation_xyzw):
        """(dist (2, 1, P), diff (3, P), axis (3, P)) for one tool pose."""
        return self._table.directions(np.asarray(position_m, dtype=np.float64).reshape(3),
                                      np.asarray(rotation_xyzw, dtype=np.float64).reshape(4))

    # -------------------------------------------------------------- per pose
    def pose_values(self, position_m, rotation_xyzw) -> np.ndarray:
        """(P,) value of every target pose at the tool pose."""
        dist = self._table.distances(np.asarray(position_m, dtype=np.float64).reshape(1, 3),
                                     np.asarray(rotation_xyzw, dtype=np.float64).reshape(1, 4))
        return pose_values(self._rows, dist)[0]

    def pose_value_gradients(self, position_m, rotation_xyzw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(values (P,), gradients (P, 6), distances (2, P)) of every target pose."""
        dist, diff, axis = self._directions(position_m, rotation_xyzw)
        rates = pose_rates(self._rows, dist)[:, 0]
        return pose_values(self._rows, dist)[0], pose_gradients(rates, dist[:, 0], diff, axis), dist[:, 0]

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
        dist, diff, axis = self._directions(position_m, rotation_xyzw)
        sm = self._softmin
        if not sm.identity:  # several poses per goal: keep each goal's best
            best = sm.argmin(pose_values(self._rows, dist)[0])
            dist, diff, axis = dist[:, :, best], diff[:, best], axis[:, best]
        rates = pose_rates(self._rows, dist)[:, 0]
        return pose_gradients(rates, dist[:, 0], diff, axis), dist[:, 0]

    def _step_values(self, position_m, rotation_xyzw, user_twist):
        """Per-pose values at x and x' (2, P), the min(d, δ) at both (2, 2, P), and x' as float tuples."""
        p = np.asarray(position_m, dtype=np.float64).tolist()
        q = np.asarray(rotation_xyzw, dtype=np.float64).tolist()
        p1, q1 = twist_step(p, q, np.asarray(user_twist, dtype=np.float64).tolist(), self.apply_time_s)
        # x and x' in one matrix product (K = 2)
        rows = np.array([[*p, p[0] * p[0] + p[1] * p[1] + p[2] * p[2], *q, 1.0],
                         [*p1, p1[0] * p1[0] + p1[1] * p1[1] + p1[2] * p1[2], *q1, 1.0]])
        dist = self._table.distances_rows(rows)
        co = self._rows
        dc = np.minimum(dist, co.delta)
        v = co.F * dist
        v -= co.Wd * dc
        v += co.Wh * dc * dc
        return v[0] + v[1], dc, p1, q1

    def _one_step_cost(self, dc: np.ndarray) -> np.ndarray:
        """(P,) :math:`C = T (c_t + c_r)` at x: the rate at the current state, whatever u (ada_assistance_policy)."""
        r = self._rate_T * dc[:, 0]
        r += self._K_T
        return r[0] + r[1]

    def step(self, position_m, rotation_xyzw, user_twist) -> StepCosts:
        """:math:`V_g(x)`, :math:`Q_g(x,u)`, :math:`Q_g(x,0)` for one control step (module docstring).

        Parameters
        ----------
        position_m: (3,) tool position, m. rotation_xyzw: (4,) tool orientation.
        user_twist: (6,) D(u), base frame, m/s and rad/s.
        """
        v, dc, p1, q1 = self._step_values(position_m, rotation_xyzw, user_twist)
        c = self._one_step_cost(dc)
        sm = self._softmin
        return StepCosts(sm(v[0]), sm(c + v[1]), sm(c + v[0]), np.array(p1), np.array(q1))

    def q_difference(self, position_m, rotation_xyzw, user_twist, *, reference: str = "zero") -> np.ndarray:
        """(n,) :math:`Q_g(x,u) - Q_g(x,0)` (``reference="zero"``) or :math:`Q_g(x,u) - V_g(x)` (``"value"``).

        The same numbers as from :meth:`step`; with one pose per goal the soft-min is the
        identity and :math:`Q(x,u) - Q(x,0) = V(x') - V(x)` (C cancels), which skips C.
        """
        v, dc, _, _ = self._step_values(position_m, rotation_xyzw, user_twist)
        sm = self._softmin
        if reference == "zero":
            if sm.identity:
                return v[1] - v[0]
            c = self._one_step_cost(dc)
            return sm(c + v[1]) - sm(c + v[0])
        if reference == "value":
            return sm(self._one_step_cost(dc) + v[1]) - sm(v[0])
        raise ValueError(f"reference must be 'zero' or 'value', got {reference!r}")
