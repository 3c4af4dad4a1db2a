"""End-effector velocity control: a twist -> joint velocities by damped least squares.

The arm's velocity controller is kinematic (the Mico's own controller tracks joint
velocities), so the simulator integrates joint velocities directly; this module decides
which joint velocities realise a commanded twist:

* Damped least squares ``qdot = J^T (J J^T + lambda^2 I)^-1 t`` on a row-weighted Jacobian
  (angular rows times :data:`ANGULAR_WEIGHT_M`, so a radian counts like 25 cm of tip
  motion, commensurate with the modal gains 0.2 m/s and 0.4 rad/s).
* Adaptive damping (Nakamura & Hanafusa; Chiaverini): no damping while the smallest
  singular value ``sigma_min`` is above ``singular_threshold``, rising smoothly to
  ``max_damping`` at a singularity, so the arm slows down instead of flinging its joints.
* Joint position limits: a joint that would cross a limit within the step is clamped to
  the velocity that stops it at the limit, and the rest of the twist is re-solved with
  the remaining joints (repeated until no joint violates a limit).
* Joint velocity limits: the whole solution is scaled down uniformly, which keeps the
  direction of the twist.

Manipulability is Yoshikawa's ``sqrt(det(J J^T))`` of the (unweighted) 6x6 Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np
from scipy.linalg.lapack import dsyev as _dsyev

#: Length that converts radians to metres in the task-space weighting, m/rad.
ANGULAR_WEIGHT_M = 0.25


@dataclass(frozen=True)
class DLSResult:
    """One control decision.

    Attributes
    ----------
    qdot_rad_s: (6,) joint velocities to apply, rad/s.
    achieved_twist: (6,) ``J @ qdot``: the twist these velocities realise (to first order).
    direction_progress: share of the commanded twist realised before velocity scaling
        (1 = fully, 0 = none; the weighted projection of the achieved twist on the
        commanded one, divided by its squared norm). ``nan`` for a zero command.
    velocity_scale: factor (<= 1) applied for the joint velocity limits.
    limited_joints: indices of joints clamped at a position limit.
    damping: the damping lambda used.
    sigma_min: smallest singular value of the weighted Jacobian.
    manipulability: ``sqrt(det(J J^T))`` of the unweighted Jacobian.
    """

    qdot_rad_s: np.ndarray
    achieved_twist: np.ndarray
    direction_progress: float
    velocity_scale: float
    limited_joints: tuple[int, ...]
    damping: float
    sigma_min: float
    manipulability: float


class DLSController:
    """Damped-least-squares twist -> joint velocity solver with limits.

    Parameters
    ----------
    position_limits_rad: (n, 2) lower/upper joint limits, rad (``±inf`` for continuous joints).
    velocity_limits_rad_s: (n,) joint speed limits, rad/s.
    singular_threshold: ``sigma_min`` below which damping starts (weighted units, m/rad).
    max_damping: damping lambda at a singularity.
    angular_weight_m: weight of the angular rows, m/rad.
    """

    def __init__(
        self,
        position_limits_rad: np.ndarray,
        velocity_limits_rad_s: np.ndarray,
        *,
        singular_threshold: float = 0.04,
        max_damping: float = 0.04,
        angular_weight_m: float = ANGULAR_WEIGHT_M,
    ) -> None:
        self.position_limits_rad = np.asarray(position_limits_rad, dtype=np.float64)
        self.velocity_limits_rad_s = np.asarray(velocity_limits_rad_s, dtype=np.float64)
        self.singular_threshold = float(singular_threshold)
        self.max_damping = float(max_damping)
        self.angular_weight_m = float(angular_weight_m)
        self._w = np.array([1.0, 1.0, 1.0, angular_weight_m, angular_weight_m, angular_weight_m])
        self._w_prod = float(np.prod(self._w))
        self._inv_vel = 1.0 / self.velocity_limits_rad_s
        self._finite = np.flatnonzero(np.isfinite(self.position_limits_rad).any(axis=1))
        self._lim_lo_f = self.position_limits_rad[self._finite, 0]
        self._lim_hi_f = self.position_limits_rad[self._finite, 1]
        self._eye: dict[int, np.ndarray] = {}

    def damping_for(self, sigma_min: float) -> float:
        """Adaptive damping lambda for a smallest singular value (0 when well conditioned)."""
        eps = self.singular_threshold
        if sigma_min >= eps:
            return 0.0
        return self.max_damping * float(np.sqrt(1.0 - (sigma_min / eps) ** 2))

    @staticmethod
    def _damped_solve(A: np.ndarray, b: np.ndarray, Jf: np.ndarray, r: np.ndarray) -> np.ndarray:
        try:
            return np.linalg.solve(A, b)
        except np.linalg.LinAlgError:  # singular and undamped: minimum-norm least squares
            return np.linalg.lstsq(Jf, r, rcond=None)[0]

    def solve(self, J: np.ndarray, twist: np.ndarray, q_rad: np.ndarray, dt_s: float) -> DLSResult:
        """Joint velocities realising ``twist`` within the limits over one step of ``dt_s``.

        Parameters
        ----------
        J: (6, n) Jacobian of the controlled point (linear rows first), base frame.
        twist: (6,) commanded [vx, vy, vz (m/s), wx, wy, wz (rad/s)], base frame.
        q_rad: (n,) current joint angles, rad.
        dt_s: step length, s (> 0).
        """
        J = np.asarray(J, dtype=np.float64)
        t = np.asarray(twist, dtype=np.float64)
        q = np.asarray(q_rad, dtype=np.float64)
        n = J.shape[1]
        Jw = J * self._w[:, None]
        tw = t * self._w
        JtJ = Jw.T @ Jw
        b = Jw.T @ tw
        if J.shape[0] == n and self.max_damping > 0:
            # Square Jacobian: one symmetric eigendecomposition of Jw^T Jw gives sigma_min
            # (sqrt of the smallest eigenvalue), the manipulability (|det J| = |det Jw| /
            # prod(w), |det Jw| = sqrt(prod eigenvalues)) and the damped solve
            # (Jw^T Jw + lambda^2 I)^-1 b = V diag(1 / (e + lambda^2)) V^T b, whose
            # denominators are never 0: lambda > 0 whenever sigma_min is small.
            # (LAPACK directly: numpy's wrapper costs more than the 6x6 problem.)
            evals, V, _ = _dsyev(JtJ)
            e = np.maximum(evals, 0.0)
            sigma_min = math.sqrt(e[0])
            lam = self.damping_for(sigma_min)
            manip = math.sqrt(math.prod(e.tolist())) / self._w_prod
            qdot = V @ ((V.T @ b) / (e + lam * lam))
        else:
            eye = self._eye.get(n)
            if eye is None:
                eye = self._eye[n] = np.eye(n)
            sigma_min = float(np.linalg.svd(Jw, compute_uv=False)[-1]) if J.shape[0] < n else float(
                np.sqrt(max(np.linalg.eigvalsh(JtJ)[0], 0.0)))
            lam = self.damping_for(sigma_min)
            manip = float(abs(np.linalg.det(J))) if J.shape[0] == n else float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))
            # Column form (J^T J + lambda^2 I)^-1 J^T r: same as J^T (J J^T + lambda^2 I)^-1 r
            # and still well posed when clamped joints leave fewer columns than rows.
            qdot = self._damped_solve(JtJ + (lam**2) * eye, b, Jw, tw)

        # Per-joint velocity bounds from the position limits over this step (only joints
        # with finite limits can violate them: check those first, the full set on a hit).
        limited: list[int] = []
        fin = self._finite
        qf = q[fin]
        qdf = qdot[fin]
        if fin.size and ((qdf < (self._lim_lo_f - qf) / dt_s - 1e-12) | (qdf > (self._lim_hi_f - qf) / dt_s + 1e-12)).any():
            lo = (self.position_limits_rad[:, 0] - q) / dt_s
            hi = (self.position_limits_rad[:, 1] - q) / dt_s
            viol = (qdot < lo - 1e-12) | (qdot > hi + 1e-12)
            free = np.ones(n, dtype=bool)
            for _ in range(n):
                # Clamp the worst violator, then re-solve the rest of the twist with the others.
                excess = np.where(viol, np.maximum(lo - qdot, qdot - hi), -np.inf)
                k = int(np.argmax(excess))
                qdot[k] = np.clip(qdot[k], lo[k], hi[k])
                free[k] = False
                limited.append(k)
                if not free.any():
                    break
                resid = tw - Jw[:, ~free] @ qdot[~free]
                Jf = Jw[:, free]
                # A little damping always: the remaining columns may be dependent.
                lam_f = max(lam, 1e-3)
                qdot[free] = self._damped_solve(Jf.T @ Jf + (lam_f**2) * np.eye(Jf.shape[1]), Jf.T @ resid, Jf, resid)
                viol = free & ((qdot < lo - 1e-12) | (qdot > hi + 1e-12))
                if not viol.any():
                    break
        achieved_w = Jw @ qdot
        tn2 = float(tw @ tw)
        progress = float(achieved_w @ tw / tn2) if tn2 > 1e-18 else float("nan")
        # Velocity limits: uniform scaling keeps the twist direction (and the position
        # bounds, which all contain 0 while the arm is inside its limits).
        ratio = float((np.abs(qdot) * self._inv_vel).max()) if n else 0.0
        scale = 1.0 if ratio <= 1.0 else float(1.0 / ratio)
        qdot = qdot * scale
        return DLSResult(
            qdot_rad_s=qdot,
            achieved_twist=J @ qdot,
            direction_progress=progress,
            velocity_scale=scale,
            limited_joints=tuple(sorted(limited)),
            damping=lam,
            sigma_min=sigma_min,
            manipulability=manip,
        )
