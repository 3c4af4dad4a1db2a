"""Shared obstacle and arm-geometry types (the robot's model of an obstacle, arm samples).

:class:`BoxObstacle` is what the *robot* knows about an obstacle: an axis-aligned box in
the robot base frame. Whatever the world hides from the robot (a precarious object's
knock-over radius) is not here. :class:`ArmSamples` is the arm as points with radii
(points along the link capsules), optionally with each point's joint Jacobian and the
fork tip's, so assistance can turn a clearance gradient on any link into a fork-tip twist.

Frames: robot base frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class BoxObstacle:
    """An axis-aligned box obstacle, base frame.

    Attributes
    ----------
    name: keypoint name of the obstacle (fixation labels refer to it), e.g. ``obstacle``.
    center_m: (3,) box centre, m.
    size_m: (3,) full edge lengths, m (> 0).
    """

    name: str
    center_m: np.ndarray
    size_m: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.center_m, dtype=np.float64).reshape(3)
        s = np.asarray(self.size_m, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(c)) and np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError(f"box needs a finite centre and positive sizes, got {c}, {s}")
        c.flags.writeable = False
        s.flags.writeable = False
        object.__setattr__(self, "center_m", c)
        object.__setattr__(self, "size_m", s)

    @property
    def half_size_m(self) -> np.ndarray:
        return self.size_m / 2

    def signed_distance(self, points_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Signed distance of points to the box surface and its gradient.

        Parameters
        ----------
        points_m: (n, 3) points, m.

        Returns
        -------
        (distance (n,) m, negative inside; gradient (n, 3), the unit outward direction
        in which the distance grows fastest). The gradient is exact wherever the distance
        is differentiable (everywhere except on the box's medial planes inside it).
        """
        p = np.atleast_2d(np.asarray(points_m, dtype=np.float64)) - self.center_m
        h = self.half_size_m
        q = np.abs(p) - h
        sign = np.where(p >= 0, 1.0, -1.0)
        outside = np.maximum(q, 0.0)
        out_norm = np.sqrt(np.einsum("ij,ij->i", outside, outside))
        inside = np.minimum(q.max(axis=1), 0.0)
        dist = out_norm + inside
        grad = np.zeros_like(p)
        is_out = out_norm > 0
        grad[is_out] = sign[is_out] * outside[is_out] / out_norm[is_out, None]
        # inside (or on the surface): the nearest face's normal
        k = np.argmax(q[~is_out], axis=1)
        rows = np.flatnonzero(~is_out)
        grad[rows, k] = sign[rows, k]
        return dist, grad


@dataclass(frozen=True)
class ArmSamples:
    """The arm as sample points with radii (points on the link capsules' axes).

    Attributes
    ----------
    points_m: (m, 3) sample points, base frame, m.
    radii_m: (m,) capsule radius at each point, m; a point's clearance to an obstacle is
        its distance to the obstacle minus this radius.
    point_jacobians: (m, 3, n) d(point)/d(q) for the n joints, or ``None``.
    tip_jacobian: (6, n) fork-tip Jacobian (linear rows, then angular), or ``None``.
    """

    points_m: np.ndarray
    radii_m: np.ndarray
    point_jacobians: np.ndarray | None = None
    tip_jacobian: np.ndarray | None = None

    @classmethod
    def tip_only(cls, position_m: np.ndarray) -> "ArmSamples":
        """The fork tip alone as a point of zero radius (no Jacobians: the gradient is a translation)."""
        return cls(np.asarray(position_m, dtype=np.float64).reshape(1, 3), np.zeros(1))
