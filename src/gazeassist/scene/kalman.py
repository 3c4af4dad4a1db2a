"""Kalman filter for the world-camera pose: constant velocity in position and rotation.

The state is the camera centre ``p`` (m) and velocity ``v`` (m/s) in the base frame, the
camera->base rotation ``R`` (kept as a rotation, never as Euler angles) and its angular
velocity ``w`` (rad/s, base frame; ``R(t + dt) = exp(w dt) R(t)``). The filter runs on the
12-dimensional error state ``[dp, dv, dtheta, dw]`` with ``R_true = exp(dtheta) R``: an
error-state (multiplicative) Kalman filter on the rotation manifold. Process noise is white
acceleration (``accel_m_s2`` per sqrt-second) and white angular acceleration
(``angular_accel_rad_s2``); measurements are :class:`~gazeassist.scene.pose.CameraPoseEstimate`
with their own covariance (plus a floor for what PnP's covariance leaves out: corner
localisation bias, layout error).

Frames without a measurement are bridged by prediction for at most ``max_bridge_s``; the
covariance grows meanwhile, and a pose older than that is reported invalid. A measurement
whose innovation is beyond the chi-square gate is rejected (counted); after
``reinit_after`` rejections in a row the filter restarts from the next measurement (the
track was wrong, not the measurements).

:meth:`PoseKalmanFilter.step` serves streaming use; :meth:`PoseKalmanFilter.run` is the
same loop over arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.scene.pose import CameraPoseEstimate

#: 99.9 % quantile of chi-square with 6 degrees of freedom.
CHI2_6_999 = 22.458

_H = np.zeros((6, 12))
_H[:3, :3] = np.eye(3)
_H[3:, 6:9] = np.eye(3)


@dataclass(frozen=True)
class FilteredPose:
    """The filter's camera pose at one instant.

    Attributes
    ----------
    timestamp_s: time, s.
    valid: a pose is known (a measurement within ``max_bridge_s``).
    position_m: (3,) camera centre, base frame. rotation_xyzw: (4,) camera->base.
    covariance: (6, 6) over ``[dp_m, dtheta_rad]``.
    status: ``measured``, ``predicted`` (no measurement), ``rejected`` (measurement gated out) or ``none`` (not started / lost).
    age_s: time since the last accepted measurement, s.
    """

    timestamp_s: float
    valid: bool
    position_m: np.ndarray
    rotation_xyzw: np.ndarray
    covariance: np.ndarray
    status: str
    age_s: float

    @property
    def position_std_m(self) -> float:
        """sqrt of the trace of the position covariance: the RMS position uncertainty, m."""
        return float(np.sqrt(np.trace(self.covariance[:3, :3])))

    @property
    def rotation_std_deg(self) -> float:
        """sqrt of the trace of the rotation covariance, degrees."""
        return float(np.rad2deg(np.sqrt(np.trace(self.covariance[3:, 3:]))))


class PoseKalmanFilter:
    """Constant-velocity pose filter (see the module docstring).

    Parameters
    ----------
    accel_m_s2: process noise, translational acceleration density (m/s^2 per sqrt(s)).
    angular_accel_rad_s2: process noise, angular acceleration density (rad/s^2 per sqrt(s)).
    floor_position_m, floor_rotation_deg: standard deviations added to every measurement's.
    init_velocity_m_s, init_angular_velocity_rad_s: initial velocity standard deviations.
    gate_chi2: innovation gate (squared Mahalanobis distance, 6 dof).
    max_bridge_s: longest gap bridged by prediction, s.
    reinit_after: consecutive rejections after which the filter restarts.
    """

    def __init__(
        self,
        *,
        accel_m_s2: float = 0.5,
        angular_accel_rad_s2: float = 3.0,
        floor_position_m: float = 0.0005,
        floor_rotation_deg: float = 0.02,
        init_velocity_m_s: float = 0.1,
        init_angular_velocity_rad_s: float = 0.5,
        gate_chi2: float = CHI2_6_999,
        max_bridge_s: float = 1.0,
        reinit_after: int = 5,
    ) -> None:
        self.accel_m_s2 = float(accel_m_s2)
        self.angular_accel_rad_s2 = float(angular_accel_rad_s2)
        self.floor_position_m = float(floor_position_m)
        self.floor_rotation_deg = float(floor_rotation_deg)
        self.init_velocity_m_s = float(init_velocity_m_s)
        self.init_angular_velocity_rad_s = float(init_angular_velocity_rad_s)
        self.gate_chi2 = float(gate_chi2)
        self.max_bridge_s = float(max_bridge_s)
        self.reinit_after = int(reinit_after)
        self.reset()

    def reset(self) -> None:
        """Forget the track."""
        self._t: float | None = None
        self._p = np.zeros(3)
        self._v = np.zeros(3)
        self._R = np.eye(3)
        self._w = np.zeros(3)
        self._P = np.eye(12)
        self._t_meas = -np.inf
        self._n_reject_run = 0
        #: counts: accepted, rejected measurements, restarts
        self.n_accepted = 0
        self.n_rejected = 0
        self.n_restarts = 0
        # for the smoother: per output, the filtered state and the prediction that led to it
        self._history: list[tuple] = []
        self._link: tuple | None = None

    @property
    def started(self) -> bool:
        return self._t is not None

    def _floor(self) -> np.ndarray:
        return np.diag([self.floor_position_m**2] * 3 + [np.deg2rad(self.floor_rotation_deg) ** 2] * 3)

    def _predict(self, t_s: float) -> None:
        dt = t_s - self._t
        if dt < 0:
            raise ValueError(f"time went backwards: {t_s} after {self._t}")
        if dt == 0:
            self._link = (np.eye(12), self._P.copy(), self._state())
            return
        self._p = self._p + self._v * dt
        self._R = Rotation.from_rotvec(self._w * dt).as_matrix() @ self._R
        F = np.eye(12)
        F[0:3, 3:6] = dt * np.eye(3)
        F[6:9, 9:12] = dt * np.eye(3)
        Q = np.zeros((12, 12))
        for sl_x, sl_v, q in ((slice(0, 3), slice(3, 6), self.accel_m_s2**2), (slice(6, 9), slice(9, 12), self.angular_accel_rad_s2**2)):
            Q[sl_x, sl_x] = q * dt**3 / 3 * np.eye(3)
            Q[sl_x, sl_v] = Q[sl_v, sl_x] = q * dt**2 / 2 * np.eye(3)
            Q[sl_v, sl_v] = q * dt * np.eye(3)
        self._P = F @ self._P @ F.T + Q
        self._t = t_s
        self._link = (F, self._P.copy(), self._state())

    def _state(self) -> tuple:
        return (self._p.copy(), self._v.copy(), self._R.copy(), self._w.copy())

    def _start(self, t_s: float, m: CameraPoseEstimate) -> None:
        self._link = None  # a new track: the smoother does not reach across
        self._t = t_s
        self._p = m.position_m.copy()
        self._v = np.zeros(3)
        self._R = Rotation.from_quat(m.rotation_xyzw).as_matrix()
        self._w = np.zeros(3)
        P = np.zeros((12, 12))
        Rm = m.covariance + self._floor()
        P[:3, :3], P[6:9, 6:9] = Rm[:3, :3], Rm[3:, 3:]
        P[:3, 6:9], P[6:9, :3] = Rm[:3, 3:], Rm[3:, :3]
        P[3:6, 3:6] = self.init_velocity_m_s**2 * np.eye(3)
        P[9:12, 9:12] = self.init_angular_velocity_rad_s**2 * np.eye(3)
        self._P = P
        self._t_meas = t_s
        self._n_reject_run = 0
        self.n_accepted += 1

    def predicted_rotation(self, t_s: float) -> Rotation | None:
        """The rotation the filter expects at ``t_s`` (no state change), or None before the first measurement."""
        if self._t is None or t_s - self._t_meas > self.max_bridge_s:
            return None
        return Rotation.from_rotvec(self._w * max(t_s - self._t, 0.0)) * Rotation.from_matrix(self._R)

    def step(self, t_s: float, measurement: CameraPoseEstimate | None) -> FilteredPose:
        """Advance to ``t_s`` and fold in the frame's measurement (None or not ok: predict only)."""
        t_s = float(t_s)
        has = measurement is not None and measurement.ok
        if self._t is None or t_s - self._t_meas > self.max_bridge_s:
            if self._t is not None and t_s < self._t:
                raise ValueError(f"time went backwards: {t_s} after {self._t}")
            if not has:
                if self._t is not None:
                    self._t = t_s
                return self._output(t_s, "none")
            if self._t is not None:
                self.n_restarts += 1
            self._start(t_s, measurement)
            return self._output(t_s, "measured")
        self._predict(t_s)
        if not has:
            return self._output(t_s, "predicted")
        y = np.concatenate([
            measurement.position_m - self._p,
            (Rotation.from_quat(measurement.rotation_xyzw) * Rotation.from_matrix(self._R).inv()).as_rotvec(),
        ])
        Rm = measurement.covariance + self._floor()
        S = _H @ self._P @ _H.T + Rm
        try:
            S_inv = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            S_inv = np.linalg.pinv(S)
        d2 = float(y @ S_inv @ y)
        if not np.isfinite(d2) or d2 > self.gate_chi2:
            self.n_rejected += 1
            self._n_reject_run += 1
            if self._n_reject_run >= self.reinit_after:
                self.n_restarts += 1
                self._start(t_s, measurement)
                return self._output(t_s, "measured")
            return self._output(t_s, "rejected")
        K = self._P @ _H.T @ S_inv
        dx = K @ y
        self._p = self._p + dx[0:3]
        self._v = self._v + dx[3:6]
        self._R = Rotation.from_rotvec(dx[6:9]).as_matrix() @ self._R
        self._w = self._w + dx[9:12]
        IKH = np.eye(12) - K @ _H
        self._P = IKH @ self._P @ IKH.T + K @ Rm @ K.T
        self._t_meas = t_s
        self._n_reject_run = 0
        self.n_accepted += 1
        return self._output(t_s, "measured")

    def _output(self, t_s: float, status: str) -> FilteredPose:
        age = t_s - self._t_meas
        valid = self._t is not None and age <= self.max_bridge_s
        self._history.append((valid, self._state(), self._P.copy(), self._link if valid else None, t_s, status, age))
        self._link = None
        if not valid:
            nan = np.nan
            return FilteredPose(t_s, False, np.full(3, nan), np.full(4, nan), np.full((6, 6), nan), "none" if status != "rejected" else status, float(age))
        C = np.empty((6, 6))
        idx = np.r_[0:3, 6:9]
        C[:] = self._P[np.ix_(idx, idx)]
        return FilteredPose(t_s, True, self._p.copy(), Rotation.from_matrix(self._R).as_quat(), C, status, float(age))

    def run(self, timestamps_s: np.ndarray, measurements: list[CameraPoseEstimate | None], *, smooth: bool = False) -> list[FilteredPose]:
        """:meth:`step` over a sequence (from a fresh state); one output per timestamp; ``smooth``: then :meth:`smooth`."""
        self.reset()
        out = [self.step(t, m) for t, m in zip(np.asarray(timestamps_s, dtype=np.float64), measurements)]
        return self.smooth() if smooth else out

    def smooth(self) -> list[FilteredPose]:
        """Rauch-Tung-Striebel smoothing of every output since :meth:`reset` (offline use).

        On the error state: ``C_k = P_k F^T P_pred^-1``, ``x_k|N = x_k (+) C_k (x_k+1|N (-) x_pred)``,
        ``P_k|N = P_k + C_k (P_k+1|N - P_pred) C_k^T``, where (+) and (-) act on the rotation by
        ``exp`` / ``log``. Chains break at invalid outputs and filter restarts.
        """
        hist = self._history
        out: list[FilteredPose | None] = [None] * len(hist)
        nxt = None
        for k in range(len(hist) - 1, -1, -1):
            valid, state, P, _, t_s, status, age = hist[k]
            if not valid:
                nan = np.nan
                out[k] = FilteredPose(t_s, False, np.full(3, nan), np.full(4, nan), np.full((6, 6), nan), status, float(age))
                nxt = None
                continue
            link = hist[k + 1][3] if k + 1 < len(hist) else None
            if nxt is not None and link is not None:
                F, P_pred, x_pred = link
                C = P @ F.T @ np.linalg.pinv(P_pred)
                xs_next, Ps_next = nxt
                d = np.concatenate([
                    xs_next[0] - x_pred[0], xs_next[1] - x_pred[1],
                    Rotation.from_matrix(xs_next[2] @ x_pred[2].T).as_rotvec(), xs_next[3] - x_pred[3],
                ])
                dx = C @ d
                state = (state[0] + dx[0:3], state[1] + dx[3:6], Rotation.from_rotvec(dx[6:9]).as_matrix() @ state[2], state[3] + dx[9:12])
                P = P + C @ (Ps_next - P_pred) @ C.T
            nxt = (state, P)
            idx = np.r_[0:3, 6:9]
            out[k] = FilteredPose(t_s, True, state[0].copy(), Rotation.from_matrix(state[2]).as_quat(), P[np.ix_(idx, idx)].copy(), status, float(age))
        return out
