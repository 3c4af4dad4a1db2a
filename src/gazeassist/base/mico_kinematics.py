"""Kinova Mico kinematics from Kinova's published DH table (base frame, metres).

Source: Kinova, "DH Parameters of Mico" v1.0.8 (2013), as summarised in DESIGN.md
("Reference numbers"). Standard (distal) DH: ``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``
with ``theta_i = sign_i * q_i + offset_i``, ``q_i`` the Kinova joint angle, joint 1 turning
the other way (``sign_1 = -1``). The base frame's origin is the bottom of the arm's base, z up.

Here (the lowest layer) because both the simulator (``sim/mico.py`` re-exports every name)
and the scene tracker (robot keypoints from a robot log) need it.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

# ---------------------------------------------------------------------------- DH table
#: Link lengths, metres (Kinova "DH Parameters of Mico" v1.0.8).
D1, D2, D3, D4, D5, D6, E2 = 0.2755, 0.2900, 0.1233, 0.0741, 0.0741, 0.1600, 0.0070
#: Half the wrist angle (the Mico's wrist links meet at 60 degrees).
AA_RAD = np.deg2rad(30.0)
_K = np.sin(AA_RAD) / np.sin(2 * AA_RAD)
D4B = D3 + _K * D4
D5B = _K * (D4 + D5)
D6B = _K * D5 + D6

#: Standard DH, one row per joint: alpha (rad), a (m), d (m), offset (rad), sign.
DH_TABLE = np.array(
    [
        [np.pi / 2, 0.0, D1, 0.0, -1.0],
        [np.pi, D2, 0.0, -np.pi / 2, 1.0],
        [np.pi / 2, 0.0, -E2, np.pi / 2, 1.0],
        [2 * AA_RAD, 0.0, -D4B, 0.0, 1.0],
        [2 * AA_RAD, 0.0, -D5B, -np.pi, 1.0],
        [np.pi, 0.0, -D6B, np.deg2rad(100.0), 1.0],
    ]
)
N_JOINTS = 6
JOINT_NAMES = tuple(f"joint_{i}" for i in range(1, N_JOINTS + 1))

#: Height of the arm's base (joint 1's actuator) above the mounting plate, m.
BASE_HEIGHT_M = 0.155

#: The Mico's "ready" (home) pose, Kinova joint angles.
READY_Q_RAD = np.deg2rad([270.0, 180.0, 180.0, 0.0, 0.0, 0.0])

#: Joint position limits (Kinova angles, rad). Joints 2 and 3 have hard stops (Mico
#: actuator ranges 47-313 and 19-341 degrees); 1, 4, 5, 6 turn continuously.
JOINT_LIMITS_RAD = np.array(
    [
        [-np.inf, np.inf],
        np.deg2rad([47.0, 313.0]),
        np.deg2rad([19.0, 341.0]),
        [-np.inf, np.inf],
        [-np.inf, np.inf],
        [-np.inf, np.inf],
    ]
)
#: Joint velocity limits, rad/s. The Mico's actuators are limited to about 48 deg/s
#: (big, joints 1-3) and 60 deg/s (small, wrist) in Kinova's velocity mode.
JOINT_VEL_LIMITS_RAD_S = np.deg2rad([48.0, 48.0, 48.0, 60.0, 60.0, 60.0])

#: The fork tip in the end-effector (DH frame 6) frame, from the seed's data set: offset
#: (m) and URDF-style roll/pitch/yaw (extrinsic x-y-z, rad).
FORK_TIP_OFFSET_M = np.array([-0.2765, -0.0213, -0.0012])
FORK_TIP_RPY_RAD = np.array([-0.098, np.pi / 2, 0.0])
#: Fork-tip frame -> our tool frame: the tool frame's z axis is the fork's pointing
#: direction (handle to tines, i.e. away from the hand). In the data set's fork frame the
#: z axis points back toward the hand, so we turn it half a turn about x.
_FORK_TO_TOOL = Rotation.from_euler("x", np.pi)


def dh_transform(alpha: float, a: float, d: float, theta: float) -> np.ndarray:
    """Standard DH link transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` as a 4x4 matrix."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def dh_theta(q_rad: np.ndarray) -> np.ndarray:
    """DH joint angles theta (rad) from Kinova joint angles q (rad)."""
    q = np.asarray(q_rad, dtype=np.float64)
    return DH_TABLE[:, 4] * q + DH_TABLE[:, 3]


def forward_kinematics(q_rad: np.ndarray) -> list[np.ndarray]:
    """Frames 0..6 of the DH chain in the base frame.

    Parameters
    ----------
    q_rad: (6,) Kinova joint angles, rad.

    Returns
    -------
    Seven 4x4 homogeneous transforms: the base (identity) and DH frames 1..6. The origin of
    frame ``i - 1`` lies on joint ``i``'s axis (its z axis); frame 6 is the end effector.
    """
    theta = dh_theta(q_rad)
    frames = [np.eye(4)]
    for i in range(N_JOINTS):
        alpha, a, d = DH_TABLE[i, :3]
        frames.append(frames[-1] @ dh_transform(alpha, a, d, theta[i]))
    return frames


def fork_tip_in_ee() -> np.ndarray:
    """4x4 transform of the tool (fork tip) frame in the end-effector frame."""
    T = np.eye(4)
    T[:3, :3] = (Rotation.from_euler("xyz", FORK_TIP_RPY_RAD) * _FORK_TO_TOOL).as_matrix()
    T[:3, 3] = FORK_TIP_OFFSET_M
    return T


def tool_pose_fk(q_rad: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """Fork-tip position (m) and tool orientation (z = fork direction) in the base frame."""
    T = forward_kinematics(q_rad)[-1] @ fork_tip_in_ee()
    return T[:3, 3].copy(), Rotation.from_matrix(T[:3, :3])


# ---------------------------------------------------------------------------- keypoints
#: Names of the robot keypoints :func:`robot_keypoints_fk` returns, in order.
ROBOT_KEYPOINT_NAMES = (*JOINT_NAMES, "end_effector", "fork_tip")


_TIP_IN_EE: list[np.ndarray] = []


def _tip_in_ee() -> np.ndarray:
    # a constant; building it costs a scipy Rotation per call (half of the FK's time)
    if not _TIP_IN_EE:
        _TIP_IN_EE.append(fork_tip_in_ee())
    return _TIP_IN_EE[0]


def robot_keypoints_fk(q_rad: np.ndarray) -> np.ndarray:
    """The robot's keypoints (base frame, m) for joint angles ``q_rad`` (6,): (8, 3); for (n, 6) angles (n, 8, 3).

    In :data:`ROBOT_KEYPOINT_NAMES` order: the joints as one sees them (actuator centres on
    each joint's axis: joint 1 the top of the base, 2 the shoulder, 3 the elbow, 4-6 the
    wrist actuators; Kinova's DH note: D3 elbow -> actuator 4, D4 -> 5, D5 -> 6), the hand
    centre (DH frame 6 origin) and the fork tip. The same points as the simulator's
    ``kp_*`` sites.
    """
    q = np.asarray(q_rad, dtype=np.float64)
    single = q.ndim == 1
    q = np.atleast_2d(q)
    tip = _tip_in_ee()
    out = np.empty((len(q), len(ROBOT_KEYPOINT_NAMES), 3))
    for n, qi in enumerate(q):
        F = forward_kinematics(qi)
        out[n, 0] = (0.0, 0.0, BASE_HEIGHT_M)
        out[n, 1] = (0.0, 0.0, D1)  # on joint 1's axis: independent of q1
        out[n, 2] = F[2][:3, 3]
        out[n, 3] = F[3][:3, :3] @ (0.0, 0.0, -D3) + F[3][:3, 3]
        out[n, 4] = F[4][:3, :3] @ (0.0, 0.0, -_K * D4) + F[4][:3, 3]
        out[n, 5] = F[5][:3, :3] @ (0.0, 0.0, -_K * D5) + F[5][:3, 3]
        out[n, 6] = F[6][:3, 3]
        out[n, 7] = (F[6] @ tip)[:3, 3]
    return out[0] if single else out
