"""The simulated eating world: the Mico arm, table, plate, morsels, obstacle and the user's head camera.

:class:`EatingWorld` consumes end-effector twists (from the modal joystick, possibly
blended by assistance) and produces the robot state, collision and "stuck" flags, goal
errors and the scene keypoints as the user's world camera sees them.

Simulation is kinematic: a twist becomes joint velocities by damped least squares
(:mod:`gazeassist.sim.control`), which are integrated over the step. The Mico's own
velocity controller tracks joint velocities, so this is what the arm does (minus its
acceleration limits), and it is stable and fast: one step is a handful of MuJoCo
position-stage calls (kinematics, com positions, collision) and a 6x6 solve.

Collisions: a step whose new configuration penetrates the table, the plate, the obstacle
or another part of the arm deeper than the configuration before is not taken (the arm
stops at the surface, as the real arm's collision stop would); the step reports
``collision`` and what it hit. A step is ``stuck`` when a non-zero command makes less
than half of the commanded progress: blocked by a contact, a joint held at its position
limit, or the command lying (nearly) in the directions a singular arm cannot move in.
``stuck_joint`` names the joint responsible (a keypoint name, see :attr:`StepInfo`).

Keypoints (:meth:`EatingWorld.keypoints_image`) are seen by the user's world camera when
they are in the image and the line of sight meets their own part (:data:`KEYPOINT_PARTS`:
the link capsules at a joint, the hand, the tines, a morsel, the obstacle) before any other
part of the arm: one batch of MuJoCo ray casts per frame decides it.

Frames: robot base frame, metres, z up; the table top is at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import GazeassistError
from gazeassist.base.goals import Goal, GoalSet
from gazeassist.base.obstacles import ArmSamples, BoxObstacle
from gazeassist.sim import mico
from gazeassist.sim.control import DLSController, DLSResult
from gazeassist.sim.scenario import Scenario
from gazeassist.sim.scene_camera import HeadCamera

#: A goal counts as reached within this distance (Javdani's value), m.
GOAL_TOLERANCE_M = 0.01
#: ... and this angle, rad.
GOAL_TOLERANCE_RAD = np.pi / 48
#: Commands whose gain-weighted norm is below this share of full deflection are "no command".
_MIN_COMMAND = 0.05
#: A step is stuck when less than this share of the commanded motion is realised.
_STUCK_PROGRESS = 0.5
#: Penetration increase (m) tolerated before a step counts as driving into a contact.
_PENETRATION_SLACK_M = 1e-5
#: Arm sample points along each link capsule are at most this far apart, m.
_ARM_SAMPLE_SPACING_M = 0.02
#: Within this much of a precarious obstacle's hidden margin the exact (MuJoCo) clearance
#: replaces the sampled one: sampling a capsule can overestimate its clearance by a few mm.
_EXACT_CLEARANCE_BAND_M = 0.03
#: A hit this close before a point still counts as reaching it (points on a surface), m.
_SURFACE_EPS_M = 1e-3
#: The part of the scene each keypoint belongs to: the geoms whose volume holds it (an
#: actuator centre lies where the two link capsules meeting at that joint end; the hand
#: centre inside the hand and the end of link 6; the tip on the tines' end). A keypoint
#: is seen when the line of sight from the camera meets its own part before any other
#: part of the arm: its own part never hides it, whatever the viewing angle.
KEYPOINT_PARTS: dict[str, tuple[str, ...]] = {
    "joint_1": ("link_1",),
    "joint_2": ("link_1", "link_2"),
    "joint_3": ("link_2", "link_3"),
    "joint_4": ("link_3", "link_4"),
    "joint_5": ("link_4", "link_5"),
    "joint_6": ("link_5", "link_6"),
    "end_effector": ("link_6", "hand"),
    "fork_tip": ("tines",),
    "morsel_0": ("morsel_0",),
    "morsel_1": ("morsel_1",),
    "morsel_2": ("morsel_2",),
    "obstacle": ("obstacle",),
}


def keypoint_parts(name: str) -> tuple[str, ...]:
    """The geoms of a keypoint's own part (:data:`KEYPOINT_PARTS`; a further obstacle box
    ``obstacle_k`` is its own geom of the same name); ``()`` for an unknown name."""
    if name in KEYPOINT_PARTS:
        return KEYPOINT_PARTS[name]
    return (name,) if name.startswith("obstacle_") else ()


@dataclass(frozen=True)
class StepInfo:
    """What happened in one :meth:`EatingWorld.step`.

    Attributes
    ----------
    collision: the commanded motion ran into something (the step was not taken).
    contact_with: names of what the arm touched: ``table``, ``plate``, ``obstacle``, or
        ``self`` for arm-arm contact; sorted, no duplicates.
    stuck: a non-zero command achieved less than half of the commanded progress.
    stuck_joint: keypoint name of the responsible joint when stuck: ``joint_k`` for a joint
        held at its limit, the joint nearest to the (deepest) contact, or the joint whose
        motion would most relieve a singularity; ``end_effector`` when the contact is
        nearest the hand or the fork; ``None`` when not stuck.
    manipulability: Yoshikawa manipulability ``sqrt(det(J J^T))`` at the start of the step.
    joint_limited: names of joints clamped at a position limit this step.
    progress: share of the commanded (gain-weighted) twist realised; ``nan`` for no command.
    """

    collision: bool
    contact_with: tuple[str, ...]
    stuck: bool
    stuck_joint: str | None
    manipulability: float
    joint_limited: tuple[str, ...]
    progress: float = float("nan")


#: Weights that make a twist's norm "share of full joystick deflection".
_GAIN_WEIGHTS = np.array([1 / 0.2] * 3 + [1 / 0.4] * 3)


class EatingWorld:
    """The simulated eating task (seed Sec. 3.2.2).

    Parameters
    ----------
    scenario: scene description (:func:`gazeassist.sim.scenario.load_scenario`).
    seed: draws the morsel positions (when the scenario randomises them) and the head sway.

    Raises
    ------
    GazeassistError
        The scenario's start pose collides with the scene.
    """

    def __init__(self, scenario: Scenario, *, seed: int = 0) -> None:
        self.scenario = scenario
        self.camera: CameraModel = CameraModel(
            scenario.camera_width_px, scenario.camera_height_px, scenario.camera_K, scenario.camera_dist
        )
        self._head = HeadCamera(
            self.camera,
            scenario.head_position_m,
            scenario.head_look_at_m,
            sway_m=scenario.head_sway_m,
            sway_deg=scenario.head_sway_deg,
            sway_timescale_s=scenario.head_sway_timescale_s,
            seed=seed,
            turn_rate_hz=scenario.head_turn_rate_hz,
        )
        geometry = mico.SceneGeometry(
            table_size_m=tuple(scenario.table_size_m),
            table_center_xy_m=tuple(scenario.table_center_xy_m),
            plate_center_m=tuple(scenario.plate_center_m),
            plate_radius_m=scenario.plate_radius_m,
            plate_height_m=scenario.plate_height_m,
            morsel_radius_m=scenario.morsel_radius_m,
            morsel_positions_m=tuple(tuple(p) for p in scenario.morsel_nominal_m),
            obstacle_center_m=None if scenario.obstacle_center_m is None else tuple(scenario.obstacle_center_m),
            obstacle_size_m=None if scenario.obstacle_size_m is None else tuple(scenario.obstacle_size_m),
            extra_obstacles=tuple((b.name, tuple(b.center_m), tuple(b.size_m)) for b in scenario.extra_obstacles),
            head_position_m=tuple(scenario.head_position_m),
            head_rotation=tuple(map(tuple, self._head.nominal_rotation.as_matrix())),
            camera_fovy_deg=float(np.rad2deg(2 * np.arctan(scenario.camera_height_px / 2 / scenario.camera_K[1, 1]))),
        )
        #: The MJCF text of this world (write it to a file to inspect it in MuJoCo's viewer).
        self.mjcf: str = mico.build_mjcf(geometry)
        self.model = mujoco.MjModel.from_xml_string(self.mjcf)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._site_tip = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "fork_tip")
        self._site_ee = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "frame_6")
        self._site_kp = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"kp_joint_{i}") for i in range(1, 7)]
        self._link_bodies = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link_{i}") for i in range(1, 7)]
        self._body_to_joint = {b: i for i, b in enumerate(self._link_bodies)}
        self._arm_geoms = np.array([m.geom_bodyid[g] in self._body_to_joint for g in range(m.ngeom)])
        self._geom_names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}" for g in range(m.ngeom)]
        self._mocap = [int(m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"morsel_{j}")]) for j in range(3)]
        # Ray casts for occlusion only see the arm (geom group 1).
        self._arm_group = np.array([0, 1, 0, 0, 0, 0], dtype=np.uint8)
        # Keypoints on the arm, in keypoint order, as sites MuJoCo moves with the links.
        self._kp_sites = np.array([*self._site_kp, self._site_ee, self._site_tip])
        # Each keypoint's own part (KEYPOINT_PARTS): the arm geoms that may not hide it,
        # as a row of a (keypoint, geom) mask, and for points off the arm (morsels, the
        # obstacle) the geom whose surface the line of sight must reach first.
        names = self._all_keypoint_names()
        self._own = np.zeros((len(names) + 1, m.ngeom), dtype=bool)  # last row: no part
        self._own_entry_geom = np.full(len(names) + 1, -1)
        for k, name in enumerate(names):
            for g_name in keypoint_parts(name):
                g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g_name)
                if g < 0:  # pragma: no cover - the MJCF and the table above go together
                    raise RuntimeError(f"keypoint part '{g_name}' of '{name}' is not in the model")
                if self._arm_geoms[g]:
                    self._own[k, g] = True
                else:
                    self._own_entry_geom[k] = g
        self._part_index = {name: k for k, name in enumerate(names)}
        self._kp_rows = np.arange(len(names))
        self._kp_name_list = names
        self.controller = DLSController(mico.JOINT_LIMITS_RAD, mico.JOINT_VEL_LIMITS_RAD_S)
        self._goal_rotation = scenario.goal_rotation()
        self._goal_rotation_inv = self._goal_rotation.inv()
        # per morsel: the same unless the scenario gives per-morsel heading offsets
        self._goal_rotations = [scenario.goal_rotation(j) for j in range(3)]
        self._goal_rotations_inv = [r.inv() for r in self._goal_rotations]
        # One buffer; its row blocks are C-contiguous views MuJoCo writes into.
        self._jac = np.zeros((6, m.nv))
        self._jacp = self._jac[:3]
        self._jacr = self._jac[3:]
        self.morsel_names: list[str] = [f"morsel_{j}" for j in range(3)]
        self._seed = int(seed)
        self._morsels = scenario.morsel_nominal_m.copy()
        self._setup_arm_samples()
        #: every obstacle box of the scene (name, centre, size, kind, hidden margin), first = ``obstacle``
        self._boxes = scenario.obstacles
        #: the robot's model of each box (no kind, no margin), built once: the scene does not move
        self._box_models = [BoxObstacle(b.name, np.array(b.center_m), np.array(b.size_m)) for b in self._boxes]
        self.reset(seed)
        contacts = self._contacts()
        if contacts[0]:
            raise GazeassistError(
                f"the start pose touches {', '.join(contacts[1])}",
                file=scenario.source,
                column="robot.start_q_deg",
            )
        if self.knocked_over:
            name = next(n for n, k in self.knocked_over_by.items() if k)
            i = self.obstacle_names.index(name)
            raise GazeassistError(
                f"the start pose passes within the precarious obstacle{'' if i == 0 else ' ' + name}'s hidden margin "
                f"({self._boxes[i].hidden_margin_m:g} m; clearance {self.min_obstacle_clearances_m[name]:.3f} m)",
                file=scenario.source,
                column="obstacle.hidden_margin_m" if not scenario.extra_obstacles else f"obstacles[{i}].hidden_margin_m",
            )

    # ------------------------------------------------------------------ state
    def reset(self, seed: int | None = None) -> None:
        """Back to the start pose at t = 0; with a ``seed``, draw new morsel positions and head sway."""
        if seed is not None:
            self._seed = int(seed)
            self._head.reseed(self._seed)
            self._morsels = self._draw_morsels(self._seed)
            for j, mid in enumerate(self._mocap):
                self.data.mocap_pos[mid] = self._morsels[j]
        # keypoints that do not move with the arm: the morsels, then the obstacle
        fixed = [self._morsels] + [np.asarray(b.center_m, dtype=np.float64)[None] for b in self._boxes]
        self._fixed_keypoints = np.concatenate(fixed)
        self.time_s = 0.0
        self.data.qpos[:] = self.scenario.start_q_rad
        self.data.qvel[:] = 0.0
        self._update_kinematics()
        self._last_qdot = np.zeros(6)
        self._depth = self._contacts()[2]  # penetration of the current configuration, m
        #: a precarious obstacle was knocked over (contact or within its hidden margin); any box
        self.knocked_over = False
        #: time of the (first) knock-over, s (``None`` while standing)
        self.knockover_time_s: float | None = None
        #: smallest arm-obstacle clearance since the reset, m, over every box (inf without an obstacle)
        self.min_obstacle_clearance_m = float("inf")
        #: per box (name): knocked over, time of the knock-over (s), smallest clearance since the reset (m)
        self.knocked_over_by: dict[str, bool] = {b.name: False for b in self._boxes}
        self.knockover_times_s: dict[str, float | None] = {b.name: None for b in self._boxes}
        self.min_obstacle_clearances_m: dict[str, float] = {b.name: float("inf") for b in self._boxes}
        self._track_obstacle()

    @property
    def seed(self) -> int:
        return self._seed

    def _draw_morsels(self, seed: int) -> np.ndarray:
        sc = self.scenario
        if not sc.randomize_morsels or sc.placement_radius_m <= 0:
            return sc.morsel_nominal_m.copy()
        rng = np.random.default_rng([seed, 0x5EED])
        z = sc.morsel_nominal_m[0, 2]
        centre = sc.plate_center_m[:2]
        for _ in range(1000):
            r = sc.placement_radius_m * np.sqrt(rng.uniform(size=3))
            a = rng.uniform(0, 2 * np.pi, size=3)
            xy = centre + np.column_stack([r * np.cos(a), r * np.sin(a)])
            d = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(3)
            if d.min() >= sc.min_separation_m:
                return np.column_stack([xy, np.full(3, z)])
        raise GazeassistError(  # pragma: no cover - the scenario check makes this unreachable
            "could not place 3 morsels apart", file=sc.source, column="morsels.min_separation_m"
        )

    def _update_kinematics(self) -> None:
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)
        # Everything derived from the configuration (rotations, manipulability) is cached
        # until the arm moves: a trial asks for them many times per step, and the arm
        # stands still for much of a trial.
        self._derived: dict = {}

    @property
    def q_rad(self) -> np.ndarray:
        """(6,) joint angles (Kinova convention), rad."""
        return self.data.qpos[:6].copy()

    def set_q(self, q_rad: np.ndarray) -> None:
        """Put the arm in a configuration (tests, scenario setup). Time is unchanged."""
        self.data.qpos[:6] = np.asarray(q_rad, dtype=np.float64)
        self._update_kinematics()
        self._depth = self._contacts()[2]

    @property
    def morsel_positions_m(self) -> np.ndarray:
        """(3, 3) morsel centres of this trial, m."""
        return self._morsels.copy()

    def jacobian(self) -> np.ndarray:
        """(6, 6) fork-tip Jacobian (linear rows, then angular), base frame, from MuJoCo."""
        mujoco.mj_jacSite(self.model, self.data, self._jacp, self._jacr, self._site_tip)
        return self._jac[:, :6].copy()

    # ------------------------------------------------------------------ contacts
    def _contacts(self) -> tuple[bool, tuple[str, ...], float, set[int]]:
        """Run collision detection at the current configuration.

        Returns (any contact, sorted names of what the arm touches, total penetration m,
        {index of the joint nearest the deepest contact; 6 = hand/fork}).
        """
        m, d = self.model, self.data
        mujoco.mj_collision(m, d)
        n = d.ncon
        if n == 0:
            return False, (), 0.0, set()
        names: set[str] = set()
        deepest = 0.0
        where: np.ndarray | None = None
        depth = 0.0
        for i in range(n):
            c = d.contact[i]
            if c.dist >= 0:
                continue
            g1, g2 = int(c.geom1), int(c.geom2)
            a1, a2 = self._arm_geoms[g1], self._arm_geoms[g2]
            if a1 and a2:
                names.add("self")
            else:
                other = g2 if a1 else g1
                names.add(self._geom_names[other])
            depth += -float(c.dist)
            if -c.dist >= deepest:
                deepest = -float(c.dist)
                where = np.array(c.pos)
        # The part of the arm that is blocked: the joint keypoint (or the hand) nearest to
        # the deepest contact, which is where a person looks when the arm hits something.
        joints: set[int] = set()
        if where is not None:
            kp = np.array([d.site_xpos[s] for s in self._site_kp] + [d.site_xpos[self._site_ee], d.site_xpos[self._site_tip]])
            k = int(np.argmin(np.linalg.norm(kp - where, axis=1)))
            joints.add(min(k, 6))
        return bool(names), tuple(sorted(names)), depth, joints

    def clearance(self, target: str = "obstacle", *, max_m: float = 1.0) -> tuple[float, str | None]:
        """Smallest distance between the arm and a scene object, and the arm keypoint nearest to it.

        Parameters
        ----------
        target: ``obstacle`` (or another box's name, ``obstacle_2`` ...), ``table`` or ``plate``.
        max_m: distances beyond this are reported as ``max_m``.

        Returns
        -------
        (distance m (negative when penetrating), name of the keypoint nearest the closest
        point: ``joint_k``, ``end_effector`` or ``fork_tip``; ``None`` beyond ``max_m``).
        ``(inf, None)`` when the scenario has no such object.
        """
        m, d = self.model, self.data
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, target)
        known = ("obstacle", "table", "plate", *self.obstacle_names)
        if gid < 0 or target not in known:
            if target in known:
                return float("inf"), None
            raise KeyError(f"clearance target must be {', '.join(dict.fromkeys(known))}, got '{target}'")
        best, where = float(max_m), None
        fromto = np.zeros(6)
        # Link 1 stands on the table by construction (its contacts are excluded too).
        for g in np.flatnonzero(self._arm_geoms & (m.geom_bodyid != self._link_bodies[0])):
            dist = mujoco.mj_geomDistance(m, d, int(g), gid, max_m, fromto)
            if dist < best:
                best, where = float(dist), fromto[:3].copy()
        if where is None:
            return best, None
        names = [*mico.JOINT_NAMES, "end_effector", "fork_tip"]
        kp = np.array([d.site_xpos[s] for s in self._site_kp] + [d.site_xpos[self._site_ee], d.site_xpos[self._site_tip]])
        return best, names[int(np.argmin(np.linalg.norm(kp - where, axis=1)))]

    # ------------------------------------------------------------------ obstacle
    @property
    def obstacle_kind(self) -> str | None:
        """The first box's ``safe``, ``precarious`` or ``None`` (no obstacle). Known to the simulated user, not to assistance."""
        return self.scenario.obstacle_kind

    @property
    def obstacle_hidden_margin_m(self) -> float:
        """The first box's knock-over clearance, m (0 when safe). Hidden from assistance."""
        return float(self.scenario.obstacle_hidden_margin_m) if self.scenario.has_obstacle else 0.0

    @property
    def obstacle_names(self) -> list[str]:
        """Names of every obstacle box (keypoints and geoms): ``obstacle``, ``obstacle_2``, ...; empty without one."""
        return [b.name for b in self._boxes]

    @property
    def obstacle_kinds(self) -> dict[str, str]:
        """Each box's kind (name -> ``safe`` / ``precarious``). Known to the simulated user, not to assistance."""
        return {b.name: b.kind for b in self._boxes}

    @property
    def obstacle_hidden_margins_m(self) -> dict[str, float]:
        """Each box's knock-over clearance, m (0 when safe). Hidden from assistance."""
        return {b.name: float(b.hidden_margin_m) for b in self._boxes}

    def obstacle_model(self) -> BoxObstacle | None:
        """What the robot knows about the (first) obstacle: its box (no kind, no hidden margin)."""
        return self._box_models[0] if self._box_models else None

    def obstacle_models(self) -> list[BoxObstacle]:
        """What the robot knows about every obstacle: their boxes (no kind, no hidden margin), in :attr:`obstacle_names` order."""
        return list(self._box_models)

    def _setup_arm_samples(self) -> None:
        """Sample points along every arm capsule (not link 1, which stands on the table):
        the arm as :class:`ArmSamples` for clearance costs. Points are fixed fractions of
        each capsule's axis, so they follow the links."""
        m = self.model
        geoms, fracs, radii = [], [], []
        for g in np.flatnonzero(self._arm_geoms & (m.geom_bodyid != self._link_bodies[0])):
            radius, half = float(m.geom_size[g][0]), float(m.geom_size[g][1])
            if int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_SPHERE):
                half = 0.0
            n = max(2, int(np.ceil(2 * half / _ARM_SAMPLE_SPACING_M)) + 1)
            for f in np.linspace(-1.0, 1.0, n):
                geoms.append(int(g))
                fracs.append(f * half)
                radii.append(radius)
        self._sample_geoms = np.array(geoms)
        self._sample_offsets = np.array(fracs)
        self._sample_radii = np.array(radii)
        self._sample_bodies = m.geom_bodyid[self._sample_geoms]

    def arm_samples(self) -> ArmSamples:
        """The arm as points along its link capsules with their radii (no Jacobians), base frame."""
        d = self.data
        centres = d.geom_xpos[self._sample_geoms]
        axes = d.geom_xmat[self._sample_geoms].reshape(-1, 3, 3)[:, :, 2]
        return ArmSamples(centres + axes * self._sample_offsets[:, None], self._sample_radii.copy())

    def arm_sample_with_jacobian(self, index: int) -> ArmSamples:
        """One arm sample (:meth:`arm_samples` index) with its joint Jacobian and the fork tip's."""
        samples = self.arm_samples()
        p = samples.points_m[index]
        jacp = np.zeros((3, self.model.nv))
        mujoco.mj_jac(self.model, self.data, jacp, None, p, int(self._sample_bodies[index]))
        return ArmSamples(p[None], samples.radii_m[index:index + 1], jacp[None, :, :6], self.jacobian())

    def obstacle_clearance(self, name: str = "obstacle") -> float:
        """Arm-obstacle clearance (m) from the arm samples and box ``name`` (inf without that box)."""
        return self.obstacle_nearest(name)[0]

    def obstacle_clearances(self) -> dict[str, float]:
        """Every box's arm clearance (name -> m), from one set of arm samples."""
        return {n: v[0] for n, v in self.obstacles_nearest().items()}

    def obstacle_nearest(self, name: str = "obstacle") -> tuple[float, np.ndarray, np.ndarray]:
        """(clearance m, outward unit normal (3,) of the box at the closest arm sample, that
        sample (3,)) for box ``name``; ``(inf, 0, nan)`` without it. From the arm samples and the box."""
        box = next((b for b in self._box_models if b.name == name), None)
        if box is None:
            return float("inf"), np.zeros(3), np.full(3, np.nan)
        return self._nearest(box, self.arm_samples())

    def obstacles_nearest(self) -> dict[str, tuple[float, np.ndarray, np.ndarray]]:
        """:meth:`obstacle_nearest` of every box (name -> tuple), from one set of arm samples."""
        if not self._box_models:
            return {}
        arm = self.arm_samples()
        return {b.name: self._nearest(b, arm) for b in self._box_models}

    @staticmethod
    def _nearest(box: BoxObstacle, arm: ArmSamples) -> tuple[float, np.ndarray, np.ndarray]:
        dist, grad = box.signed_distance(arm.points_m)
        dist = dist - arm.radii_m
        k = int(np.argmin(dist))
        return float(dist[k]), grad[k], arm.points_m[k]

    def _track_obstacle(self, *, contact_with: tuple[str, ...] = ()) -> None:
        """Minimum clearance and the knock-over of each precarious obstacle, after a step
        (``contact_with``: what a refused step touched; a touched box has clearance 0)."""
        if not self._boxes:
            return
        near = self.obstacle_clearances()
        for b in self._boxes:
            d = near[b.name]
            hidden = b.hidden_margin_m
            if b.name in contact_with:
                d = min(d, 0.0)
            elif d < max(hidden, 0.0) + _EXACT_CLEARANCE_BAND_M:
                d = min(d, self.clearance(b.name, max_m=1.0)[0])
            self.min_obstacle_clearances_m[b.name] = min(self.min_obstacle_clearances_m[b.name], d)
            self.min_obstacle_clearance_m = min(self.min_obstacle_clearance_m, d)
            if b.kind == "precarious" and not self.knocked_over_by[b.name] and d < hidden:
                self.knocked_over_by[b.name] = True
                self.knockover_times_s[b.name] = self.time_s
                if not self.knocked_over:
                    self.knocked_over = True
                    self.knockover_time_s = self.time_s

    # ------------------------------------------------------------------ stepping
    def step(self, twist: np.ndarray, dt_s: float) -> StepInfo:
        """Move the arm for ``dt_s`` seconds under a commanded fork-tip twist.

        Parameters
        ----------
        twist: (6,) ``[vx, vy, vz, wx, wy, wz]``, base frame, about the fork tip (m/s, rad/s).
        dt_s: step length, s (> 0).
        """
        if not dt_s > 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        t = np.asarray(twist, dtype=np.float64).reshape(6)
        if not np.isfinite(t).all():
            raise ValueError(f"twist must be finite, got {t}")
        if not t.any():
            return self._still_step(dt_s)
        d = self.data
        q0 = d.qpos[:6].copy()
        mujoco.mj_jacSite(self.model, d, self._jacp, self._jacr, self._site_tip)
        res: DLSResult = self.controller.solve(self._jac[:, :6], t, q0, dt_s)
        tg = t * _GAIN_WEIGHTS
        command = math.sqrt(float(tg @ tg))
        commanded = command > _MIN_COMMAND
        limited = tuple(mico.JOINT_NAMES[k] for k in res.limited_joints)

        depth0 = self._depth
        q1 = q0 + res.qdot_rad_s * dt_s
        d.qpos[:6] = np.minimum(np.maximum(q1, mico.JOINT_LIMITS_RAD[:, 0]), mico.JOINT_LIMITS_RAD[:, 1])
        self._update_kinematics()
        hit, names, depth1, contact_joints = self._contacts()
        collision = hit and depth1 > depth0 + _PENETRATION_SLACK_M
        if collision:
            d.qpos[:6] = q0
            self._update_kinematics()
            self._last_qdot = np.zeros(6)
            progress = 0.0 if commanded else float("nan")
        else:
            self._last_qdot = res.qdot_rad_s
            progress = res.direction_progress if commanded else float("nan")
            self._depth = depth1
        self.time_s += dt_s
        if not collision:
            self._track_obstacle()
        elif any(n in names for n in self.obstacle_names):
            self._track_obstacle(contact_with=names)

        stuck = bool(commanded and (collision or progress < _STUCK_PROGRESS))
        stuck_joint = None
        if stuck:
            if collision:
                arm = sorted(contact_joints)
                stuck_joint = "end_effector" if arm and arm[0] == 6 else (mico.JOINT_NAMES[arm[0]] if arm else None)
            elif res.limited_joints:
                stuck_joint = mico.JOINT_NAMES[res.limited_joints[0]]
            else:
                stuck_joint = mico.JOINT_NAMES[self._singular_joint(q0)]
        return StepInfo(
            collision=bool(collision),
            contact_with=names if collision else (),
            stuck=stuck,
            stuck_joint=stuck_joint,
            manipulability=res.manipulability,
            joint_limited=limited,
            progress=progress,
        )

    def _still_step(self, dt_s: float) -> StepInfo:
        """A step under a zero twist: the arm holds its configuration, nothing can hit.

        The same outcome as the full step (zero joint velocities, no command, so never
        stuck), without the solve and the collision check.
        """
        manip = self._derived.get("manipulability")
        if manip is None:
            manip = self._derived["manipulability"] = float(abs(np.linalg.det(self.jacobian())))
        self._last_qdot = np.zeros(6)
        self.time_s += dt_s
        return StepInfo(collision=False, contact_with=(), stuck=False, stuck_joint=None, manipulability=manip,
                        joint_limited=(), progress=float("nan"))

    @staticmethod
    def _singular_joint(q: np.ndarray, eps_rad: float = 1e-3) -> int:
        """The joint whose motion most raises the manipulability (the one "at" the singularity)."""
        base = abs(np.linalg.det(mico.tool_jacobian_fk(q)[1]))
        gains = np.zeros(6)
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps_rad
            up = abs(np.linalg.det(mico.tool_jacobian_fk(q + dq)[1]))
            down = abs(np.linalg.det(mico.tool_jacobian_fk(q - dq)[1]))
            gains[i] = max(up, down) - base
        return int(np.argmax(gains))

    # ------------------------------------------------------------------ poses
    def _site_rotation(self, site: int) -> Rotation:
        """A site's orientation as a Rotation, built once per configuration.

        Through MuJoCo's own matrix -> quaternion conversion: ``Rotation.from_matrix``
        re-orthogonalises and costs four times as much, for a matrix MuJoCo keeps
        orthonormal anyway.
        """
        key = ("R", site)
        R = self._derived.get(key)
        if R is None:
            quat_wxyz = np.empty(4)
            mujoco.mju_mat2Quat(quat_wxyz, self.data.site_xmat[site])
            R = self._derived[key] = Rotation.from_quat(quat_wxyz[[1, 2, 3, 0]])
        return R

    def tool_pose(self) -> tuple[np.ndarray, Rotation]:
        """Fork-tip position (3,) in m and tool orientation (z axis = fork direction), base frame."""
        return self.data.site_xpos[self._site_tip].copy(), self._site_rotation(self._site_tip)

    def tool_quaternion_xyzw(self) -> np.ndarray:
        """(4,) tool orientation as a unit quaternion (x, y, z, w), w >= 0, base frame.

        MuJoCo's conversion of the tool frame's matrix, without building a Rotation: what
        a robot log records every control step.
        """
        quat = self._derived.get("tool_quat")
        if quat is None:
            wxyz = np.empty(4)
            mujoco.mju_mat2Quat(wxyz, self.data.site_xmat[self._site_tip])
            quat = self._derived["tool_quat"] = (wxyz if wxyz[0] >= 0 else -wxyz)[[1, 2, 3, 0]]
        return quat.copy()

    def tool_position(self) -> np.ndarray:
        """Fork-tip position (3,), base frame, m."""
        return self.data.site_xpos[self._site_tip].copy()

    def ee_rotation(self) -> Rotation:
        """End-effector (DH frame 6) orientation, base frame: the frame the modal mode 2 rotates in."""
        return self._site_rotation(self._site_ee)

    def ee_rotation_matrix(self) -> np.ndarray:
        """(3, 3) end-effector (DH frame 6) -> base rotation matrix (:meth:`ee_rotation` as a matrix)."""
        return self.data.site_xmat[self._site_ee].reshape(3, 3).copy()

    def ee_position(self) -> np.ndarray:
        """End-effector (DH frame 6) origin, base frame, m."""
        return self.data.site_xpos[self._site_ee].copy()

    def keypoints_world(self) -> dict[str, np.ndarray]:
        """3-D keypoints (base frame, m).

        ``joint_1`` .. ``joint_6``: the joints as one sees them, i.e. the actuator centres
        on each joint's axis (joint 1: top of the base; 2: shoulder; 3: elbow; 4, 5, 6:
        the wrist actuators); ``end_effector``: the hand centre (DH frame 6 origin);
        ``fork_tip``; ``morsel_0`` .. ``morsel_2`` (centres); ``obstacle`` (box centre),
        only when the scenario has one (further boxes: ``obstacle_2``, ...).
        """
        d = self.data
        out = {mico.JOINT_NAMES[i]: d.site_xpos[self._site_kp[i]].copy() for i in range(6)}
        out["end_effector"] = d.site_xpos[self._site_ee].copy()
        out["fork_tip"] = d.site_xpos[self._site_tip].copy()
        for j, name in enumerate(self.morsel_names):
            out[name] = self._morsels[j].copy()
        for b in self._boxes:
            out[b.name] = np.asarray(b.center_m, dtype=np.float64).copy()
        return out

    def _all_keypoint_names(self) -> list[str]:
        names = [*mico.JOINT_NAMES, "end_effector", "fork_tip", *(f"morsel_{j}" for j in range(3))]
        return names + [b.name for b in self.scenario.obstacles]

    @property
    def keypoint_names(self) -> list[str]:
        """Names of :meth:`keypoints_world`, in order."""
        return self._all_keypoint_names()

    # ------------------------------------------------------------------ goals
    def goal_pose(self, name: str) -> tuple[np.ndarray, Rotation]:
        """Goal for a morsel: fork tip ``goal_height_m`` above its centre, fork pointing down."""
        if name not in self.morsel_names:
            raise KeyError(f"unknown morsel '{name}' (have {self.morsel_names})")
        j = self.morsel_names.index(name)
        return self.scenario.goal_position(self._morsels[j]), self._goal_rotations[j]

    def goal_set(self, *, yaw_offsets_deg: tuple[float, ...] = (0.0,)) -> GoalSet:
        """The trial's candidate goals: one per morsel, its spearing pose(s).

        Parameters
        ----------
        yaw_offsets_deg: one pose per offset: the fork-down goal (:meth:`goal_pose`) turned
            about the vertical by that angle, deg. The default is the one pose that
            :meth:`goal_reached` checks; several offsets model "spear it from any of these
            headings" (goal inference takes the soft-min over a goal's poses).

        Returns
        -------
        GoalSet named like the morsels (``morsel_0`` ...); each goal's keypoint is the
        morsel's keypoint (same name).
        """
        goals = []
        for name in self.morsel_names:
            p, R = self.goal_pose(name)
            turns = Rotation.from_euler("z", np.asarray(yaw_offsets_deg, dtype=float).reshape(-1, 1), degrees=True)
            rots = (turns * R).as_quat().reshape(-1, 4)
            goals.append(Goal(name, np.repeat(p[None], len(rots), axis=0), rots, keypoint=name))
        return GoalSet(goals)

    def goal_error(self, name: str) -> tuple[float, float]:
        """(position error m, rotation angle error rad) of the tool to a morsel's goal."""
        p_goal, _ = self.goal_pose(name)
        p, R = self.tool_pose()
        inv = self._goal_rotations_inv[self.morsel_names.index(name)]
        return float(np.linalg.norm(p - p_goal)), float((inv * R).magnitude())

    def goal_reached(self, name: str) -> bool:
        """Tool within 1 cm and pi/48 of the morsel's goal."""
        e_p, e_r = self.goal_error(name)
        return e_p <= GOAL_TOLERANCE_M and e_r <= GOAL_TOLERANCE_RAD

    # ------------------------------------------------------------------ camera
    def head_pose(self, t_s: float) -> tuple[np.ndarray, Rotation]:
        """Camera centre (3,) in m and camera->base rotation at time ``t_s`` (head sway)."""
        return self._head.pose(t_s)

    @property
    def head_camera(self) -> HeadCamera:
        return self._head

    def project(
        self, points_world: np.ndarray, t_s: float, *, parts: list[str | None] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Project base-frame points into the world camera at time ``t_s``.

        Parameters
        ----------
        points_world: (n, 3) points, m.
        t_s: time for the head pose, s. Occlusion uses the arm's current configuration.
        parts: per point, the keypoint name (:data:`KEYPOINT_PARTS`) whose part the point
            belongs to, or ``None``. A point's own part does not hide it: the point is seen
            when the line of sight meets its part before any other part of the arm. A
            point without a part is hidden by any arm surface in front of it. Default:
            no parts.

        Returns
        -------
        (xy_px (n, 2), visible (n,) bool): visible = in front of the camera, inside the
        image and not hidden behind the arm.
        """
        p = np.atleast_2d(np.asarray(points_world, dtype=np.float64))
        if parts is None:
            rows = np.full(len(p), len(self._own) - 1)
        else:
            if len(parts) != len(p):
                raise ValueError(f"parts has {len(parts)} entries for {len(p)} points")
            rows = np.array([len(self._own) - 1 if n is None else self._part_index[n] for n in parts], dtype=int)
        return self._project_rows(p, t_s, rows)

    def _project_rows(self, p: np.ndarray, t_s: float, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        c, R = self._head.pose_matrix(t_s)
        xy, visible = self._head.project_from(p, c, R)
        idx = np.flatnonzero(visible)
        if idx.size:
            visible[idx[self._hidden(c, p[idx], rows[idx])]] = False
        return xy, visible

    def _hidden(self, c: np.ndarray, p: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """(n,) bool: the arm hides points ``p`` (part rows ``rows`` of ``self._own``) from ``c``."""
        v = p - c
        dist = np.sqrt(np.einsum("ij,ij->i", v, v))
        u = v / dist[:, None]
        geomid = np.zeros(len(p), dtype=np.int32)
        hit = np.zeros(len(p))
        # One batch of rays from the camera centre; only arm geoms (group 1) can hide.
        # The first arm surface on each ray decides: if it belongs to the point's own part,
        # the ray reaches that part before anything else and the point is seen.
        mujoco.mj_multiRay(
            self.model, self.data, np.asarray(c, dtype=np.float64), np.ascontiguousarray(u.ravel()),
            self._arm_group, 1, -1, geomid, hit, None, len(p), float(dist.max() + 1.0),
        )
        # Hidden: an arm surface before the point that is not the point's own part and,
        # for points off the arm with a surface of their own (a morsel, the obstacle),
        # before that surface too.
        hidden = (geomid >= 0) & (hit < dist - _SURFACE_EPS_M)
        if hidden.any():
            cand = np.flatnonzero(hidden)
            hidden[cand[self._own[rows[cand], geomid[cand]]]] = False
            d, m = self.data, self.model
            for i in cand:
                g = int(self._own_entry_geom[rows[i]])
                if g >= 0 and hidden[i]:
                    entry = mujoco.mju_rayGeom(d.geom_xpos[g], d.geom_xmat[g], m.geom_size[g], c, u[i], int(m.geom_type[g]))
                    hidden[i] = not 0 <= entry <= hit[i]
        return hidden

    def keypoints_image(self, t_s: float | None = None) -> dict[str, tuple[np.ndarray, bool]]:
        """Every keypoint's pixel position (2,) and visibility at ``t_s`` (default: now).

        A keypoint is visible when it is in front of the camera, inside the image and the
        line of sight meets its own part of the scene (:data:`KEYPOINT_PARTS`) before any
        other part of the arm.
        """
        names, xy, vis = self.keypoint_pixels(t_s)
        return {n: (xy[i], bool(vis[i])) for i, n in enumerate(names)}

    def keypoint_pixels(self, t_s: float | None = None) -> tuple[list[str], np.ndarray, np.ndarray]:
        """:meth:`keypoints_image` as arrays: (names, xy_px (n, 2), visible (n,) bool), in :attr:`keypoint_names` order."""
        t = self.time_s if t_s is None else float(t_s)
        pts = np.concatenate([self.data.site_xpos[self._kp_sites], self._fixed_keypoints])
        xy, vis = self._project_rows(pts, t, self._kp_rows)
        return self._kp_name_list, xy, vis

    # ------------------------------------------------------------------ logs
    def robot_state(self) -> dict:
        """Current state for a :class:`gazeassist.base.types.RobotLog` row.

        Keys: ``timestamp_s``, ``q_rad`` (6,), ``ee_pos_m`` (3,) fork-tip position,
        ``ee_quat_xyzw`` (4,) tool orientation, ``qdot_rad_s`` (6,) last joint velocities.
        """
        p, R = self.tool_pose()
        return {
            "timestamp_s": self.time_s,
            "q_rad": self.q_rad,
            "ee_pos_m": p,
            "ee_quat_xyzw": R.as_quat(),
            "qdot_rad_s": self._last_qdot.copy(),
        }
