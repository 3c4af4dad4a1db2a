"""The modal joystick mapping D(u): 2-axis stick + mode -> end-effector twist.

Same mapping as ada_teleoperation (Javdani et al.; seed Fig. 3.2), DESIGN.md "Reference
numbers":

* mode 0 (translation x/y): ``vx = g_lin * axis_0``, ``vy = g_lin * axis_1`` (base frame);
* mode 1 (z / yaw): ``vz = g_lin * axis_1`` (base frame) and angular velocity
  ``g_ang * (0, 0, -axis_0)`` in the end-effector frame (about the hand's own z axis);
* mode 2 (pitch / roll): angular velocity ``g_ang * (axis_1, -axis_0, 0)`` in the
  end-effector frame.

Translations are in the base frame; every rotation goes through the end-effector frame,
as ada_teleoperation's ``rotation_input_conversion`` does for both rotating modes
(``UserInputMapper.py``: mode 1 builds ``[0, 0, -axes[0]]`` and mode 2
``[axes[1], -axes[0], 0]``, both rotated by ``ee_trans[:3, :3]``). So modes 1 and 2
together span all rotations, whatever the hand's orientation.

Gains: ``g_lin = 0.2 m/s``, ``g_ang = 0.4 rad/s``. Axes are in [-1, 1]: ``axis_0``
left/right (right positive), ``axis_1`` back/forward (forward positive), as in
:class:`gazeassist.base.types.JoystickLog`. Twists are ``[vx, vy, vz, wx, wy, wz]`` in the
robot base frame (m/s, rad/s).

The mapping is linear in the axes for a given mode and end-effector rotation:
``twist = input_basis(mode, R) @ axes``. Assistance (which blends user input with a
policy) and the simulated user (which chooses the axes that best realise the motion it
wants) both use that linear form; a real joystick comes in through the same functions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: Number of control modes (0: x/y, 1: z/yaw, 2: pitch/roll).
N_MODES = 3
#: Translation gain: full deflection moves the tool at this speed, m/s.
LINEAR_GAIN_M_S = 0.2
#: Rotation gain: full deflection turns the tool at this rate, rad/s.
ANGULAR_GAIN_RAD_S = 0.4
#: Human-readable mode names, index = mode.
MODE_NAMES = ("translation x/y", "translation z / yaw", "rotation pitch/roll")


def _check_mode(mode: int) -> int:
    m = int(mode)
    if m != mode or not 0 <= m < N_MODES:
        raise ValueError(f"joystick mode must be 0, 1 or 2, got {mode!r}")
    return m


def input_basis(mode: int, ee_rotation: Rotation) -> np.ndarray:
    """(6, 2) matrix B with ``twist = B @ axes`` for this mode.

    Parameters
    ----------
    mode: 0, 1 or 2.
    ee_rotation: end-effector orientation in the base frame (for the rotations of modes 1, 2).

    Returns
    -------
    (6, 2): column 0 is the twist of full ``axis_0`` deflection, column 1 of ``axis_1``.
    """
    m = _check_mode(mode)
    B = np.zeros((6, 2))
    if m == 0:
        B[0, 0] = LINEAR_GAIN_M_S
        B[1, 1] = LINEAR_GAIN_M_S
    elif m == 1:
        B[2, 1] = LINEAR_GAIN_M_S
        # Local angular velocity (0, 0, -axis_0): yaw about the end effector's z axis.
        B[3:, 0] = -ANGULAR_GAIN_RAD_S * ee_rotation.as_matrix()[:, 2]
    else:
        R = ee_rotation.as_matrix()
        # Local angular velocity (axis_1, -axis_0, 0): axis_0 turns about -y_ee, axis_1 about x_ee.
        B[3:, 0] = -ANGULAR_GAIN_RAD_S * R[:, 1]
        B[3:, 1] = ANGULAR_GAIN_RAD_S * R[:, 0]
    return B


def twist_from_input(axes: np.ndarray, mode: int, ee_rotation: Rotation) -> np.ndarray:
    """Base-frame twist (6,) ``[vx, vy, vz, wx, wy, wz]`` (m/s, rad/s) commanded by the stick.

    Parameters
    ----------
    axes: (2,) ``(axis_0, axis_1)`` in [-1, 1]; values outside are clipped.
    mode: 0, 1 or 2.
    ee_rotation: end-effector orientation in the base frame.
    """
    a = np.clip(np.asarray(axes, dtype=np.float64).reshape(2), -1.0, 1.0)
    return input_basis(mode, ee_rotation) @ a


def best_input(desired_twist: np.ndarray, mode: int, ee_rotation: Rotation) -> np.ndarray:
    """Axes (2,) in [-1, 1] whose twist in ``mode`` is closest to ``desired_twist``.

    Least squares with each twist component measured in units of its gain (m/s over
    0.2 m/s, rad/s over 0.4 rad/s), so translation and rotation errors are commensurate.
    The two columns of every mode's basis are orthogonal under that weighting, so the
    box-constrained solution is the unconstrained one clipped per axis.

    Parameters
    ----------
    desired_twist: (6,) base-frame twist, m/s and rad/s.
    mode: 0, 1 or 2.
    ee_rotation: end-effector orientation in the base frame.
    """
    t = np.asarray(desired_twist, dtype=np.float64).reshape(6)
    w = np.array([1.0 / LINEAR_GAIN_M_S] * 3 + [1.0 / ANGULAR_GAIN_RAD_S] * 3)
    Bw = input_basis(mode, ee_rotation) * w[:, None]
    tw = t * w
    norms2 = np.einsum("ij,ij->j", Bw, Bw)
    axes = (Bw.T @ tw) / norms2
    return np.clip(axes, -1.0, 1.0)


def mode_share(desired_twist: np.ndarray, ee_rotation: Rotation) -> np.ndarray:
    """(3,) share of the desired twist each mode can realise (gain-weighted squared norm).

    Useful for choosing a mode: the mode whose span holds most of the desired motion.
    Returns zeros for a zero twist.
    """
    t = np.asarray(desired_twist, dtype=np.float64).reshape(6)
    w = np.array([1.0 / LINEAR_GAIN_M_S] * 3 + [1.0 / ANGULAR_GAIN_RAD_S] * 3)
    tw = t * w
    total = float(tw @ tw)
    out = np.zeros(N_MODES)
    if total <= 0:
        return out
    for m in range(N_MODES):
        Bw = input_basis(m, ee_rotation) * w[:, None]
        # Columns are orthogonal with equal norms: projection onto their span.
        U = Bw / np.linalg.norm(Bw, axis=0)
        out[m] = float(np.sum((U.T @ tw) ** 2)) / total
    return out
