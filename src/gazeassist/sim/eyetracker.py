"""A head-mounted eye tracker's view of true gaze: 120 Hz world-camera pixels with its errors.

The simulated user's gaze arrives as unit rays in the head (world) camera frame (x right,
y down, z forward). The tracker reports the pixel of a *perturbed* ray:

- a calibration offset, a few tenths of a degree to a few degrees, that drifts slowly
  (headset slippage) and is capped at ``max_offset_deg``;
- noise of ``noise_deg`` RMS in total, split into a white part (sample-to-sample
  precision) and a slow correlated part (an AR(1) process with time constant
  ``noise_tau_s``); white noise of the full 0.5–1° at 120 Hz would look like 100 deg/s
  of eye velocity, which no real tracker shows, so most of the error is slow;
- blinks: the position is lost (NaN) and confidence near 0; the lid closing and opening
  drags the estimate down and lowers the confidence just before and after;
- low-confidence stretches (pupil partly hidden, reflections): confidence 0.3–0.6 and
  three times the noise;
- single-sample dropouts: NaN position, confidence 0.

Everything is drawn from the generator passed in, so a seeded trial is reproducible.
The true pixel and the errors are returned beside the measurement as ground truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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
    offset_deg: magnitude of the calibration offset at the start, degrees.
    drift_deg_per_min: speed of the offset's slow drift, degrees/minute.
    max_offset_deg: the offset's magnitude never exceeds this, degrees.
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
    offset_deg: float = 1.0
    drift_deg_per_min: float = 1.5
    max_offset_deg: float = 4.0
    blink_rate_hz: float = 0.25
    blink_duration_s: tuple[float, float] = (0.10, 0.25)
    lowconf_rate_hz: float = 0.05
    lowconf_duration_s: tuple[float, float] = (0.2, 0.8)
    lowconf_noise_factor: float = 3.0
    dropout_prob: float = 0.004

    def __post_init__(self) -> None:
        if self.noise_deg < 0 or not 0 <= self.white_fraction <= 1:
            raise ValueError("noise_deg must be >= 0 and white_fraction in [0, 1]")
        if self.offset_deg > self.max_offset_deg:
            raise ValueError(f"offset_deg {self.offset_deg} exceeds max_offset_deg {self.max_offset_deg}")


def sample_tracker(rng: np.random.Generator) -> TrackerParams:
    """One session's tracker errors: noise 0.5–1°, offset up to ~2° drifting up to 3°/min."""
    return TrackerParams(
        noise_deg=float(rng.uniform(0.5, 1.0)),
        offset_deg=float(rng.uniform(0.2, 2.0)),
        drift_deg_per_min=float(rng.uniform(0.0, 3.0)),
        blink_rate_hz=float(rng.uniform(0.15, 0.35)),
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


@dataclass
class TrackerOutput:
    """Measured samples and the truth behind them.

    Attributes
    ----------
    x_px, y_px: (n,) measured gaze, world-camera pixels; NaN = lost.
    confidence: (n,) in [0, 1].
    true_x_px, true_y_px: (n,) pixel of the true gaze ray.
    offset_deg: (n, 2) calibration offset in force (azimuth, elevation), degrees.
    noise_deg: (n, 2) noise added (azimuth, elevation), degrees.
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
        self._offset = params.offset_deg * np.array([np.cos(ang), np.sin(ang)])
        dang = rng.uniform(0, 2 * np.pi)
        self._drift_dir = np.array([np.cos(dang), np.sin(dang)])
        self._colored = np.zeros(2)
        self._colored_started = False
        self._blink_until = -np.inf
        self._lowconf_until = -np.inf
        self._last_t: float | None = None

    def measure(self, timestamp_s: np.ndarray, rays_cam: np.ndarray) -> TrackerOutput:
        """Measure true camera-frame gaze rays at the given times (call in time order).

        Parameters
        ----------
        timestamp_s: (n,) sample times, seconds, increasing across calls.
        rays_cam: (n, 3) true gaze directions in the world-camera frame.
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
        drift_speed = p.drift_deg_per_min / 60.0
        # The recursion runs sample by sample on plain floats (two per 2-vector): numpy's
        # per-call overhead on 2-vectors would cost more than the arithmetic.
        dx, dy = (float(v) for v in self._drift_dir)
        ox, oy = (float(v) for v in self._offset)
        cx, cy = (float(v) for v in self._colored)
        offset, noise = [], []
        for i, t in enumerate(t_all.tolist()):
            dt = 1.0 / p.rate_hz if self._last_t is None else max(t - self._last_t, 0.0)
            self._last_t = t
            # calibration drift: a slowly turning direction at drift speed, capped in magnitude
            step = 0.05 * math.sqrt(dt)
            dx, dy = dx + step * z_drift[i][0], dy + step * z_drift[i][1]
            norm = math.hypot(dx, dy)
            dx, dy = dx / norm, dy / norm
            ox, oy = ox + dx * (drift_speed * dt), oy + dy * (drift_speed * dt)
            mag = math.hypot(ox, oy)
            if mag > p.max_offset_deg:
                ox, oy = ox * (p.max_offset_deg / mag), oy * (p.max_offset_deg / mag)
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
            offset.append((ox, oy))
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
        self._offset = np.array([ox, oy])
        self._colored = np.array([cx, cy])
        offset = np.array(offset, dtype=float).reshape(n, 2)
        noise = np.array(noise, dtype=float).reshape(n, 2)
        meas_ang = true_ang + offset + noise + lid
        if n:
            # true and measured rays through the camera model in one call
            px = self.camera.rays_to_pixels(np.concatenate([rays, angles_deg_to_rays(meas_ang)]))
            true_px, meas_px = px[:n], px[n:]
        else:
            true_px, meas_px = np.zeros((0, 2)), np.zeros((0, 2))
        lost = blink | drop
        meas_px[lost] = np.nan
        return TrackerOutput(meas_px[:, 0], meas_px[:, 1], conf, true_px[:, 0], true_px[:, 1],
                             offset, noise, blink, low, drop)
