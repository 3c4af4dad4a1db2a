"""The user's head-mounted world camera: intrinsics, head pose with sway, projection.

The camera sits at the user's eyes (a Pupil Core-like 1280x720 world camera) and looks at
the plate. The head is not still: it sways smoothly by a few millimetres to centimetres and
a degree or two, like a seated person's head. The sway is a sum of sinusoids with random
frequencies and phases drawn from a seed, so ``pose(t)`` is a pure function of time that
can be asked at any rate (120 Hz gaze, 30 Hz keypoints) and gives the same answer twice.

Head turns (optional, ``turn_rate_hz > 0``): now and then the seated user turns the head
away from the plate and back, 14-55 deg over 0.3-0.8 s with peaks of 60-190 deg/s (a
raised-cosine velocity bell), mostly about the vertical axis. The gaze model keeps the
eyes on world points, so a fixation during a turn sweeps across the camera image: VOR.
:meth:`HeadCamera.turning` is the truth (inside a turn) and
:meth:`HeadCamera.orientation_xyzw` the head orientation a detector can compensate with
(``head_qx .. head_qw``, :mod:`gazeassist.events.head`). Turns are drawn per 30 s block
from the seed, away and back within the block, so ``pose(t)`` stays a pure function of time.

Frames: the camera frame has x right, y down, z forward (DESIGN.md); the pose is the
camera centre in the base frame and the camera->base rotation (``p_base = R @ p_cam + c``).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel

#: Number of sinusoids summed per sway coordinate.
_N_SINES = 3
#: Head turns are drawn per block of this many seconds (away and back inside it).
_TURN_BLOCK_S = 30.0


def _turn_fraction(tau):
    """Position fraction of a raised-cosine velocity profile at normalised time tau in [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    return tau - np.sin(2 * np.pi * tau) / (2 * np.pi)


def look_at_rotation(eye_m: np.ndarray, target_m: np.ndarray, up: np.ndarray = np.array([0.0, 0.0, 1.0])) -> Rotation:
    """Camera->base rotation of a camera at ``eye_m`` looking at ``target_m`` with the image upright.

    Camera axes: z toward the target, x to the right (``z x up``), y down (``z x x``).
    """
    f = np.asarray(target_m, dtype=np.float64) - np.asarray(eye_m, dtype=np.float64)
    f = f / np.linalg.norm(f)
    right = np.cross(f, up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("camera looks straight along the up vector; the roll is undefined")
    right /= np.linalg.norm(right)
    down = np.cross(f, right)
    return Rotation.from_matrix(np.column_stack([right, down, f]))


class HeadCamera:
    """World camera on a swaying head.

    Parameters
    ----------
    camera: intrinsics.
    position_m: (3,) nominal camera centre, base frame.
    look_at_m: (3,) point the nominal camera looks at.
    sway_m: standard deviation of the head translation per axis, m.
    sway_deg: standard deviation of the head rotation per axis (camera frame), degrees.
    sway_timescale_s: typical period / (2 pi) of the sway, s.
    seed: sway (and head-turn) draw.
    turn_rate_hz: mean head turns away from the plate per second (each followed by the
        turn back); 0 (default) for none.
    turn_deg, turn_s, turn_peak_deg_s: (min, max) amplitude (deg), duration (s) and peak
        angular velocity (deg/s) of a turn, drawn jointly.
    """

    def __init__(
        self,
        camera: CameraModel,
        position_m: np.ndarray,
        look_at_m: np.ndarray,
        *,
        sway_m: float = 0.01,
        sway_deg: float = 1.5,
        sway_timescale_s: float = 2.0,
        seed: int = 0,
        turn_rate_hz: float = 0.0,
        turn_deg: tuple[float, float] = (14.0, 55.0),
        turn_s: tuple[float, float] = (0.3, 0.8),
        turn_peak_deg_s: tuple[float, float] = (60.0, 190.0),
    ) -> None:
        if not (math.isfinite(turn_rate_hz) and turn_rate_hz >= 0):
            raise ValueError(f"turn_rate_hz must be >= 0, got {turn_rate_hz}")
        self.turn_rate_hz = float(turn_rate_hz)
        self.turn_deg = tuple(map(float, turn_deg))
        self.turn_s = tuple(map(float, turn_s))
        self.turn_peak_deg_s = tuple(map(float, turn_peak_deg_s))
        self.camera = camera
        self.position_m = np.asarray(position_m, dtype=np.float64)
        self.look_at_m = np.asarray(look_at_m, dtype=np.float64)
        self.nominal_rotation = look_at_rotation(self.position_m, self.look_at_m)
        self.sway_m = float(sway_m)
        self.sway_deg = float(sway_deg)
        self.sway_timescale_s = float(sway_timescale_s)
        # Field of view in normalised (undistorted) coordinates, from the image corners,
        # with 5 % slack for the curvature of the distorted image border.
        corners = camera.pixels_to_rays(np.array([[0.0, 0.0], [camera.width, camera.height]], dtype=np.float64))
        self._fov_lo = 1.05 * corners[0, :2] / corners[0, 2]
        self._fov_hi = 1.05 * corners[1, :2] / corners[1, 2]
        self._distorted = bool(np.any(camera.dist))
        self.reseed(seed)

    def reseed(self, seed: int) -> None:
        """Draw a new sway (frequencies, phases, amplitudes) and head turns from ``seed``."""
        self._seed = int(seed)
        self._turn_blocks: dict[int, tuple[np.ndarray, ...]] = {}
        self._cache: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._R_nominal = self.nominal_rotation.as_matrix()
        rng = np.random.default_rng([int(seed), 0x4EAD])
        # Six coordinates (3 translation, 3 rotation) x N sinusoids. Angular frequencies
        # around 1/timescale (0.4x .. 1.6x); amplitudes so that each coordinate's standard
        # deviation is the configured one (a sinusoid of amplitude A has std A/sqrt 2).
        self._omega = rng.uniform(0.4, 1.6, size=(6, _N_SINES)) / self.sway_timescale_s
        self._phase = rng.uniform(0.0, 2 * np.pi, size=(6, _N_SINES))
        weights = rng.uniform(0.5, 1.0, size=(6, _N_SINES))
        weights /= np.sqrt(np.sum(weights**2, axis=1, keepdims=True) / 2.0)
        std = np.array([self.sway_m] * 3 + [np.deg2rad(self.sway_deg)] * 3)
        self._amp = weights * std[:, None]

    # ------------------------------------------------------------------ head turns
    def _turns(self, block: int) -> tuple[np.ndarray, ...]:
        """(start_s, duration_s, rotvec (k, 3) rad) of the turns in one 30 s block."""
        hit = self._turn_blocks.get(block)
        if hit is not None:
            return hit
        rng = np.random.default_rng([self._seed, 0x7E4D, block])
        starts, durs, vecs = [], [], []
        t = block * _TURN_BLOCK_S + rng.exponential(1.0 / self.turn_rate_hz)
        end = (block + 1) * _TURN_BLOCK_S
        while True:
            for _ in range(1000):  # amplitude and duration whose peak is in range
                amp = rng.uniform(*self.turn_deg)
                d_away = rng.uniform(*self.turn_s)
                if self.turn_peak_deg_s[0] <= 2.0 * amp / d_away <= self.turn_peak_deg_s[1]:
                    break
            d_back = float(np.clip(2.0 * amp / rng.uniform(*self.turn_peak_deg_s), *self.turn_s))
            hold = rng.uniform(0.3, 2.0)
            if t + d_away + hold + d_back > end:
                break
            # Mostly yaw (about the camera's down axis), a little pitch.
            direction = np.array([rng.normal(0.0, 0.25), rng.choice([-1.0, 1.0]), 0.0])
            v = np.deg2rad(amp) * direction / np.linalg.norm(direction)
            starts += [t, t + d_away + hold]
            durs += [d_away, d_back]
            vecs += [v, -v]
            t += d_away + hold + d_back + rng.exponential(1.0 / self.turn_rate_hz)
        out = (np.array(starts), np.array(durs), np.array(vecs).reshape(-1, 3))
        if len(self._turn_blocks) > 64:
            self._turn_blocks.clear()
        self._turn_blocks[block] = out
        return out

    def _turn_rotvec(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) head-turn rotation vector (camera frame, rad) and (n,) bool inside a turn."""
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        rv = np.zeros((len(t), 3))
        inside = np.zeros(len(t), dtype=bool)
        if self.turn_rate_hz <= 0 or not len(t):
            return rv, inside
        blocks = np.floor(t / _TURN_BLOCK_S).astype(np.int64)
        for b in np.unique(blocks):
            m = blocks == b
            s, d, v = self._turns(int(b))
            if not len(s):
                continue
            tau = (t[m, None] - s[None]) / d[None]  # (n_b, k)
            # Away and back turn about the same axis: the rotation vectors add exactly.
            rv[m] = _turn_fraction(tau) @ v
            inside[m] = np.any((tau >= 0) & (tau <= 1), axis=1)
        return rv, inside

    def turning(self, t_s) -> np.ndarray:
        """(n,) bool: the head is turning at these times, seconds (ground truth of VOR)."""
        return self._turn_rotvec(t_s)[1]

    def orientation_xyzw(self, t_s) -> np.ndarray:
        """(n, 4) camera->base rotation quaternions (x, y, z, w) at these times: the head
        orientation columns ``head_qx .. head_qw`` of :mod:`gazeassist.events.head`."""
        return self.poses(np.atleast_1d(t_s))[1].as_quat()

    def _sway(self, t_s: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t_s, dtype=np.float64))
        # (n, 6): sum over sinusoids.
        return np.einsum("ck,nck->nc", self._amp, np.sin(self._omega[None] * t[:, None, None] + self._phase[None]))

    def pose_matrix(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Camera centre (3,) in m and the camera->base rotation as a (3, 3) matrix at ``t_s``.

        The fast path behind :meth:`pose` (no scipy objects). The last few poses asked for
        are cached: a trial asks for the same instant several times (gaze, keypoints).
        """
        key = float(t_s)
        hit = self._cache.get(key)
        if hit is not None:
            return hit[0].copy(), hit[1].copy()
        s = (self._amp * np.sin(self._omega * key + self._phase)).sum(axis=1).tolist()
        turn = None
        if self.turn_rate_hz > 0:
            rv = self._turn_rotvec(key)[0][0]
            if rv.any():
                turn = Rotation.from_rotvec(rv).as_matrix()
        # Rodrigues' formula on plain floats: numpy's per-call cost on 3x3 arrays would
        # dominate (a trial asks for a new head pose 40 times a second)
        x, y, z = s[3], s[4], s[5]
        theta = math.sqrt(x * x + y * y + z * z)
        if theta < 1e-12:
            R_sway = np.eye(3)
        else:
            x, y, z = x / theta, y / theta, z / theta
            st, vt = math.sin(theta), 1.0 - math.cos(theta)
            R_sway = np.array([
                [1.0 - vt * (y * y + z * z), vt * x * y - st * z, vt * x * z + st * y],
                [vt * x * y + st * z, 1.0 - vt * (x * x + z * z), vt * y * z - st * x],
                [vt * x * z - st * y, vt * y * z + st * x, 1.0 - vt * (x * x + y * y)],
            ])
        R = self._R_nominal @ R_sway
        if turn is not None:
            R = R @ turn
        out = (self.position_m + s[:3], R)
        if len(self._cache) >= 16:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = out
        return out[0].copy(), out[1].copy()

    def pose(self, t_s: float) -> tuple[np.ndarray, Rotation]:
        """Camera centre (3,) in the base frame (m) and the camera->base rotation at ``t_s``."""
        c, R = self.pose_matrix(t_s)
        return c, Rotation.from_matrix(R)

    def poses(self, t_s: np.ndarray) -> tuple[np.ndarray, Rotation]:
        """Vectorised :meth:`pose`: centres (n, 3) and a stack of n rotations."""
        s = self._sway(t_s)
        R = self.nominal_rotation * Rotation.from_rotvec(s[:, 3:])
        if self.turn_rate_hz > 0:
            R = R * Rotation.from_rotvec(self._turn_rotvec(t_s)[0])
        return self.position_m + s[:, :3], R

    def project(self, points_m: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Pixels of base-frame points at time ``t_s`` and whether each is in front and in the image.

        Parameters
        ----------
        points_m: (n, 3) base-frame points, m.
        t_s: time, s (head pose).

        Returns
        -------
        (xy_px (n, 2), in_view (n,) bool). Points behind the camera give NaN pixels.
        """
        c, R = self.pose_matrix(t_s)
        return self.project_from(points_m, c, R)

    def project_from(
        self, points_m: np.ndarray, center_m: np.ndarray, R_cam_to_base: Rotation | np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Like :meth:`project` for a given camera pose (rotation as a ``Rotation`` or a 3x3 matrix)."""
        p = np.atleast_2d(np.asarray(points_m, dtype=np.float64))
        Rm = R_cam_to_base.as_matrix() if isinstance(R_cam_to_base, Rotation) else R_cam_to_base
        p_cam = (p - center_m) @ Rm  # = R^T (p - c), row-wise
        xy = self.camera.rays_to_pixels(p_cam)
        z = p_cam[:, 2]
        # NaN pixels (behind the camera) compare False, so they are never inside
        inside = (z > 1e-6) & self.camera.in_image(xy)
        # Strong radial distortion can fold far off-axis points back into the image; only
        # points whose undistorted direction lies within the image's field of view count.
        if self._distorted and inside.any():
            norm = p_cam[inside, :2] / z[inside, None]
            inside[inside] = np.all((norm >= self._fov_lo) & (norm <= self._fov_hi), axis=1)
        return xy, inside
