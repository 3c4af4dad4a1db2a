"""The seed's synthetic labeling benchmark data (its Fig. 4.4 set-up).

Per trajectory: ``n_keypoints`` keypoints follow independent Gaussian random walks (pixels,
reflected at the image border) from uniformly random starts in the image; time is cut at
random into fixations with typical durations (log-normal, median 0.4 s, clipped to
0.2–1.2 s) separated by short saccades; each fixation looks at a random keypoint; gaze is
that keypoint's ray turned by a constant offset rotation (fixed magnitude, random
direction per trajectory), projected to pixels, plus Gaussian pixel noise. Saccade samples
move linearly between the two fixations' gaze.

Trajectories are laid end to end in one recording, separated by ``GAP_S`` seconds without
samples, so a labeler with ``max_gap_s < GAP_S`` treats them as independent chains.
Only the offset rotation depends on ``offset_deg``: for a fixed seed, every other random
draw is identical, so an offset sweep compares like with like.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.base.types import Fixations, GazeSamples, KeypointTracks

#: Seconds between consecutive trajectories in the concatenated recording.
GAP_S = 10.0


@dataclass(frozen=True)
class SyntheticLabelingData:
    """Synthetic recording with ground truth.

    Attributes
    ----------
    camera: the world camera (pinhole).
    gaze: all samples of all trajectories.
    keypoints: all keypoint frames (every keypoint visible in every frame).
    fixations: the true segmentation; extras ``label`` (true keypoint name),
        ``fixation_id``, ``trajectory``, ``start_index``, ``end_index`` (gaze rows, end
        exclusive), ``duration_s``, ``n_samples``.
    sample_label: (n_samples,) true keypoint index per gaze sample, −1 during saccades.
    sample_trajectory: (n_samples,) trajectory id per gaze sample.
    names: keypoint names.
    """

    camera: CameraModel
    gaze: GazeSamples
    keypoints: KeypointTracks
    fixations: Fixations
    sample_label: np.ndarray
    sample_trajectory: np.ndarray
    names: tuple[str, ...]


def default_camera() -> CameraModel:
    """A Pupil Core-like world camera: 1280x720 px, f = 830 px (≈ 75° horizontal field)."""
    return CameraModel.pinhole(1280, 720, 830.0)


def make_synthetic(
    *,
    n_trajectories: int = 200,
    n_samples: int = 1000,
    rate_hz: float = 30.0,
    n_keypoints: int = 4,
    offset_deg: float = 0.0,
    noise_deg: float = 0.5,
    walk_px: float = 4.0,
    median_fixation_s: float = 0.4,
    fixation_range_s: tuple[float, float] = (0.2, 1.2),
    saccade_samples: int = 1,
    offset_model: str = "rotation",
    camera: CameraModel | None = None,
    seed: int = 0,
) -> SyntheticLabelingData:
    """Generate the benchmark recording.

    Parameters
    ----------
    n_trajectories: independent trajectories.
    n_samples: samples per trajectory (1000 at 30 Hz = 33.3 s, as in the seed).
    rate_hz: gaze and keypoint frame rate, Hz.
    n_keypoints: keypoints per trajectory.
    offset_deg: magnitude of the constant gaze offset, degrees.
    noise_deg: per-sample gaze noise, degrees (standard deviation per pixel axis at the
        image centre).
    walk_px: standard deviation of the keypoints' random-walk step per frame, pixels.
    median_fixation_s: median fixation duration, seconds.
    fixation_range_s: (shortest, longest) fixation, seconds.
    saccade_samples: samples of saccade between fixations.
    offset_model: ``"rotation"`` (default: a constant rotation of the gaze rays by
        ``offset_deg``, what an eye-tracker calibration error is) or ``"pixels"`` (a
        constant image shift of f·tan(offset) pixels, the size the offset has at the
        image centre; far from the centre it is a smaller angle and distorts the gaze's
        angular motion, so the velocity feature suffers too).
    camera: default :func:`default_camera`.
    seed: random seed (every draw except the offset magnitude is independent of
        ``offset_deg``).
    """
    cam = default_camera() if camera is None else camera
    rng = np.random.default_rng(seed)
    names = tuple(f"kp{i}" for i in range(n_keypoints))
    noise_px = np.deg2rad(noise_deg) * cam.fx
    dt = 1.0 / rate_hz
    W, H = cam.width, cam.height
    g_t, g_xy, s_lab, s_traj = [], [], [], []
    k_t, k_name, k_xy = [], [], []
    f_rows = []
    t0 = 0.0
    n_before = 0
    for traj in range(n_trajectories):
        # Keypoint random walks, reflected into the image.
        start = rng.uniform([0, 0], [W, H], size=(n_keypoints, 2))
        steps = rng.normal(0.0, walk_px, size=(n_samples, n_keypoints, 2))
        steps[0] = 0.0
        pos = start[None] + np.cumsum(steps, axis=0)
        for d, size in ((0, W), (1, H)):
            p = np.mod(pos[..., d], 2 * size)
            pos[..., d] = np.where(p > size, 2 * size - p, p)
        # Segmentation: fixation, saccade, fixation, ...
        labels = np.full(n_samples, -1, dtype=np.int64)
        bounds = []
        i = 0
        while i < n_samples:
            dur = float(np.clip(rng.lognormal(np.log(median_fixation_s), 0.4), *fixation_range_s))
            k = max(1, int(round(dur * rate_hz)))
            j = min(n_samples, i + k)
            target = int(rng.integers(n_keypoints))
            labels[i:j] = target
            bounds.append((i, j, target))
            i = j + saccade_samples
        # Offset: rotation of fixed magnitude about a random axis perpendicular to the view.
        phi = rng.uniform(0, 2 * np.pi)
        axis = np.array([np.cos(phi), np.sin(phi), 0.0])
        noise = rng.normal(0.0, noise_px, size=(n_samples, 2))
        fix = labels >= 0
        xy = np.full((n_samples, 2), np.nan)
        target_xy = pos[np.flatnonzero(fix), labels[fix]]
        if offset_model == "rotation":
            rot = Rotation.from_rotvec(axis * np.deg2rad(offset_deg))
            xy[fix] = cam.rays_to_pixels(rot.apply(cam.pixels_to_rays(target_xy)))
        elif offset_model == "pixels":
            shift = cam.fx * np.tan(np.deg2rad(offset_deg)) * np.array([axis[1], -axis[0]])
            xy[fix] = target_xy + shift
        else:
            raise ValueError(f"offset_model must be 'pixels' or 'rotation', got {offset_model!r}")
        # Saccade samples: linear between the neighbouring fixations' clean gaze.
        for a, b in zip(bounds[:-1], bounds[1:]):
            gap = np.arange(a[1], b[0])
            if gap.size:
                w = (gap - a[1] + 1) / (gap.size + 1)
                xy[gap] = (1 - w)[:, None] * xy[a[1] - 1] + w[:, None] * xy[b[0]]
        xy = xy + noise
        t = t0 + dt * np.arange(n_samples)
        g_t.append(t)
        g_xy.append(xy)
        s_lab.append(labels)
        s_traj.append(np.full(n_samples, traj))
        k_t.append(np.repeat(t, n_keypoints))
        k_name.append(np.tile(np.asarray(names), n_samples))
        k_xy.append(pos.reshape(-1, 2))
        for a, b, target in bounds:
            f_rows.append((t[a], t[b - 1], xy[a:b].mean(axis=0), names[target], traj, n_before + a, n_before + b))
        n_before += n_samples
        t0 = t[-1] + GAP_S
    gt = np.concatenate(g_t)
    gxy = np.concatenate(g_xy)
    gaze = GazeSamples(gt, gxy[:, 0], gxy[:, 1], np.ones(len(gt)))
    kxy = np.concatenate(k_xy)
    keypoints = KeypointTracks(np.concatenate(k_t), np.concatenate(k_name), kxy[:, 0], kxy[:, 1])
    m = len(f_rows)
    start_s = np.array([r[0] for r in f_rows])
    end_s = np.array([r[1] for r in f_rows])
    mxy = np.array([r[2] for r in f_rows]).reshape(m, 2)
    extra = {
        "fixation_id": np.arange(m, dtype=np.int64),
        "duration_s": end_s - start_s,
        "n_samples": np.array([r[6] - r[5] for r in f_rows], dtype=np.int64),
        "start_index": np.array([r[5] for r in f_rows], dtype=np.int64),
        "end_index": np.array([r[6] for r in f_rows], dtype=np.int64),
        "trajectory": np.array([r[4] for r in f_rows], dtype=np.int64),
        "label": np.array([r[3] for r in f_rows], dtype=str),
    }
    fixations = Fixations(start_s, end_s, mxy[:, 0], mxy[:, 1], extra)
    return SyntheticLabelingData(cam, gaze, keypoints, fixations, np.concatenate(s_lab), np.concatenate(s_traj), names)
