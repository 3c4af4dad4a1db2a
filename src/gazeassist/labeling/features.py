"""The two labeling features on 3-D camera rays: position (1 − cos θ) and velocity (d_v).

For fixation t and keypoint i (seed Sec. 4.3 / Appendix A, with DESIGN.md pitfalls 1 and 2):

- position ``p[t, i] = 1 − cos θ`` with θ the angle between the fixation's mean gaze ray
  and the keypoint's mean ray over the fixation. This is a *distance* (0 when aligned),
  growing like θ²/2. The seed writes ``|cos θ|``, a similarity: an argmin over it picks
  the *farthest* keypoint.
- velocity ``v[t, i, j] = d_v(δf_t, δk_t(i, j))`` with δf_t the rotation from the mean
  gaze ray of fixation t−1 to that of fixation t, δk_t(i, j) the rotation from keypoint i's
  ray at t−1 to keypoint j's ray at t, and ``d_v(p, q) = 1 − (p·q)²`` on unit quaternions,
  which grows like (φ/2)² in the angle φ between the rotations: the same quadratic scale as
  the position feature, so that gamma weighs commensurate quantities.

All functions broadcast over leading dimensions; batch labeling and the streaming labeler
call the same ones. Rotations are built with :class:`scipy.spatial.transform.Rotation`
(quaternions in scipy's (x, y, z, w) order).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: Fixations per block when building velocity features, bounding the memory of the
#: (block, n, n, 4) quaternion arrays.
_VELOCITY_BLOCK = 8192


def position_distance(gaze_ray: np.ndarray, keypoint_rays: np.ndarray) -> np.ndarray:
    """Position feature 1 − cos θ between unit rays (a distance, not the seed's |cos θ|).

    Parameters
    ----------
    gaze_ray: (..., 3) unit ray(s).
    keypoint_rays: (..., 3) unit ray(s), broadcast against ``gaze_ray``.

    Returns
    -------
    (...) values in [0, 2], dimensionless; ≈ θ²/2 for small θ (θ in radians).
    NaN where a ray is NaN (keypoint not visible).

    Notes
    -----
    Computed as |a − b|² / 2, which equals 1 − a·b for unit vectors but keeps full
    relative precision for the tiny angles that matter (1 − a·b cancels catastrophically).

    Examples
    --------
    >>> import numpy as np
    >>> a = np.array([0.0, 0.0, 1.0]); b = np.array([np.sin(0.1), 0.0, np.cos(0.1)])
    >>> bool(np.isclose(position_distance(a, b), 1 - np.cos(0.1)))
    True
    """
    d = np.asarray(gaze_ray, dtype=np.float64) - np.asarray(keypoint_rays, dtype=np.float64)
    return 0.5 * np.einsum("...k,...k->...", d, d)


def rotation_between(a: np.ndarray, b: np.ndarray) -> Rotation:
    """The minimal rotations taking unit rays ``a`` onto unit rays ``b`` (vectorised).

    Parameters
    ----------
    a, b: (k, 3) unit rays (finite). Antiparallel pairs get an arbitrary 180° axis.

    Returns
    -------
    A :class:`~scipy.spatial.transform.Rotation` of length k.
    """
    a = np.atleast_2d(np.asarray(a, dtype=np.float64))
    b = np.atleast_2d(np.asarray(b, dtype=np.float64))
    # Written out rather than np.cross, whose axis juggling dominates for small batches.
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    cross = np.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], axis=-1)
    s = np.sqrt(np.einsum("...k,...k->...", cross, cross))
    c = np.einsum("...k,...k->...", a, b)
    angle = np.arctan2(s, c)
    # rotvec = unit axis * angle = cross * (angle / |cross|); angle / s -> 1 as s -> 0.
    ok = s > 1e-300
    rotvec = cross * np.where(ok, angle / np.where(ok, s, 1.0), 1.0)[..., None]
    anti = ~ok & (c < 0)
    if anti.any():
        # Antiparallel rays: a half turn about any axis orthogonal to a.
        ortho = np.cross(a[anti], np.array([1.0, 0.0, 0.0]))
        small = np.linalg.norm(ortho, axis=-1) < 1e-6
        ortho[small] = np.cross(a[anti][small], np.array([0.0, 1.0, 0.0]))
        rotvec[anti] = np.pi * ortho / np.linalg.norm(ortho, axis=-1, keepdims=True)
    return Rotation.from_rotvec(rotvec)


def rotation_distance(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """d_v(p, q) = 1 − (p·q)² between unit quaternions (sign-invariant).

    Parameters
    ----------
    p, q: (..., 4) unit quaternions, any consistent component order (scipy: x, y, z, w).

    Returns
    -------
    (...) values in [0, 1], dimensionless; equals sin²(φ/2) ≈ (φ/2)² for the angle φ of
    the relative rotation p⁻¹q.

    Notes
    -----
    Evaluated as (|p − q|²/2)(|p + q|²/2) = (1 − p·q)(1 + p·q), which is exact for unit
    quaternions and avoids the cancellation of 1 − (p·q)² when p ≈ ±q.
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    dm = p - q
    dp = p + q
    return 0.25 * np.einsum("...k,...k->...", dm, dm) * np.einsum("...k,...k->...", dp, dp)


def velocity_distance(
    prev_gaze_ray: np.ndarray,
    gaze_ray: np.ndarray,
    prev_keypoint_rays: np.ndarray,
    keypoint_rays: np.ndarray,
) -> np.ndarray:
    """Velocity feature v[i, j] = d_v(δf, δk(i, j)) for one or many fixation transitions.

    Parameters
    ----------
    prev_gaze_ray, gaze_ray: (m, 3) or (3,) mean gaze rays of fixations t−1 and t.
    prev_keypoint_rays, keypoint_rays: (m, n, 3) or (n, 3) mean keypoint rays during
        fixations t−1 and t; NaN rows (not visible) give NaN features.

    Returns
    -------
    (m, n, n) or (n, n): ``[.., i, j]`` compares the gaze rotation with the rotation from
    keypoint i at t−1 to keypoint j at t. Dimensionless, in [0, 1].
    """
    g0 = np.asarray(prev_gaze_ray, dtype=np.float64)
    single = g0.ndim == 1
    g0 = np.atleast_2d(g0)
    g1 = np.atleast_2d(np.asarray(gaze_ray, dtype=np.float64))
    k0 = np.asarray(prev_keypoint_rays, dtype=np.float64)
    k1 = np.asarray(keypoint_rays, dtype=np.float64)
    if single:
        k0, k1 = k0[None], k1[None]
    m, n = k1.shape[0], k1.shape[1]
    out = np.full((m, n, n), np.nan)
    for lo in range(0, m, _VELOCITY_BLOCK):
        hi = min(m, lo + _VELOCITY_BLOCK)
        out[lo:hi] = _velocity_block(g0[lo:hi], g1[lo:hi], k0[lo:hi], k1[lo:hi])
    return out[0] if single else out


def velocity_distance_one(prev_gaze_ray: np.ndarray, gaze_ray: np.ndarray, prev_keypoint_rays: np.ndarray, keypoint_rays: np.ndarray) -> np.ndarray:
    """:func:`velocity_distance` for a single transition, with one Rotation call (streaming).

    Same math (:func:`rotation_between`, :func:`rotation_distance`), same result;
    ``(n, 3)`` keypoint rays with NaN rows for invisible keypoints; returns (n, n).
    """
    k0 = np.asarray(prev_keypoint_rays, dtype=np.float64)
    k1 = np.asarray(keypoint_rays, dtype=np.float64)
    n = len(k1)
    if not (np.isfinite(prev_gaze_ray[0]) and np.isfinite(gaze_ray[0])):
        return np.full((n, n), np.nan)
    # Every (i, j) pair plus the gaze pair in one Rotation; NaN rays (invisible keypoints)
    # give NaN quaternions and so NaN features, as in the batch path.
    a = np.empty((n * n + 1, 3))
    b = np.empty((n * n + 1, 3))
    a[0], b[0] = prev_gaze_ray, gaze_ray
    a[1:] = np.repeat(k0, n, axis=0)
    b[1:] = np.tile(k1, (n, 1))
    bad = ~(np.isfinite(a[:, 0]) & np.isfinite(b[:, 0]))
    if bad.any():
        a[bad] = b[bad] = (0.0, 0.0, 1.0)
    q = rotation_between(a, b).as_quat()
    out = rotation_distance(q[0], q[1:])
    out[bad[1:]] = np.nan
    return out.reshape(n, n)


def _velocity_block(g0: np.ndarray, g1: np.ndarray, k0: np.ndarray, k1: np.ndarray) -> np.ndarray:
    m, n = k1.shape[0], k1.shape[1]
    out = np.full((m, n, n), np.nan)
    gaze_ok = np.all(np.isfinite(g0), axis=1) & np.all(np.isfinite(g1), axis=1)
    if not gaze_ok.any():
        return out
    q_gaze = np.full((m, 4), np.nan)
    q_gaze[gaze_ok] = rotation_between(g0[gaze_ok], g1[gaze_ok]).as_quat()
    # All (i at t−1) x (j at t) pairs in one vectorised Rotation.
    a = np.broadcast_to(k0[:, :, None, :], (m, n, n, 3))
    b = np.broadcast_to(k1[:, None, :, :], (m, n, n, 3))
    ok = np.all(np.isfinite(a), axis=-1) & np.all(np.isfinite(b), axis=-1) & gaze_ok[:, None, None]
    if ok.any():
        q_kp = rotation_between(a[ok], b[ok]).as_quat()
        qg = np.broadcast_to(q_gaze[:, None, None, :], (m, n, n, 4))[ok]
        out[ok] = rotation_distance(qg, q_kp)
    return out
