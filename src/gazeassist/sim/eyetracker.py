"""A head-mounted eye tracker's view of true gaze: 120 Hz world-camera pixels with its errors.

The simulated user's gaze arrives as unit rays in the head (world) camera frame (x right,
y down, z forward), with the depth of the looked-at point. The tracker reports the pixel of
a *perturbed* ray. Its systematic errors are those of a calibrated 2-D gaze mapper on a
head-mounted tracker, each with its own knob, and deliberately *not* one rotation (the
model the offset-estimating labeler fits):

- **parallax** (``eye_offset_m``, ``calibration_depth_m``): the eye sits a few centimetres
  from the scene camera (Pupil Core: the world camera above the eye, ~2–3 cm), and a 2-D
  mapper calibrated at one depth maps each eye direction to the scene point *at the
  calibration depth* along it. A point at depth ``d`` is then reported off by about
  ``|b_perp| (1/d − 1/d_cal)`` radians along the eye-camera baseline ``b``: zero at the
  calibration depth, 0.3° at 0.85 m, 1.0° at 0.6 m, 1.8° at 0.45 m and 2.7° at 0.35 m for
  a 2.5 cm baseline calibrated at 1 m. Computed exactly: the reported ray is
  ``e + d_cal · unit(P − e)``.
- **image-plane shift** (``shift_px``): a constant pixel offset (the seed's calibration
  error model). Through the lens distortion it is a different angle at the image
  centre and at its edges;
- **rotation** (``offset_deg``): a residual constant azimuth/elevation offset;
- **slow drift** (``drift_deg_per_min``, capped at ``max_drift_deg``): headset slippage,
  which accumulates over a session; modelled as an image-plane shift that wanders at the
  given speed (degrees at the image centre per minute, converted with the focal length);
- noise of ``noise_deg`` RMS in total, split into a white part (sample-to-sample
  precision) and a slow correlated part (an AR(1) process with time constant
  ``noise_tau_s``); white noise of the full 0.5–1° at 120 Hz would look like 100 deg/s
  of eye velocity, which no real tracker shows, so most of the error is slow;
- blinks: the position is lost (NaN) and confidence near 0; the lid closing and opening
  drags the estimate down and lowers the confidence just before and after;
- low-confidence stretches (pupil partly hidden, reflections): confidence 0.3–0.6 and
  three times the noise;
- single-sample dropouts: NaN position, confidence 0.

Magnitudes (defaults; :func:`sample_tracker` spreads sessions around them):

- rotation 0.4° and shift 6 px (0.41° at the 830 px focal length) in random directions
  combine to ≈ 0.6° at the calibration depth: Pupil Core's published accuracy after a
  calibration, 0.6° (Kassner, Patera & Bulling 2014, "Pupil: an open source platform for
  pervasive eye tracking", UbiComp adjunct; 0.08° precision); Pupil Labs' own guidance
  says the 2-D pipeline gives "< 1° visual error" under ideal conditions, that it is very
  sensitive to slippage, that slippage "can accumulate over time", and that calibration
  points should be placed at the depths of the stimuli (docs.pupil-labs.com/core/best-practices/,
  "Choose the Right Gaze Mapping Pipeline", "Avoiding Slippage", "Calibrate with Points
  That Resemble the Experimental Condition"). A Pupil Labs gist on offset correction for
  Pupil Invisible (gist.github.com/mikelgg93/b6ae779743aa180be06d36b803dedec2) applies one
  offset for the road (far) and "a different one to the cockpit (close distance and where
  parallax errors may occur)": the same effect;
- the eye 2.5 cm below and a little beside the scene camera, calibration at 1 m (a
  marker at arm's length or a monitor). Measured in full trials of the default scene
  (looked-at depths 0.58–0.83 m, 5th–95th percentile), parallax alone is 0.5° median,
  1.0° at the 95th percentile; calibrated at 2 m, 1.2° and 1.7°; it grows to several
  degrees only nearer the eyes (above). Sessions draw the calibration depth 0.6–2 m;
- drift 1°/min up to 3°.

Everything is drawn from the generator passed in, so a seeded trial is reproducible.
The true pixel and every error component are returned beside the measurement as ground
truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from gazeassist.base.camera import CameraModel


@dataclass(frozen=True)
class TrackerParams:
    """Eye-tracker error model for one session.

    Attributes
    ----------
    rate_hz: sample rate, Hz.
    noise_deg: total RMS angular noise (white + correlated), degrees.
    white_fraction: share of the noise variance that is white (sample-to-sample).
    noise_tau_s: time constant of the correlated noise, seconds.
    offset_deg: magnitude of the constant rotation (azimuth/elevation) offset, degrees.
    shift_px: magnitude of the constant image-plane shift, pixels.
    eye_offset_m: (3,) the tracked eye's centre in the world-camera frame (x right, y
        down, z forward), metres; the parallax baseline. ``(0, 0, 0)`` = no parallax.
    calibration_depth_m: distance from the eye at which the 2-D gaze mapping was
        calibrated, metres; points at this depth have no parallax error.
    drift_deg_per_min: speed of the slow image-plane drift (slippage), degrees at the
        image centre per minute.
    max_drift_deg: the drift's magnitude never exceeds this, degrees.
    blink_rate_hz: mean blinks per second (Poisson).
    blink_duration_s: (low, high) of the lost stretch of a blink, seconds (uniform).
    lowconf_rate_hz: mean low-confidence stretches per second.
    lowconf_duration_s: (low, high) duration of a low-confidence stretch, seconds.
    lowconf_noise_factor: noise multiplier inside a low-confidence stretch.
    dropout_prob: probability of a single lost sample.
    """

    rate_hz: float = 120.0
    noise_deg: float = 0.7
    white_fraction: float = 0.03
    noise_tau_s: float = 0.5
    offset_deg: float = 0.4
    shift_px: float = 6.0
    eye_offset_m: tuple[float, float, float] = (0.008, 0.024, 0.0)
    calibration_depth_m: float = 1.0
    drift_deg_per_min: float = 1.0
    max_drift_deg: float = 3.0
    blink_rate_hz: float = 0.25
    blink_duration_s: tuple[float, float] = (0.10, 0.25)
    lowconf_rate_hz: float = 0.05
    lowconf_duration_s: tuple[float, float] = (0.2, 0.8)
    lowconf_noise_factor: float = 3.0
    dropout_prob: float = 0.004

    def __post_init__(self) -> None:
        if self.noise_deg < 0 or not 0 <= self.white_fraction <= 1:
            raise ValueError("noise_deg must be >= 0 and white_fraction in [0, 1]")
        for name in ("offset_deg", "shift_px", "drift_deg_per_min", "max_drift_deg"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.calibration_depth_m > 0:
            raise ValueError(f"calibration_depth_m must be positive, got {self.calibration_depth_m}")
        if len(tuple(self.eye_offset_m)) != 3 or not np.all(np.isfinite(self.eye_offset_m)):
            raise ValueError(f"eye_offset_m must be 3 finite numbers, got {self.eye_offset_m}")
        object.__setattr__(self, "eye_offset_m", tuple(float(v) for v in self.eye_offset_m))

    @property
    def parallax_baseline_m(self) -> float:
        """Distance between the eye and the scene camera, metres."""
        return float(np.linalg.norm(self.eye_offset_m))


def sample_tracker(rng: np.random.Generator, typical: TrackerParams | None = None) -> TrackerParams:
    """One session's tracker errors, spread around ``typical`` (default :class:`TrackerParams`).

    Noise 0.5–1°; rotation offset and image shift 0.5–1.5x typical in random directions;
    the eye 0.8–1.2x the typical baseline from the camera, turned up to ±30° about the
    camera axis (headsets sit differently); calibration depth 0.6–2x typical (a marker
    held near or far); drift 0–2x typical speed; blink rate 0.15–0.35 Hz. A knob that is
    zero in ``typical`` stays zero (that error is off for every session).
    """
    t = typical or TrackerParams()
    ang = np.radians(rng.uniform(-30.0, 30.0))
    c, s = math.cos(ang), math.sin(ang)
    ex, ey, ez = t.eye_offset_m
    scale = float(rng.uniform(0.8, 1.2))
    eye = (scale * (c * ex - s * ey), scale * (s * ex + c * ey), scale * ez)
    return replace(
        t,
        noise_deg=float(rng.uniform(0.5, 1.0)) if t.noise_deg > 0 else 0.0,
        offset_deg=float(t.offset_deg * rng.uniform(0.5, 1.5)),
        shift_px=float(t.shift_px * rng.uniform(0.5, 1.5)),
        eye_offset_m=eye,
        calibration_depth_m=float(t.calibration_depth_m * rng.uniform(0.6, 2.0)),
        drift_deg_per_min=float(t.drift_deg_per_min * rng.uniform(0.0, 2.0)),
        blink_rate_hz=float(rng.uniform(0.15, 0.35)) if t.blink_rate_hz > 0 else 0.0,
    )


def rays_to_angles_deg(rays: np.ndarray) -> np.ndarray:
    """(n, 3) camera rays -> (n, 2) (azimuth right, elevation down) in degrees."""
    r = np.atleast_2d(rays)
    az = np.degrees(np.arctan2(r[:, 0], r[:, 2]))
    el = np.degrees(np.arctan2(r[:, 1], np.hypot(r[:, 0], r[:, 2])))
    return np.column_stack([az, el])


def angles_deg_to_rays(angles_deg: np.ndarray) -> np.ndarray:
    """Inverse of :func:`rays_to_angles_deg`: unit rays from (azimuth, elevation) degrees."""
    a = np.radians(np.atleast_2d(angles_deg))
    az, el = a[:, 0], a[:, 1]
    ce = np.cos(el)
    return np.column_stack([ce * np.sin(az), np.sin(el), ce * np.cos(az)])


def parallax_rays(rays: np.ndarray, depth_m: np.ndarray, eye_offset_m, calibration_depth_m: float) -> np.ndarray:
    """The rays a 2-D mapper calibrated at ``calibration_depth_m`` reports for true rays.

    Parameters
    ----------
    rays: (n, 3) true unit rays from the scene camera.
    depth_m: (n,) distance of the looked-at point from the scene camera, metres.
    eye_offset_m: (3,) eye centre in the camera frame, metres.
    calibration_depth_m: calibration distance from the eye, metres.

    Returns
    -------
    (n, 3) unit rays through ``e + d_cal · unit(P − e)``, ``P = depth · ray``.
    """
    e = np.asarray(eye_offset_m, dtype=float)
    if not np.any(e):
        return rays
    p = rays * np.asarray(depth_m, dtype=float)[:, None]
    g = p - e
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    q = e + calibration_depth_m * g
    return q / np.linalg.norm(q, axis=1, keepdims=True)


@dataclass
class TrackerOutput:
    """Measured samples and the truth behind them.

    Attributes
    ----------
    x_px, y_px: (n,) measured gaze, world-camera pixels; NaN = lost.
    confidence: (n,) in [0, 1].
    true_x_px, true_y_px: (n,) pixel of the true gaze ray.
    offset_deg: (n, 2) total systematic error in force (measured minus true azimuth,
        elevation without noise and lid): rotation + parallax + shift + drift, degrees.
    noise_deg: (n, 2) noise added (azimuth, elevation), degrees.
    parallax_deg: (n, 2) the parallax part of the error (azimuth, elevation), degrees.
    shift_px: (n, 2) image-plane shift in force (constant shift + drift), pixels.
    blink: (n,) bool, sample inside a blink.
    low_confidence: (n,) bool, sample inside a low-confidence stretch.
    dropout: (n,) bool, single-sample dropout.
    """

    x_px: np.ndarray
    y_px: np.ndarray
    confidence: np.ndarray
    true_x_px: np.ndarray
    true_y_px: np.ndarray
    offset_deg: np.ndarray
    noise_deg: np.ndarray
    parallax_deg: np.ndarray
    shift_px: np.ndarray
    blink: np.ndarray
    low_confidence: np.ndarray
    dropout: np.ndarray


class EyeTracker:
    """Turns true gaze rays into tracker samples, online (sample by sample or in runs).

    Parameters
    ----------
    camera: the world camera whose pixels the tracker reports in.
    params: error model.
    rng: random generator.
    """

    def __init__(self, camera: CameraModel, params: TrackerParams, rng: np.random.Generator) -> None:
        self.camera = camera
        self.params = params
        self.rng = rng
        ang = rng.uniform(0, 2 * np.pi)
        self._rotation = params.offset_deg * np.array([np.cos(ang), np.sin(ang)])
        sang = rng.uniform(0, 2 * np.pi)
        self._shift = params.shift_px * np.array([np.cos(sang), np.sin(sang)])
        dang = rng.uniform(0, 2 * np.pi)
        self._drift_dir = np.array([np.cos(dang), np.sin(dang)])
        self._drift = np.zeros(2)  # px
        self._f_px = 0.5 * (camera.fx + camera.fy)
        self._colored = np.zeros(2)
        self._colored_started = False
        self._blink_until = -np.inf
        self._lowconf_until = -np.inf
        self._last_t: float | None = None

    def measure(self, timestamp_s: np.ndarray, rays_cam: np.ndarray, depth_m: np.ndarray | None = None) -> TrackerOutput:
        """Measure true camera-frame gaze rays at the given times (call in time order).

        Parameters
        ----------
        timestamp_s: (n,) sample times, seconds, increasing across calls.
        rays_cam: (n, 3) true gaze directions in the world-camera frame.
        depth_m: (n,) distance of the looked-at points from the world camera, metres;
            ``None`` = at the calibration depth (no parallax).
        """
        p = self.params
        t_all = np.atleast_1d(np.asarray(timestamp_s, dtype=float))
        rays = np.atleast_2d(np.asarray(rays_cam, dtype=float)).reshape(-1, 3)
        n = len(t_all)
        true_ang = rays_to_angles_deg(rays) if n else np.zeros((0, 2))
        conf = np.zeros(n)
        blink = np.zeros(n, dtype=bool)
        low = np.zeros(n, dtype=bool)
        drop = np.zeros(n, dtype=bool)
        lid = np.zeros((n, 2))
        # all random numbers of the run at once (one generator call per kind, not per sample)
        z_drift = self.rng.normal(0.0, 1.0, (n, 2)).tolist()
        z_col = self.rng.normal(0.0, 1.0, (n, 2)).tolist()
        z_white = self.rng.normal(0.0, 1.0, (n, 2)).tolist()
        u = self.rng.random((n, 6)).tolist()
        sd_w = p.noise_deg * np.sqrt(p.white_fraction) / np.sqrt(2.0)
        sd_c = p.noise_deg * np.sqrt(1.0 - p.white_fraction) / np.sqrt(2.0)  # per axis, stationary
        # drift in pixels: the speed and cap are given as angles at the image centre
        drift_speed_px = self._f_px * math.tan(math.radians(p.drift_deg_per_min / 60.0))
        max_drift_px = self._f_px * math.tan(math.radians(min(p.max_drift_deg, 60.0)))
        # The recursion runs sample by sample on plain floats (two per 2-vector): numpy's
        # per-call overhead on 2-vectors would cost more than the arithmetic.
        dx, dy = (float(v) for v in self._drift_dir)
        ox, oy = (float(v) for v in self._drift)
        cx, cy = (float(v) for v in self._colored)
        drift, noise = [], []
        for i, t in enumerate(t_all.tolist()):
            dt = 1.0 / p.rate_hz if self._last_t is None else max(t - self._last_t, 0.0)
            self._last_t = t
            # slippage drift: a slowly turning direction at drift speed, capped in magnitude
            step = 0.05 * math.sqrt(dt)
            dx, dy = dx + step * z_drift[i][0], dy + step * z_drift[i][1]
            norm = math.hypot(dx, dy)
            dx, dy = dx / norm, dy / norm
            ox, oy = ox + dx * (drift_speed_px * dt), oy + dy * (drift_speed_px * dt)
            mag = math.hypot(ox, oy)
            if mag > max_drift_px:
                ox, oy = ox * (max_drift_px / mag), oy * (max_drift_px / mag)
                dx, dy = -dx, -dy  # bounce back rather than pin to the cap
            # correlated noise: AR(1) with stationary s.d. sd_c per axis
            if not self._colored_started:
                cx, cy = sd_c * z_col[i][0], sd_c * z_col[i][1]
                self._colored_started = True
            else:
                rho = math.exp(-dt / p.noise_tau_s)
                k = sd_c * math.sqrt(1 - rho**2)
                cx, cy = rho * cx + k * z_col[i][0], rho * cy + k * z_col[i][1]
            ui = u[i]
            # blinks and low-confidence stretches start as Poisson events
            if t >= self._blink_until and ui[0] < p.blink_rate_hz * dt:
                self._blink_start = t
                lo, hi = p.blink_duration_s
                self._blink_until = t + lo + (hi - lo) * ui[1]
            if t >= self._lowconf_until and ui[2] < p.lowconf_rate_hz * dt:
                lo, hi = p.lowconf_duration_s
                self._lowconf_until = t + lo + (hi - lo) * ui[3]
            in_blink = t < self._blink_until
            in_low = t < self._lowconf_until
            drift.append((ox, oy))
            factor = p.lowconf_noise_factor if in_low else 1.0
            noise.append((factor * (cx + sd_w * z_white[i][0]), factor * (cy + sd_w * z_white[i][1])))
            if in_blink:
                phase = (t - self._blink_start) / (self._blink_until - self._blink_start)
                # the first and last fifth of a blink still track, badly: the lid pulls the
                # pupil estimate down and confidence falls; the middle is lost
                if 0.2 <= phase <= 0.8:
                    blink[i] = True
                    conf[i] = 0.1 * ui[4]
                else:
                    edge = min(phase, 1.0 - phase) / 0.2  # 0 at the lid's lowest, 1 at open
                    lid[i, 1] = 3.0 * (1.0 - edge)
                    conf[i] = 0.2 + 0.4 * edge
                    low[i] = True
            elif in_low:
                low[i] = True
                conf[i] = 0.3 + 0.3 * ui[4]
            else:
                conf[i] = 0.9 + 0.1 * ui[4]  # a good sample: confidence 0.9-1
                if ui[5] < p.dropout_prob:
                    drop[i] = True
                    conf[i] = 0.0
        self._drift_dir = np.array([dx, dy])
        self._drift = np.array([ox, oy])
        self._colored = np.array([cx, cy])
        drift = np.array(drift, dtype=float).reshape(n, 2)
        noise = np.array(noise, dtype=float).reshape(n, 2)
        shift = self._shift[None, :] + drift
        if n == 0:
            z2 = np.zeros((0, 2))
            return TrackerOutput(z2[:, 0], z2[:, 1], conf, z2[:, 0], z2[:, 1], z2, z2, z2, z2, blink, low, drop)
        # the error chain of a 2-D mapper: the eye's direction mapped at the calibration
        # depth (parallax), a residual rotation, the eye's noise, then the pixel shift
        seen = rays if depth_m is None else parallax_rays(rays, np.atleast_1d(depth_m), p.eye_offset_m, p.calibration_depth_m)
        par_ang = rays_to_angles_deg(seen) if seen is not rays else true_ang
        sys_ang = par_ang + self._rotation
        meas_ang = sys_ang + noise + lid
        # true, systematic and measured rays through the camera model in one call, with two
        # neighbours of the systematic ray for the local pixels-per-degree (the ground truth
        # states the shift in degrees without an undistortion per sample)
        h = 0.01  # degrees
        px = self.camera.rays_to_pixels(np.concatenate([
            rays, angles_deg_to_rays(np.concatenate([sys_ang, meas_ang, sys_ang + [h, 0.0], sys_ang + [0.0, h]]))]))
        true_px, sys_px, meas_px = px[:n], px[n:2 * n], px[2 * n:3 * n] + shift
        ja, je = (px[3 * n:4 * n] - sys_px) / h, (px[4 * n:] - sys_px) / h  # px per degree of az, el
        det = ja[:, 0] * je[:, 1] - je[:, 0] * ja[:, 1]
        def solve(r: np.ndarray) -> np.ndarray:
            """J^-1 r per sample: pixels -> degrees at the systematic point."""
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.column_stack([(je[:, 1] * r[:, 0] - je[:, 0] * r[:, 1]) / det,
                                        (ja[:, 0] * r[:, 1] - ja[:, 1] * r[:, 0]) / det])

        # the shift in degrees there: J^-1 shift, plus a Newton step for large shifts (the
        # linear step's error grows with the square of the shift: ~0.001 deg at 10 px)
        d = solve(shift)
        if np.abs(shift).max() > 10.0:
            d += solve(sys_px + shift - self.camera.rays_to_pixels(angles_deg_to_rays(sys_ang + d)))
        offset = sys_ang - true_ang + d
        lost = blink | drop
        meas_px[lost] = np.nan
        return TrackerOutput(meas_px[:, 0], meas_px[:, 1], conf, true_px[:, 0], true_px[:, 1],
                             offset, noise, par_ang - true_ang, shift, blink, low, drop)
