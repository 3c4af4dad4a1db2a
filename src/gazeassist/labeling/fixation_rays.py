"""Per-fixation mean rays from recordings, and the feature arrays the decoders consume.

A fixation is selected by its times alone: gaze samples with ``start_s <= t <= end_s`` and
keypoint frames in the same interval (a fixation shorter than a frame falls back to the
nearest frame within ``frame_tolerance_s`` of its midpoint). ``start_index``/``end_index``
in ``fixations.extra`` (rows of the gaze, end exclusive) are used as a shortcut only when
they agree with the times. Everything is vectorised over fixations with cumulative sums.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import Fixations, GazeSamples, KeypointTracks
from gazeassist.labeling.features import position_distance, velocity_distance

#: Transitions per block when building velocity features.
_VELOCITY_BLOCK = 8192


@dataclass(frozen=True)
class FixationRays:
    """Mean rays of m fixations and n keypoints, the input of both features.

    Attributes
    ----------
    names: the n keypoint names (column order everywhere below).
    mid_s: (m,) fixation midpoints, seconds.
    gaze_ray: (m, 3) mean gaze ray (unit, camera frame); NaN when the fixation has no gaze.
    keypoint_ray: (m, n, 3) mean keypoint ray during each fixation; NaN when not visible.
    link: (m,) bool, True where fixation t continues the chain of t−1 (the velocity feature
        applies); False at t = 0, after a gap longer than ``max_gap_s``, or at a segment
        boundary.
    """

    names: tuple[str, ...]
    mid_s: np.ndarray
    gaze_ray: np.ndarray
    keypoint_ray: np.ndarray
    link: np.ndarray

    def __len__(self) -> int:
        return len(self.mid_s)

    @property
    def visible(self) -> np.ndarray:
        """(m, n) bool: keypoint visible during the fixation."""
        return np.all(np.isfinite(self.keypoint_ray), axis=-1)

    @property
    def has_gaze(self) -> np.ndarray:
        """(m,) bool: the fixation has a gaze ray."""
        return np.all(np.isfinite(self.gaze_ray), axis=-1)


@dataclass(frozen=True)
class FixationFeatures:
    """Position and velocity features of m fixations over n keypoints.

    Attributes
    ----------
    rays: the :class:`FixationRays` they were computed from.
    position: (m, n) 1 − cos θ; +inf where the keypoint is not visible.
    velocity: (m, n, n) d_v for the transition t−1 (state i) -> t (state j); 0 where the
        chain is broken (``link`` False) or either keypoint is not visible.
    """

    rays: FixationRays
    position: np.ndarray
    velocity: np.ndarray

    @property
    def names(self) -> tuple[str, ...]:
        return self.rays.names

    @property
    def link(self) -> np.ndarray:
        return self.rays.link

    @property
    def visible(self) -> np.ndarray:
        return self.rays.visible

    def __len__(self) -> int:
        return len(self.rays)


def position_features(rays: FixationRays) -> np.ndarray:
    """(m, n) position feature 1 − cos θ; +inf where the keypoint or the gaze is missing."""
    p = position_distance(rays.gaze_ray[:, None, :], rays.keypoint_ray)
    return np.where(np.isfinite(p), p, np.inf)


def velocity_features(rays: FixationRays) -> np.ndarray:
    """(m, n, n) velocity feature for each transition into fixation t (row 0 and breaks: 0)."""
    m, n = rays.keypoint_ray.shape[:2]
    v = np.zeros((m, n, n))
    idx = np.flatnonzero(rays.link)
    # Blocks bound the (block, n, n) temporaries on long recordings.
    for lo in range(0, idx.size, _VELOCITY_BLOCK):
        t = idx[lo : lo + _VELOCITY_BLOCK]
        vv = velocity_distance(rays.gaze_ray[t - 1], rays.gaze_ray[t], rays.keypoint_ray[t - 1], rays.keypoint_ray[t])
        v[t] = np.where(np.isfinite(vv), vv, 0.0)
    return v


def features_from_rays(rays: FixationRays) -> FixationFeatures:
    """Both features from mean rays."""
    return FixationFeatures(rays, position_features(rays), velocity_features(rays))


# ---------------------------------------------------------------------------- from recordings
def keypoint_groups(keypoints: KeypointTracks) -> tuple[list[str], dict[str, tuple[np.ndarray, np.ndarray]]]:
    """Check a keypoint table once and split it by name.

    One string sort and one lexsort over the table (which can hold millions of rows):
    names in order of first appearance, and name -> (timestamps (k,), pixels (k, 2)) in
    time order.

    Raises
    ------
    GazeassistError
        Duplicate rows for one object in one frame (same name and timestamp).
    """
    if len(keypoints) == 0:
        return [], {}
    uniq, first, inv = np.unique(keypoints.name, return_index=True, return_inverse=True)
    order = np.lexsort((keypoints.timestamp_s, inv))
    inv_sorted = inv[order]
    t_sorted = keypoints.timestamp_s[order]
    same = (inv_sorted[1:] == inv_sorted[:-1]) & (t_sorted[1:] == t_sorted[:-1])
    if same.any():
        row = int(order[1:][same][0])
        raise GazeassistError(
            f"duplicate keypoint rows: '{keypoints.name[row]}' appears twice at timestamp "
            f"{keypoints.timestamp_s[row]!r} ({int(same.sum())} duplicate rows); one row per object per frame",
            row=row + 1,
            column="name",
        )
    bounds = np.searchsorted(inv_sorted, np.arange(len(uniq) + 1))
    xy = np.column_stack([keypoints.x_px, keypoints.y_px])[order]
    tracks = {str(name): (t_sorted[bounds[c] : bounds[c + 1]], xy[bounds[c] : bounds[c + 1]]) for c, name in enumerate(uniq)}
    names = [str(uniq[c]) for c in np.argsort(first, kind="stable")]
    return names, tracks


def _interval_means(t: np.ndarray, rays: np.ndarray, start: np.ndarray, end: np.ndarray, valid: np.ndarray | None = None):
    """Sum and count of ``rays`` rows with ``start <= t <= end`` per interval (cumulative sums)."""
    r = rays if valid is None else np.where(valid[:, None], rays, 0.0)
    cs = np.concatenate([np.zeros((1, 3)), np.cumsum(r, axis=0)])
    cnt = np.concatenate([[0], np.cumsum(np.ones(len(t)) if valid is None else valid.astype(np.float64))])
    lo = np.searchsorted(t, start, side="left")
    hi = np.searchsorted(t, end, side="right")
    return cs[hi] - cs[lo], cnt[hi] - cnt[lo]


def _normalise(v: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(norm > 0, v / norm, np.nan)


def _gaze_index_shortcut(fixations: Fixations, gaze: GazeSamples) -> tuple[np.ndarray, np.ndarray] | None:
    """(start_index, end_index) when present and consistent with the fixation times."""
    if "start_index" not in fixations.extra or "end_index" not in fixations.extra or len(fixations) == 0:
        return None
    try:
        lo = np.asarray(fixations.extra["start_index"], dtype=np.int64)
        hi = np.asarray(fixations.extra["end_index"], dtype=np.int64)
    except (TypeError, ValueError):
        return None
    n = len(gaze)
    if np.any(lo < 0) or np.any(hi > n) or np.any(hi <= lo):
        return None
    t = gaze.timestamp_s
    tol = 1e-9
    if np.any(t[lo] < fixations.start_s - tol) or np.any(t[hi - 1] > fixations.end_s + tol):
        return None
    return lo, hi


def fixation_rays(
    fixations: Fixations,
    gaze: GazeSamples,
    keypoints: KeypointTracks,
    camera: CameraModel,
    *,
    keypoint_names: list[str] | tuple[str, ...] | None = None,
    frame_tolerance_s: float | None = None,
    max_gap_s: float | None = None,
    segment: np.ndarray | None = None,
) -> FixationRays:
    """Mean gaze and keypoint rays per fixation, with the input checks the labelers rely on.

    Parameters
    ----------
    fixations: m fixations in time order.
    gaze: the gaze samples the fixations were found in (world-camera pixels).
    keypoints: scene keypoint tracks (long format).
    camera: the world camera, to turn pixels into rays.
    keypoint_names: which keypoints are candidates, in this column order; default all
        names in ``keypoints`` in order of first appearance. A name with no rows is an error.
    frame_tolerance_s: a fixation with no keypoint frame inside it uses the nearest frame
        within this distance of its midpoint, seconds; default the median frame interval.
    max_gap_s: break the label chain (no velocity term) when the gap between two
        fixations exceeds this, seconds; default never.
    segment: (m,) optional ids of independent recordings; the chain breaks where it changes.

    Raises
    ------
    GazeassistError
        No keypoints, a requested name that never appears, duplicate rows for one object in
        one frame, or keypoint timestamps that do not overlap the fixations at all.

    Warns
    -----
    DataWarning
        With counts: fixations outside the gaze time range or with no gaze sample (their
        own ``x_px, y_px`` is used), fixations with no visible keypoint (labelled ``none``),
        keypoints never visible during any fixation.
    """
    m = len(fixations)
    if len(keypoints) == 0:
        raise GazeassistError("no keypoint rows: nothing to label fixations with", column="name")
    present, tracks = keypoint_groups(keypoints)
    if keypoint_names is None:
        names = list(present)
    else:
        names = [str(n) for n in keypoint_names]
        missing = [n for n in names if n not in present]
        if missing:
            raise GazeassistError(
                f"keypoint name(s) {missing} never appear in the keypoint tracks; names present: {present}",
                column="name",
            )
        if len(set(names)) != len(names):
            raise GazeassistError(f"keypoint names repeat: {names}", column="name")
    n = len(names)
    start, end = fixations.start_s, fixations.end_s
    mid = 0.5 * (start + end)
    if m and (keypoints.timestamp_s.max() < start.min() or keypoints.timestamp_s.min() > end.max()):
        raise GazeassistError(
            f"keypoint timestamps [{keypoints.timestamp_s.min():.3f}, {keypoints.timestamp_s.max():.3f}] s do not "
            f"overlap the fixations [{start.min():.3f}, {end.max():.3f}] s (different clocks?)",
            column="timestamp_s",
        )

    # ---- gaze: mean of the sample rays inside each fixation
    gaze_ray = np.full((m, 3), np.nan)
    if m and len(gaze):
        rays = camera.pixels_to_rays(gaze.xy_px)
        valid = np.all(np.isfinite(rays), axis=1)
        shortcut = _gaze_index_shortcut(fixations, gaze)
        if shortcut is not None:
            r = np.where(valid[:, None], rays, 0.0)
            cs = np.concatenate([np.zeros((1, 3)), np.cumsum(r, axis=0)])
            cc = np.concatenate([[0.0], np.cumsum(valid)])
            s, c = cs[shortcut[1]] - cs[shortcut[0]], cc[shortcut[1]] - cc[shortcut[0]]
        else:
            s, c = _interval_means(gaze.timestamp_s, rays, start, end, valid)
        gaze_ray[c > 0] = _normalise(s[c > 0])
        outside = (end < gaze.timestamp_s[0]) | (start > gaze.timestamp_s[-1])
    else:
        outside = np.ones(m, dtype=bool)
    no_gaze = ~np.all(np.isfinite(gaze_ray), axis=1)
    if no_gaze.any():
        own = camera.pixels_to_rays(np.column_stack([fixations.x_px, fixations.y_px])[no_gaze])
        gaze_ray[no_gaze] = own
        n_out = int((no_gaze & outside).sum())
        n_lost = int((no_gaze & ~outside).sum())
        parts = []
        if n_out:
            parts.append(f"{n_out} lie outside the gaze time range")
        if n_lost:
            parts.append(f"{n_lost} contain no gaze sample with a position")
        still = int((~np.all(np.isfinite(gaze_ray), axis=1)).sum())
        msg = f"{int(no_gaze.sum())} of {m} fixations have no gaze samples ({', '.join(parts)}); their own x_px, y_px is used"
        if still:
            msg += f"; {still} have no position at all and are labelled 'none'"
        warnings.warn(msg, DataWarning, stacklevel=3)

    # ---- keypoints: mean ray over the frames inside each fixation
    if frame_tolerance_s is None:
        ut = np.unique(keypoints.timestamp_s)
        frame_tolerance_s = float(np.median(np.diff(ut))) if len(ut) > 1 else 0.0
    kp_ray = np.full((m, n, 3), np.nan)
    n_unplaced = 0
    for k, name in enumerate(names):
        t_k, xy_k = tracks[name]
        r_k = camera.pixels_to_rays(xy_k)
        # A row without a ray (NaN pixels, or outside the distortion model) is a frame in
        # which the keypoint is not visible; left in, it would poison the cumulative sums
        # for every later fixation.
        placed = np.all(np.isfinite(r_k), axis=1)
        if not placed.all():
            n_unplaced += int((~placed).sum())
            t_k, r_k = t_k[placed], r_k[placed]
        s, c = _interval_means(t_k, r_k, start, end)
        kp_ray[c > 0, k] = _normalise(s[c > 0])
        empty = np.flatnonzero(c == 0)
        if empty.size and len(t_k):
            j = np.clip(np.searchsorted(t_k, mid[empty]), 1, len(t_k) - 1) if len(t_k) > 1 else np.zeros(empty.size, int)
            if len(t_k) > 1:
                left_closer = np.abs(t_k[j - 1] - mid[empty]) <= np.abs(t_k[j] - mid[empty])
                j = np.where(left_closer, j - 1, j)
            near = np.abs(t_k[j] - mid[empty]) <= frame_tolerance_s
            kp_ray[empty[near], k] = r_k[j[near]]

    if n_unplaced:
        warnings.warn(
            f"{n_unplaced} keypoint row(s) have no position (NaN, or outside the camera model); "
            "those keypoints count as not visible in those frames",
            DataWarning,
            stacklevel=3,
        )

    # ---- chain links
    link = np.zeros(m, dtype=bool)
    if m > 1:
        link[1:] = True
        if max_gap_s is not None:
            link[1:] &= (start[1:] - end[:-1]) <= max_gap_s
        if segment is not None:
            seg = np.asarray(segment)
            link[1:] &= seg[1:] == seg[:-1]
    out = FixationRays(tuple(names), mid, gaze_ray, kp_ray, link)

    vis = out.visible
    if m:
        none_visible = ~vis.any(axis=1)
        if none_visible.any():
            warnings.warn(
                f"{int(none_visible.sum())} of {m} fixations have no visible keypoint during them; they are labelled 'none'",
                DataWarning,
                stacklevel=3,
            )
        never = [names[k] for k in range(n) if not vis[:, k].any()]
        if never:
            warnings.warn(
                f"keypoint(s) {never} are never visible during any fixation; they are never chosen",
                DataWarning,
                stacklevel=3,
            )
    return out


def compute_features(
    fixations: Fixations,
    gaze: GazeSamples,
    keypoints: KeypointTracks,
    camera: CameraModel,
    **options,
) -> FixationFeatures:
    """:func:`fixation_rays` then both features; ``options`` go to :func:`fixation_rays`."""
    return features_from_rays(fixation_rays(fixations, gaze, keypoints, camera, **options))
