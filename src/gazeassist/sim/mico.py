"""Kinova Mico kinematics from Kinova's published DH table, and the MuJoCo model built from it.

Source: Kinova, "DH Parameters of Mico" v1.0.8 (2013), as summarised in DESIGN.md
("Reference numbers"). The table uses *standard* (distal) DH:
``T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`` with ``theta_i = sign_i * q_i + offset_i``,
where ``q_i`` is the Kinova joint angle (what the arm's API and the recorded data report)
and joint 1 turns the other way (``sign_1 = -1``).

Everything here is in the robot base frame (metres): the base frame's origin is the bottom
of the arm's base, z up. The MuJoCo model keeps the world frame equal to that base frame,
so every position the simulator reports is already in the base frame.

The MJCF is written as a string by :func:`build_mjcf`: one body per DH link, the joint at
the body origin turning about the body's z axis (signed), the DH offset folded into the
body's fixed rotation, so MuJoCo's ``qpos`` *is* the Kinova joint angle.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

# The kinematics live in base/ (the scene tracker needs them too); re-exported here so
# ``gazeassist.sim.mico`` keeps every name it had.
from gazeassist.base.mico_kinematics import (  # noqa: E402,F401
    _FORK_TO_TOOL,
    _K,
    AA_RAD,
    BASE_HEIGHT_M,
    D1,
    D2,
    D3,
    D4,
    D4B,
    D5,
    D5B,
    D6,
    D6B,
    DH_TABLE,
    E2,
    FORK_TIP_OFFSET_M,
    FORK_TIP_RPY_RAD,
    JOINT_LIMITS_RAD,
    JOINT_NAMES,
    JOINT_VEL_LIMITS_RAD_S,
    N_JOINTS,
    READY_Q_RAD,
    ROBOT_KEYPOINT_NAMES,
    dh_theta,
    dh_transform,
    fork_tip_in_ee,
    forward_kinematics,
    robot_keypoints_fk,
    tool_pose_fk,
)


# ---------------------------------------------------------------------------- MJCF
@dataclass(frozen=True)
class SceneGeometry:
    """What the MJCF needs to know about the scene beyond the arm (base frame, metres).

    Attributes
    ----------
    table_size_m: (3,) full extent of the table top box (x, y, thickness); its top is at z=0.
    table_center_xy_m: (2,) centre of the table top.
    plate_center_m: (3,) centre of the plate's bottom, on the table.
    plate_radius_m, plate_height_m: plate cylinder.
    morsel_radius_m: morsel sphere radius (morsel positions are their centres).
    morsel_positions_m: (3, 3) initial morsel centres (moved at run time through mocap).
    obstacle_center_m, obstacle_size_m: box centre and full size, or ``None``.
    extra_obstacles: further boxes ``(name, centre, size)`` (a scene with several obstacles).
    head_position_m: (3,) nominal head (camera) position, for drawing the user's head.
    head_rotation: (3, 3) nominal camera->base rotation (camera x right, y down, z forward),
        or ``None``. With it and ``camera_fovy_deg`` the model gets a MuJoCo camera
        ``head`` at the user's eyes (pinhole, for viewing and rendering), and the head
        sphere sits behind the eyes.
    camera_fovy_deg: vertical field of view of that camera, degrees.
    """

    table_size_m: tuple[float, float, float]
    table_center_xy_m: tuple[float, float]
    plate_center_m: tuple[float, float, float]
    plate_radius_m: float
    plate_height_m: float
    morsel_radius_m: float
    morsel_positions_m: tuple[tuple[float, float, float], ...]
    obstacle_center_m: tuple[float, float, float] | None
    obstacle_size_m: tuple[float, float, float] | None
    head_position_m: tuple[float, float, float]
    head_rotation: tuple[tuple[float, float, float], ...] | None = None
    camera_fovy_deg: float | None = None
    #: further obstacle boxes ((name, centre (3,), full size (3,)), ...): geoms of their own
    #: names (``obstacle_2``, ...), beside ``obstacle``
    extra_obstacles: tuple = ()


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


def _quat_wxyz(R: np.ndarray) -> str:
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return _fmt([w, x, y, z])


#: Collision classes. Arm geoms (group 1, the group occlusion rays look at) collide with
#: the environment and with each other; environment geoms (group 0) only with the arm.
#: (MuJoCo: two geoms collide when ``contype1 & conaffinity2 or contype2 & conaffinity1``.)
_ARM_CLASS = 'contype="1" conaffinity="3" group="1"'
_ENV_CLASS = 'contype="2" conaffinity="1" group="0"'


def _capsule(name: str, p0: np.ndarray, p1: np.ndarray, radius: float, extra: str = "") -> str:
    if np.linalg.norm(np.asarray(p1) - np.asarray(p0)) < 1e-6:
        return f'<geom name="{name}" type="sphere" size="{radius:.9g}" pos="{_fmt(p0)}" {extra}/>'
    return f'<geom name="{name}" type="capsule" size="{radius:.9g}" fromto="{_fmt(p0)} {_fmt(p1)}" {extra}/>'


def build_mjcf(scene: SceneGeometry, *, self_collision_excludes: tuple[tuple[int, int], ...] | None = None) -> str:
    """The MuJoCo model (MJCF text) of the Mico on its table with plate, morsels, obstacle, head.

    Bodies ``link_1`` .. ``link_6`` carry hinge joints ``joint_1`` .. ``joint_6`` whose
    ``qpos`` are Kinova angles. Sites: ``frame_0`` .. ``frame_6`` (DH frames; ``frame_6`` is
    the end effector), ``fork_tip`` (tool frame, z along the fork) and ``kp_joint_2`` ..
    ``kp_joint_6`` (actuator centres, the joints as one sees them). Links are capsules
    between actuator centres (radii 3-4.5 cm, the Mico's tubes). Collision groups:
    arm geoms collide with the environment (table, plate, obstacle, base) and with each
    other, except neighbours (MuJoCo's parent-child filter) and the pairs that overlap by
    construction (:func:`structural_self_contacts`, or ``self_collision_excludes``: 1-based
    link pairs). Morsels are mocap bodies with non-colliding geoms: the fork is meant to reach them.
    """
    # Body i (1-based) sits at DH frame i-1 rotated by the joint offset; its joint turns
    # about its z axis with the DH sign, so body i's frame is DH frame i-1 turned by
    # theta_i, and DH frame i is the fixed transform Tz(d) Tx(a) Rx(alpha) inside it.
    fixed = [dh_transform(*DH_TABLE[i, :3][[0, 1, 2]], 0.0) for i in range(N_JOINTS)]
    # Actuator centres (Kinova's DH note: D3 elbow -> actuator 4, D4 actuator 4 -> 5, D5
    # actuator 5 -> 6, D6 actuator 6 -> hand centre), each in the body that carries it.
    # Actuator k+1 lies on joint k+1's axis: actuator 4 at -D3 along z3 (body 4 frame),
    # actuator 5 at -k*D4 along z4 (body 5), actuator 6 at -k*D5 along z5 (body 6).
    a4_b4 = np.array([0.0, 0.0, -D3])
    a5_b5 = np.array([0.0, 0.0, -_K * D4])
    a6_b6 = np.array([0.0, 0.0, -_K * D5])

    def in_parent(fix: np.ndarray, p: np.ndarray) -> np.ndarray:
        # A point given in body i+1's frame at theta = offset-free zero, seen from body i:
        # body i+1 = fixed_i * Rz(theta); points on body i+1's z axis do not depend on theta.
        return (fix @ np.append(p, 1.0))[:3]

    cls = f'{_ARM_CLASS} rgba="0.25 0.25 0.3 1"'
    segments = {
        # body: list of (name, start, end, radius) in the body's frame
        1: [("link_1", np.zeros(3), np.array([0.0, 0.0, D1]), 0.045)],
        2: [("link_2", np.zeros(3), fixed[1][:3, 3], 0.040)],
        3: [("link_3", np.zeros(3), in_parent(fixed[2], a4_b4), 0.035)],
        4: [("link_4", a4_b4, in_parent(fixed[3], a5_b5), 0.030)],
        5: [("link_5", a5_b5, in_parent(fixed[4], a6_b6), 0.030)],
        6: [("link_6", a6_b6, fixed[5][:3, 3], 0.032)],
    }
    keypoint_sites = {
        1: ("kp_joint_2", np.array([0.0, 0.0, D1])),
        2: ("kp_joint_3", fixed[1][:3, 3]),
        4: ("kp_joint_4", a4_b4),
        5: ("kp_joint_5", a5_b5),
        6: ("kp_joint_6", a6_b6),
    }
    bodies_open: list[str] = []
    parent_fixed = np.eye(4)
    for i in range(N_JOINTS):
        offset, sign = DH_TABLE[i, 3], DH_TABLE[i, 4]
        body_T = parent_fixed @ dh_transform(0.0, 0.0, 0.0, offset)
        lo, hi = JOINT_LIMITS_RAD[i]
        rng = f'limited="true" range="{lo:.9g} {hi:.9g}"' if np.isfinite(lo) else 'limited="false"'
        geoms = "".join(_capsule(nm, p0, p1, r, cls) for nm, p0, p1, r in segments[i + 1])
        sites = ""
        if i + 1 < N_JOINTS:
            sites += f'<site name="frame_{i + 1}" pos="{_fmt(fixed[i][:3, 3])}" quat="{_quat_wxyz(fixed[i][:3, :3])}" size="0.01" rgba="1 0 0 0"/>'
        if i + 1 in keypoint_sites:
            nm, p = keypoint_sites[i + 1]
            sites += f'<site name="{nm}" pos="{_fmt(p)}" size="0.01" rgba="0 0 1 0"/>'
        bodies_open.append(
            f'<body name="link_{i + 1}" pos="{_fmt(body_T[:3, 3])}" quat="{_quat_wxyz(body_T[:3, :3])}">'
            f'<joint name="{JOINT_NAMES[i]}" type="hinge" axis="0 0 {sign:.0f}" {rng}/>' + sites + geoms
        )
        parent_fixed = fixed[i]
    # The hand and fork live in body 6; the end-effector frame is DH frame 6 (= fixed[5]).
    ee = fixed[5]
    tip = ee @ fork_tip_in_ee()
    hand = (
        f'<site name="frame_6" pos="{_fmt(ee[:3, 3])}" quat="{_quat_wxyz(ee[:3, :3])}" size="0.01" rgba="0 1 0 0"/>'
        f'<site name="fork_tip" pos="{_fmt(tip[:3, 3])}" quat="{_quat_wxyz(tip[:3, :3])}" size="0.005" rgba="1 1 0 1"/>'
    )
    # Hand: a capsule around the hand centre, along the hand axis; the fork: a thin
    # capsule from the hand to 1 cm before the tip, then the tines.
    hc = ee[:3, 3]
    hand_axis = ee[:3, 2]
    tip_pos = tip[:3, 3]
    fork_dir = (tip_pos - hc) / np.linalg.norm(tip_pos - hc)
    hand += _capsule("hand", hc - 0.03 * hand_axis, hc + 0.03 * hand_axis, 0.040, f'{_ARM_CLASS} rgba="0.3 0.3 0.35 1"')
    hand += _capsule("fork", hc + 0.045 * fork_dir, tip_pos - 0.01 * fork_dir, 0.006, f'{_ARM_CLASS} rgba="0.8 0.8 0.85 1"')
    # The tines' capsule ends one radius short of the tip, so its surface ends at the tip.
    hand += _capsule(
        "tines", tip_pos - 0.01 * fork_dir, tip_pos - 0.004 * fork_dir, 0.004, f'{_ARM_CLASS} rgba="0.8 0.8 0.85 1"'
    )
    arm = "".join(bodies_open) + hand + "</body>" * N_JOINTS

    tx, ty, tz = scene.table_size_m
    cx, cy = scene.table_center_xy_m
    env = _ENV_CLASS
    world = [
        f'<geom name="table" type="box" size="{tx / 2:.9g} {ty / 2:.9g} {tz / 2:.9g}" '
        f'pos="{cx:.9g} {cy:.9g} {-tz / 2:.9g}" {env} rgba="0.6 0.45 0.3 1"/>',
        f'<geom name="plate" type="cylinder" size="{scene.plate_radius_m:.9g} {scene.plate_height_m / 2:.9g}" '
        f'pos="{_fmt(np.asarray(scene.plate_center_m) + [0, 0, scene.plate_height_m / 2])}" {env} rgba="0.95 0.95 0.95 1"/>',
        '<site name="frame_0" pos="0 0 0" size="0.01" rgba="1 0 0 0"/>',
        # Joint 1's actuator ring is the top of the base, 15.5 cm above the mounting plate.
        f'<site name="kp_joint_1" pos="0 0 {BASE_HEIGHT_M:.9g}" size="0.01" rgba="0 0 1 0"/>',
        f'<geom name="base" type="cylinder" size="0.05 {BASE_HEIGHT_M / 2:.9g}" pos="0 0 {BASE_HEIGHT_M / 2:.9g}" {_ENV_CLASS} rgba="0.2 0.2 0.25 1"/>',
    ]
    if scene.obstacle_center_m is not None:
        sx, sy, sz = scene.obstacle_size_m
        world.append(
            f'<geom name="obstacle" type="box" size="{sx / 2:.9g} {sy / 2:.9g} {sz / 2:.9g}" '
            f'pos="{_fmt(scene.obstacle_center_m)}" {env} rgba="0.8 0.2 0.2 1"/>'
        )
    for name, centre, size in scene.extra_obstacles:
        sx, sy, sz = size
        world.append(
            f'<geom name="{name}" type="box" size="{sx / 2:.9g} {sy / 2:.9g} {sz / 2:.9g}" '
            f'pos="{_fmt(centre)}" {env} rgba="0.8 0.2 0.2 1"/>'
        )
    # The user's head: visual only (the arm should never get there in this task).
    eyes = np.asarray(scene.head_position_m, dtype=np.float64)
    head_centre = eyes + [0, 0, 0.02]
    if scene.head_rotation is not None and scene.camera_fovy_deg is not None:
        R = np.asarray(scene.head_rotation, dtype=np.float64)
        head_centre = eyes - 0.1 * R[:, 2] + [0, 0, 0.02]
        # MuJoCo cameras look along their -z with y up: x = our right, y = our up (-down).
        world.append(
            f'<camera name="head" mode="fixed" pos="{_fmt(eyes)}" xyaxes="{_fmt(R[:, 0])} {_fmt(-R[:, 1])}" '
            f'fovy="{scene.camera_fovy_deg:.9g}"/>'
        )
    world.append(
        f'<geom name="head" type="sphere" size="0.09" pos="{_fmt(head_centre)}" '
        'contype="0" conaffinity="0" group="3" rgba="0.9 0.75 0.6 0.5"/>'
    )
    morsels = "".join(
        f'<body name="morsel_{j}" mocap="true" pos="{_fmt(p)}">'
        f'<geom name="morsel_{j}" type="sphere" size="{scene.morsel_radius_m:.9g}" contype="0" conaffinity="0" group="2" rgba="0.9 0.6 0.1 1"/>'
        "</body>"
        for j, p in enumerate(scene.morsel_positions_m)
    )
    # Link 1 turns in place on the base, which stands on the table: never a contact.
    # Links that overlap in every configuration (joint housings) are structural, not collisions.
    pairs = structural_self_contacts() if self_collision_excludes is None else self_collision_excludes
    excludes = '<exclude body1="world" body2="link_1"/>' + "".join(
        f'<exclude body1="link_{a}" body2="link_{b}"/>' for a, b in pairs
    )
    return (
        '<mujoco model="mico_eating">'
        '<compiler angle="radian" autolimits="true"/>'
        '<option timestep="0.01" gravity="0 0 0"/>'
        f"<worldbody>{''.join(world)}{arm}{morsels}</worldbody>"
        f"<contact>{excludes}</contact>"
        "</mujoco>"
    )


# ---------------------------------------------------------------------------- IK
_TIP_IN_EE = None


def _tip_in_ee() -> np.ndarray:
    global _TIP_IN_EE
    if _TIP_IN_EE is None:
        _TIP_IN_EE = fork_tip_in_ee()
    return _TIP_IN_EE


def tool_jacobian_fk(q_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fork-tip transform and its geometric Jacobian from the DH chain (no MuJoCo).

    Column ``i`` is ``sign_i * [z_{i-1} x (p - o_{i-1}); z_{i-1}]``: the fork tip's linear
    and angular velocity (base frame) per unit Kinova joint rate.

    Returns
    -------
    (T (4, 4) tool pose, J (6, 6)).
    """
    frames = forward_kinematics(q_rad)
    T = frames[-1] @ _tip_in_ee()
    p = T[:3, 3]
    J = np.zeros((6, N_JOINTS))
    for i in range(N_JOINTS):
        z = frames[i][:3, 2] * DH_TABLE[i, 4]
        J[:3, i] = np.cross(z, p - frames[i][:3, 3])
        J[3:, i] = z
    return T, J


def _rot_error(R_target: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Rotation vector (base frame) taking R to R_target."""
    return Rotation.from_matrix(R_target @ R.T).as_rotvec()


def solve_ik(
    target_pos_m: np.ndarray,
    target_rot: Rotation | None,
    q0_rad: np.ndarray,
    *,
    max_iter: int = 300,
    tol_m: float = 1e-4,
    tol_rad: float = 1e-3,
    damping: float = 0.02,
) -> tuple[np.ndarray, bool]:
    """Joint angles putting the fork tip at a pose, by damped least squares from ``q0_rad``.

    Joint limits (joints 2 and 3) are respected by clipping each iterate.

    Parameters
    ----------
    target_pos_m: (3,) fork-tip position, base frame, m.
    target_rot: tool orientation, or ``None`` for position only.
    q0_rad: (6,) start guess, Kinova angles.

    Returns
    -------
    (q_rad (6,), converged).
    """
    q = np.array(q0_rad, dtype=np.float64)
    lo, hi = JOINT_LIMITS_RAD[:, 0], JOINT_LIMITS_RAD[:, 1]
    target = np.asarray(target_pos_m, dtype=np.float64)
    R_t = None if target_rot is None else target_rot.as_matrix()
    for _ in range(max_iter):
        T, J = tool_jacobian_fk(q)
        e_p = target - T[:3, 3]
        e_r = np.zeros(3) if R_t is None else _rot_error(R_t, T[:3, :3])
        if np.linalg.norm(e_p) < tol_m and np.linalg.norm(e_r) < tol_rad:
            return q, True
        if R_t is None:
            J, err = J[:3], e_p
        else:
            err = np.concatenate([e_p, e_r])
        step = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(len(err)), err)
        # Limit the step so the linearisation holds.
        n = np.linalg.norm(step)
        if n > 0.3:
            step *= 0.3 / n
        q = np.clip(q + step, lo + 1e-6, hi - 1e-6)
    return q, False


@functools.lru_cache(maxsize=1)
def structural_self_contacts(n_samples: int = 300, share: float = 0.3) -> tuple[tuple[int, int], ...]:
    """Pairs of non-adjacent links (1-based) whose capsules touch in many configurations.

    Such pairs meet inside a joint housing on the real arm, so their contact is not a
    collision. Found once by sampling joint angles uniformly within the limits (fixed
    seed) on an arm-only model; a pair counts when it touches in more than ``share`` of
    the samples.
    """
    import mujoco  # local: the kinematics above need no MuJoCo

    scene = SceneGeometry(
        table_size_m=(0.1, 0.1, 0.01), table_center_xy_m=(5.0, 5.0), plate_center_m=(5.0, 5.0, 0.0),
        plate_radius_m=0.01, plate_height_m=0.01, morsel_radius_m=0.01,
        morsel_positions_m=((5.0, 5.0, 0.1),) * 3, obstacle_center_m=None, obstacle_size_m=None,
        head_position_m=(5.0, 5.0, 1.0),
    )
    model = mujoco.MjModel.from_xml_string(build_mjcf(scene, self_collision_excludes=()))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(12345)
    lo = np.where(np.isfinite(JOINT_LIMITS_RAD[:, 0]), JOINT_LIMITS_RAD[:, 0], 0.0)
    hi = np.where(np.isfinite(JOINT_LIMITS_RAD[:, 1]), JOINT_LIMITS_RAD[:, 1], 2 * np.pi)
    counts: dict[tuple[int, int], int] = {}
    body_link = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"link_{i}"): i for i in range(1, N_JOINTS + 1)}
    for _ in range(n_samples):
        data.qpos[:N_JOINTS] = rng.uniform(lo, hi)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        seen = set()
        for i in range(data.ncon):
            c = data.contact[i]
            b1 = body_link.get(int(model.geom_bodyid[c.geom1]))
            b2 = body_link.get(int(model.geom_bodyid[c.geom2]))
            if b1 is not None and b2 is not None and c.dist < 0:
                seen.add((min(b1, b2), max(b1, b2)))
        for pair in seen:
            counts[pair] = counts.get(pair, 0) + 1
    return tuple(sorted(p for p, c in counts.items() if c > share * n_samples))
