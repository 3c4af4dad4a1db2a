"""Synthetic gaze with known events, for tests and benchmarks.

Fixations at random targets alternate with saccades that follow the main sequence:
duration ``2.2 ms/deg * amplitude + 21 ms`` (Carpenter 1988) with a minimum-jerk position
profile, whose peak velocity is ``1.875 * amplitude / duration`` (about 440 deg/s for a
10 deg saccade). Gaussian noise (deg) is added to every sample, and optional blinks make
stretches of lost samples. Angles are azimuth/elevation in the camera frame, mapped to
pixels through the camera, so the data exercises the same ray code as real gaze.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.types import GazeSamples
from gazeassist.events.postprocess import FIX, NOISE, SAC


@dataclass(frozen=True)
class SyntheticTruth:
    """What was generated: per-sample labels and the fixation intervals (seconds)."""

    labels: np.ndarray  # (n,) FIX / SAC / NOISE codes
    fixation_start_s: np.ndarray
    fixation_end_s: np.ndarray
    saccade_amplitude_deg: np.ndarray


def main_sequence_duration_s(amplitude_deg: np.ndarray) -> np.ndarray:
    """Saccade duration from amplitude (Carpenter 1988): 2.2 ms/deg + 21 ms."""
    return 0.0022 * np.asarray(amplitude_deg) + 0.021


def synthetic_gaze(
    duration_s: float,
    rate_hz: float,
    camera: CameraModel,
    *,
    seed: int = 0,
    noise_deg: float = 0.02,
    fixation_s: tuple[float, float] = (0.15, 0.6),
    field_deg: float = 12.0,
    min_amplitude_deg: float = 2.0,
    blink_rate_hz: float = 0.0,
    blink_s: tuple[float, float] = (0.1, 0.25),
) -> tuple[GazeSamples, SyntheticTruth]:
    """Generate gaze with known fixations and saccades (vectorised; fine for 10 h at 120 Hz).

    Parameters
    ----------
    duration_s, rate_hz : recording length (s) and sampling rate (Hz).
    camera : camera whose pixels the gaze is expressed in.
    seed : random seed.
    noise_deg : Gaussian noise per sample and axis, degrees.
    fixation_s : (min, max) fixation duration, seconds (uniform).
    field_deg : targets lie within +-field_deg of the optical axis (both axes), degrees.
    min_amplitude_deg : shortest saccade, degrees.
    blink_rate_hz : mean blinks per second (lost samples, confidence 0), 0 for none.
    blink_s : (min, max) blink duration, seconds.
    """
    rng = np.random.default_rng(seed)
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    mean_event = 0.5 * (fixation_s[0] + fixation_s[1]) + 0.04
    m = int(duration_s / mean_event * 1.3) + 8
    targets = rng.uniform(-field_deg, field_deg, size=(m, 2))
    d = np.diff(targets, axis=0)
    amp = np.linalg.norm(d, axis=1)
    small = amp < min_amplitude_deg
    if small.any():
        ang = rng.uniform(0, 2 * np.pi, small.sum())
        d[small] = min_amplitude_deg * np.column_stack([np.cos(ang), np.sin(ang)]) * rng.uniform(1.0, 1.5, (small.sum(), 1))
        targets = np.concatenate([targets[:1], targets[0] + np.cumsum(d, axis=0)])
        # Keep wandering targets inside the field by reflecting at its border.
        targets = np.abs((targets + field_deg) % (4 * field_deg) - 2 * field_deg) - field_deg
        d = np.diff(targets, axis=0)
        amp = np.linalg.norm(d, axis=1)
    fix_d = rng.uniform(fixation_s[0], fixation_s[1], m)
    sac_d = main_sequence_duration_s(amp)
    # Timeline: fixation k on targets[k], then saccade k (targets[k] -> targets[k + 1]).
    seg = np.empty(2 * (m - 1))
    seg[0::2] = fix_d[: m - 1]
    seg[1::2] = sac_d
    bounds = np.concatenate([[0.0], np.cumsum(seg)])
    k = np.searchsorted(bounds, t, side="right") - 1
    ev = k // 2
    is_sac = (k % 2) == 1
    pos = targets[ev].copy()
    tau = np.clip((t[is_sac] - bounds[k[is_sac]]) / sac_d[ev[is_sac]], 0.0, 1.0)
    s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    pos[is_sac] += d[ev[is_sac]] * s[:, None]
    pos += rng.normal(0.0, noise_deg, size=pos.shape)
    labels = np.where(is_sac, SAC, FIX).astype(np.int8)
    rays = np.column_stack([np.tan(np.deg2rad(pos[:, 0])), np.tan(np.deg2rad(pos[:, 1])), np.ones(n)])
    px = camera.rays_to_pixels(rays)
    conf = rng.uniform(0.85, 1.0, n)
    if blink_rate_hz > 0:
        nb = rng.poisson(blink_rate_hz * duration_s)
        starts = rng.uniform(0, duration_s, nb)
        lens = rng.uniform(blink_s[0], blink_s[1], nb)
        mark = np.zeros(n + 1, dtype=np.int64)
        np.add.at(mark, np.searchsorted(t, starts), 1)
        np.add.at(mark, np.searchsorted(t, starts + lens), -1)
        lost = np.cumsum(mark[:-1]) > 0
        px[lost] = np.nan
        conf[lost] = 0.0
        labels[lost] = NOISE
    fs = bounds[0::2][: m - 1]
    fe = fs + fix_d[: m - 1]
    inside = fs < duration_s
    gaze = GazeSamples(t, px[:, 0], px[:, 1], conf)
    return gaze, SyntheticTruth(labels, fs[inside], np.minimum(fe[inside], t[-1] if n else 0.0), amp[inside[: len(amp)]])
