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
call the same ones. Quaternions are in scipy's (x, y, z, w) order. The velocity feature
uses the closed-form quaternion of the minimal rotation between two rays
(:func:`minimal_rotation_quat`) and never builds the n² keypoint rotations as objects;
:func:`rotation_between` (:class:`scipy.spatial.transform.Rotation`, vectorised) is the
reference it is tested against and what the offset decoder uses.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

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


def _quat_one(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float, float]:
    """:func:`minimal_rotation_quat` of one pair of (3,) rays, as Python floats (x, y, z, w)."""
    ax, ay, az = a.tolist()
    bx, by, bz = b.tolist()
    one_c = 1.0 + ax * bx + ay * by + az * bz
    k = 1.0 / math.sqrt(2.0 * one_c) if one_c > 0 else math.nan
    return (ay * bz - az * by) * k, (az * bx - ax * bz) * k, (ax * by - ay * bx) * k, one_c * k


def minimal_rotation_quat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) of the minimal rotations taking unit rays a onto unit rays b.

    Closed form q = (a × b, 1 + a·b) / √(2(1 + a·b)), equal (up to sign) to
    ``rotation_between(a, b).as_quat()`` (tested); used where building scipy Rotation
    objects would dominate the cost (one fixation at a time in the streaming labeler).
    Antiparallel pairs (never two rays in front of a camera) give NaN.

    Parameters
    ----------
    a, b: (..., 3) unit rays.

    Returns
    -------
    (..., 4) unit quaternions, scipy's (x, y, z, w) order.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim == 1 and b.ndim == 1:
        # One pair (the streaming labeler's δf): the same formula on Python floats, which
        # skips a dozen tiny-array numpy calls.
        return np.array(_quat_one(a, b))
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    one_c = 1.0 + ax * bx + ay * by + az * bz
    with np.errstate(invalid="ignore", divide="ignore"):
        k = 1.0 / np.sqrt(2.0 * one_c)
        return np.stack([(ay * bz - az * by) * k, (az * bx - ax * bz) * k, (ax * by - ay * bx) * k, one_c * k], axis=-1)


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
    (m, n, n) or (n, n): ``[.., i, j]`` compares the gaze rotation δf (fixation t−1 to t)
    with the minimal rotation δk(i, j) taking keypoint i's ray at t−1 to keypoint j's ray
    at t. Dimensionless, in [0, 1].

    Notes
    -----
    Rotations are minimal rotations between rays, whose quaternion has the closed form
    q = (a × b, 1 + a·b) / √(2(1 + a·b)) (:func:`minimal_rotation_quat`). δf is built that
    way and the n² keypoint rotations are never materialised: with δf = (u, w)

        δf·q(i, j) = [a_i·(b_j × u) + w (1 + a_i·b_j)] / √(2(1 + a_i·b_j)),

    two (n, n) matrix products per transition. This equals
    ``rotation_distance(δf, rotation_between(a_i, b_j).as_quat())`` with scipy Rotation
    objects (tested to 1e-12) at a fraction of the cost, which the streaming labeler's
    latency needs.
    """
    g0 = np.asarray(prev_gaze_ray, dtype=np.float64)
    g1 = np.asarray(gaze_ray, dtype=np.float64)
    a = np.asarray(prev_keypoint_rays, dtype=np.float64)
    b = np.asarray(keypoint_rays, dtype=np.float64)
    if g0.ndim == 1 and g1.ndim == 1 and a.ndim == 2 and b.ndim == 2:
        return _velocity_one(g0, g1, a, b)
    q = minimal_rotation_quat(g0, g1)  # δf, NaN when a gaze ray is missing
    u = q[..., None, :3]  # (..., 1, 3)
    w = q[..., 3, None, None]  # (..., 1, 1)
    ux, uy, uz = u[..., 0], u[..., 1], u[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    b_cross_u = np.stack([by * uz - bz * uy, bz * ux - bx * uz, bx * uy - by * ux], axis=-1)
    bt = np.swapaxes(b, -1, -2)
    c = a @ bt  # a_i·b_j
    triple = a @ np.swapaxes(b_cross_u, -1, -2)  # a_i·(b_j × u) = u·(a_i × b_j)
    # 1 + a·b > 0 for any two rays in front of a camera; the floor guards the 180° case.
    one_c = np.maximum(1.0 + c, 1e-300)
    dot = (triple + w * one_c) / np.sqrt(2.0 * one_c)
    # (1 − dot)(1 + dot) is in [0, 1] up to rounding (|dot| <= 1 for unit quaternions).
    return np.maximum((1.0 - dot) * (1.0 + dot), 0.0)


def _velocity_one(g0: np.ndarray, g1: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`velocity_distance` of one transition ((3,) gaze rays, (n, 3) keypoint rays).

    The same formula in about a dozen numpy calls, which is what the streaming labeler's
    per-fixation latency is made of at n ~ 10 (call overhead, not arithmetic): δf as
    Python floats, a_i·(b_j × u) = (u × a_i)·b_j as one product with the cross-product
    matrix of u, and the elementwise steps in place. Equals the general path to rounding
    (about 1e-16; tested to 1e-12).
    """
    ux, uy, uz, w = _quat_one(g0, g1)  # δf, NaN when a gaze ray is missing
    # a @ cross_u = u × a_i row by row.
    cross_u = np.array([[0.0, uz, -uy], [-uz, 0.0, ux], [uy, -ux, 0.0]])
    bt = b.T
    one_c = a @ bt  # a_i·b_j
    dot = (a @ cross_u) @ bt  # a_i·(b_j × u)
    # 1 + a·b > 0 for any two rays in front of a camera; the floor guards the 180° case.
    one_c += 1.0
    np.maximum(one_c, 1e-300, out=one_c)
    dot += w * one_c
    one_c *= 2.0
    dot /= np.sqrt(one_c, out=one_c)
    # (1 − dot)(1 + dot) is in [0, 1] up to rounding (|dot| <= 1 for unit quaternions).
    np.subtract(1.0, dot, out=one_c)
    dot += 1.0
    dot *= one_c
    return np.maximum(dot, 0.0, out=dot)
