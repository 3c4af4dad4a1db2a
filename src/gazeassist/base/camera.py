"""Pinhole camera model with OpenCV radial or fisheye distortion.

Conventions (DESIGN.md): image pixels have their origin at the top-left corner, x right,
y down (OpenCV). Camera rays are unit 3-vectors with x right, y down, z forward.

The distortion math is OpenCV's own (``cv2.projectPoints``, ``cv2.undistortPoints`` and
their ``cv2.fisheye`` twins), which is also what Pupil Labs' software uses for its scene
cameras, so rays computed here agree with Pupil's ``gaze_point_3d``.

Loaders for files (canonical JSON, Pupil ``world.intrinsics``, Neon ``scene_camera.json``)
live in :mod:`gazeassist.io.camera_files`.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from gazeassist.base.errors import DataWarning, GazeassistError

#: Distortion models understood, and the coefficient counts each accepts.
RADIAL_COEFFS = (0, 4, 5, 8)
FISHEYE_COEFFS = (4,)
#: Stop criteria for the iterative undistortion: (type, max iterations, epsilon); the type is
#: cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS (3), written out so that importing this
#: module does not import OpenCV (only distorted cameras need it; see :func:`_cv2`).
_UNDISTORT_CRITERIA = (3, 50, 1e-10)


def _cv2():
    """OpenCV, imported on first use (about 25 ms that pinhole-only work never pays)."""
    import cv2

    return cv2
#: An undistorted point is accepted when it re-distorts to within this distance of the
#: observed one, in normalised image coordinates (about 1e-6 px for f ~ 1000 px).
_UNDISTORT_TOL = 1e-9
_NEWTON_STEPS = 30


def _distort_xy(x, y, k, model: str, sqrt=np.sqrt, atan=np.arctan):
    """Distort normalised undistorted coordinates (OpenCV's formulas): one implementation for
    arrays (numpy functions, the default) and plain floats (``sqrt=math.sqrt, atan=math.atan``).

    ``k``: the 4 fisheye coefficients, or the 8 radial ones (OpenCV order, zero-padded).
    """
    r2 = x * x + y * y
    if model == "fisheye":
        k1, k2, k3, k4 = k
        r = sqrt(r2)
        theta = atan(r)
        t2 = theta * theta
        theta_d = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        # theta_d / r -> 1 on the axis; r + (r == 0) avoids 0 / 0 for arrays and floats alike.
        scale = theta_d / (r + (r == 0)) + (r == 0) * (1.0 - theta_d)
        return x * scale, y * scale
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    return xd, yd


def _coeffs(dist: np.ndarray, model: str) -> tuple[float, ...]:
    """The coefficient tuple :func:`_distort_xy` takes (radial padded to 8)."""
    if model == "fisheye":
        return tuple(float(v) for v in dist)
    k = np.zeros(8)
    k[: dist.size] = dist
    return tuple(float(v) for v in k)


def _distort_normalized(xy: np.ndarray, dist: np.ndarray, model: str) -> np.ndarray:
    """Apply the distortion to (n, 2) normalised undistorted coordinates x/z, y/z (OpenCV's formulas)."""
    xd, yd = _distort_xy(xy[:, 0], xy[:, 1], _coeffs(dist, model), model)
    return np.column_stack([xd, yd])


@lru_cache(maxsize=64)
def _fold_radius(dist: tuple[float, ...], model: str) -> float:
    """Largest normalised radius r = |(x/z, y/z)| up to which the radial distortion is monotonic.

    Beyond it the distortion polynomial folds back (and may even flip sign), so rays out
    there would land on pixels that belong to other rays: those rays and pixels are
    outside what the calibration describes. Tangential terms are small and ignored here.
    """
    d = np.asarray(dist, dtype=np.float64)
    if model == "fisheye":
        theta = np.linspace(0.0, np.pi / 2, 20001)
        t2 = theta * theta
        k1, k2, k3, k4 = d
        g = theta * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))
        bad = np.flatnonzero(np.diff(g) <= 0)
        if bad.size == 0:
            return float("inf")
        return float(np.tan(theta[bad[0]]))
    k = np.zeros(8)
    k[: d.size] = d
    k1, k2, _, _, k3, k4, k5, k6 = k
    r = np.linspace(0.0, 20.0, 200001)  # 20 = 87 degrees off axis
    r2 = r * r
    den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    g = r * (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / np.where(den > 0, den, np.nan)
    bad = np.flatnonzero(~(np.diff(g) > 0))
    return float("inf") if bad.size == 0 else float(r[bad[0]])


def _jacobian(u: np.ndarray, dist: np.ndarray, model: str, h: float = 1e-7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Central-difference Jacobian of the distortion at (n, 2) normalised points ``u``:
    the columns d/dx and d/dy, (n, 2) each, and the determinant (n,); ``h`` is the step
    in normalised units."""
    fx = (_distort_normalized(u + [h, 0.0], dist, model) - _distort_normalized(u - [h, 0.0], dist, model)) / (2 * h)
    fy = (_distort_normalized(u + [0.0, h], dist, model) - _distort_normalized(u - [0.0, h], dist, model)) / (2 * h)
    return fx, fy, fx[:, 0] * fy[:, 1] - fy[:, 0] * fx[:, 1]


def _newton_undistort(target: np.ndarray, start: np.ndarray, dist: np.ndarray, model: str) -> tuple[np.ndarray, np.ndarray]:
    """Solve distort(u) = target by damped Newton steps from ``start``; returns (u, ok).

    ``ok`` is False where no undistorted point re-distorts onto the target, or where the
    solution lies beyond the fold of the distortion polynomial (Jacobian determinant <= 0):
    such pixels are outside the region the calibration describes.
    """
    u = start.copy()
    for _ in range(_NEWTON_STEPS):
        f = _distort_normalized(u, dist, model) - target
        if np.all(np.abs(f) < _UNDISTORT_TOL * 1e-2):
            break
        fx, fy, det = _jacobian(u, dist, model)
        safe = np.where(np.abs(det) > 1e-12, det, np.nan)
        step = np.column_stack([(fy[:, 1] * f[:, 0] - fy[:, 0] * f[:, 1]) / safe, (-fx[:, 1] * f[:, 0] + fx[:, 0] * f[:, 1]) / safe])
        # Damping keeps a step from jumping over the fold into the spurious outer branch.
        norm = np.linalg.norm(u, axis=1) + 0.1
        too_big = np.linalg.norm(step, axis=1) > 0.5 * norm
        step[too_big] *= (0.5 * norm[too_big] / np.linalg.norm(step[too_big], axis=1))[:, None]
        u = u - np.nan_to_num(step)
    f = _distort_normalized(u, dist, model) - target
    _, _, det = _jacobian(u, dist, model)
    inside = np.linalg.norm(u, axis=1) < _fold_radius(tuple(dist.tolist()), model)
    ok = np.all(np.isfinite(u), axis=1) & (np.linalg.norm(f, axis=1) < _UNDISTORT_TOL) & (det > 0) & inside
    return u, ok


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a camera: image size, camera matrix K and distortion.

    Attributes
    ----------
    width, height: image size, pixels.
    K: (3, 3) camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]], pixels; the skew s is
        honoured everywhere (p = K (x_d, y_d, 1)), though OpenCV's own functions ignore it.
    dist: distortion coefficients. ``radial``: OpenCV order (k1, k2, p1, p2[, k3[, k4, k5,
        k6]]), 0, 4, 5 or 8 values. ``fisheye``: (k1, k2, k3, k4).
    model: ``"radial"`` or ``"fisheye"``.
    """

    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray = field(default_factory=lambda: np.zeros(0))
    model: str = "radial"

    def __post_init__(self) -> None:
        K = np.asarray(self.K, dtype=np.float64)
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if K.shape != (3, 3) or not np.all(np.isfinite(K)):
            raise GazeassistError(f"camera matrix K must be a finite 3x3 matrix, got {K.tolist()}", column="K")
        if K[0, 0] <= 0 or K[1, 1] <= 0:
            raise GazeassistError(f"focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}", column="K")
        for name in ("width", "height"):
            v = getattr(self, name)
            # A size of 1280.7 or True would otherwise become 1280 or 1 without a word.
            whole = isinstance(v, (int, np.integer)) or (isinstance(v, (float, np.floating)) and np.isfinite(v) and v == int(v))
            if isinstance(v, (bool, np.bool_)) or not whole or int(v) <= 0:
                raise GazeassistError(f"malformed {name}: image size must be positive whole numbers of pixels, got {v!r}", column=name)
        if self.model not in ("radial", "fisheye"):
            raise GazeassistError(f"camera model must be 'radial' or 'fisheye', got '{self.model}'", column="model")
        allowed = RADIAL_COEFFS if self.model == "radial" else FISHEYE_COEFFS
        if self.model == "fisheye" and dist.size == 0:
            dist = np.zeros(4)
        if dist.size not in allowed:
            raise GazeassistError(
                f"{self.model} distortion takes {' or '.join(map(str, allowed))} coefficients, got {dist.size}",
                column="dist",
            )
        if not np.all(np.isfinite(dist)):
            raise GazeassistError("distortion coefficients must be finite", column="dist")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def pinhole(cls, width: int, height: int, f_px: float, cx_px: float | None = None, cy_px: float | None = None) -> "CameraModel":
        """An undistorted camera with square pixels; principal point at the centre by default."""
        cx = width / 2.0 if cx_px is None else cx_px
        cy = height / 2.0 if cy_px is None else cy_px
        return cls(width, height, np.array([[f_px, 0, cx], [0, f_px, cy], [0, 0, 1.0]]))

    @classmethod
    def from_screen(cls, width_px: int, height_px: int, width_m: float, height_m: float, distance_m: float) -> "CameraModel":
        """A screen seen from ``distance_m`` as a pinhole camera (eye at the screen centre's normal).

        The focal length in pixels is the viewing distance divided by the pixel pitch,
        separately per axis, so screen-based eye-tracking data (e.g. Lund 2013: 1024x768 px
        on 0.38x0.30 m at 0.67 m) runs through the same ray-based code as head-mounted data.
        """
        for name, v in (("width_px", width_px), ("height_px", height_px), ("width_m", width_m), ("height_m", height_m), ("distance_m", distance_m)):
            try:
                ok = bool(np.isfinite(float(v)) and float(v) > 0)
            except (TypeError, ValueError):
                ok = False
            if not ok:
                raise GazeassistError(f"screen geometry: {name} must be a positive number, got {v!r}", column=name)
        fx = distance_m / (width_m / width_px)
        fy = distance_m / (height_m / height_px)
        K = np.array([[fx, 0, width_px / 2.0], [0, fy, height_px / 2.0], [0, 0, 1.0]])
        return cls(int(width_px), int(height_px), K)

    # ------------------------------------------------------------------ properties
    @property
    def resolution(self) -> tuple[int, int]:
        """(width, height) in pixels."""
        return (self.width, self.height)

    @property
    def fx(self) -> float:
        """Horizontal focal length, pixels."""
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        """Vertical focal length, pixels."""
        return float(self.K[1, 1])

    # ------------------------------------------------------------------ projections
    @property
    def undistorted(self) -> bool:
        """True for a plain pinhole camera (radial model without non-zero coefficients)."""
        return self.model == "radial" and (self.dist.size == 0 or not np.any(self.dist))

    def _normalize(self, x_px, y_px):
        """Pixels -> normalised (distorted) coordinates through K^-1, skew K[0, 1] included.

        Arrays or plain floats. The one place the pixel -> normalised step is written.
        """
        K = self.K
        ny = (y_px - K[1, 2]) / K[1, 1]
        if K[0, 1] != 0.0:
            x_px = x_px - K[0, 1] * ny
        return (x_px - K[0, 2]) / K[0, 0], ny

    def pixels_to_rays(self, xy_px: np.ndarray) -> np.ndarray:
        """Unit camera rays (x right, y down, z forward) through pixel positions.

        Parameters
        ----------
        xy_px: (n, 2) or (2,) pixel positions; NaN rows give NaN rays, and so do pixels
            that no ray reaches under the distortion model (image corners of strongly
            distorted lenses; counted in a DataWarning).

        Returns
        -------
        (n, 3) or (3,) unit vectors.
        """
        xy = np.asarray(xy_px, dtype=np.float64)
        single = xy.ndim == 1
        xy = np.atleast_2d(xy)
        if xy.shape[-1] != 2:
            raise ValueError(f"pixels_to_rays expects (n, 2) pixels, got shape {xy.shape}")
        out = self.pixel_columns_to_rays(xy[:, 0], xy[:, 1])
        return out[0] if single else out

    def pixel_columns_to_rays(self, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
        """:meth:`pixels_to_rays` on two (n,) pixel columns: (n, 3) unit rays (NaN: none).

        The pinhole path works on whole columns without masking (NaN pixels give NaN rays
        by themselves), which on hours of gaze is several times faster than the general path.
        """
        x = np.asarray(x_px, dtype=np.float64)
        y = np.asarray(y_px, dtype=np.float64)
        n = len(x)
        if self.undistorted:
            # K^-1 in place, column by column (the arithmetic of _normalize without temporaries).
            K = self.K
            rays = np.empty((n, 3))
            np.subtract(y, K[1, 2], out=rays[:, 1])
            rays[:, 1] /= K[1, 1]
            np.subtract(x, K[0, 2], out=rays[:, 0])
            if K[0, 1] != 0.0:
                rays[:, 0] -= K[0, 1] * rays[:, 1]
            rays[:, 0] /= K[0, 0]
            rays[:, 2] = 1.0
            norm = np.sqrt(np.einsum("ij,ij->i", rays, rays))
            with np.errstate(invalid="ignore"):
                rays /= norm[:, None]
            inf = np.isinf(norm)  # an infinite pixel has no ray (NaN pixels give NaN already)
            if inf.any():
                rays[inf] = np.nan
            return rays
        out = np.full((n, 3), np.nan)
        ok = np.isfinite(x) & np.isfinite(y)
        if ok.any():
            norm = self._undistort(x[ok], y[ok])
            rays = np.column_stack([norm, np.ones(len(norm))])
            out[ok] = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        return out

    def _undistort(self, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
        """Distorted pixels -> (n, 2) normalised undistorted coordinates (NaN where none).

        OpenCV's undistortion is a fixed-point iteration that diverges near the image
        corners of strongly distorted lenses (e.g. Pupil Core's default world camera) and
        then returns points that are off by up to hundreds of pixels without saying so.
        Every result is therefore checked by distorting it again; points that miss are
        re-solved by Newton's method, and points no ray can reach (outside the region
        the calibration describes) become NaN and are counted in a DataWarning.

        OpenCV reads only fx, fy, cx, cy of K (it ignores the skew K[0, 1]); the pixels
        are therefore de-skewed first (:meth:`_normalize`) and handed to OpenCV with a
        skew-free K, which is the full pinhole model p = K (x_d, y_d, 1).
        """
        tx, ty = self._normalize(x_px, y_px)
        target = np.column_stack([tx, ty])
        K0 = self.K.copy()
        K0[0, 1] = 0.0
        pts = np.ascontiguousarray((target * [K0[0, 0], K0[1, 1]] + K0[:2, 2]).reshape(-1, 1, 2))
        cv2 = _cv2()
        if self.model == "fisheye":
            norm = cv2.fisheye.undistortPoints(pts, K0, self.dist, criteria=_UNDISTORT_CRITERIA)
        else:
            norm = cv2.undistortPoints(pts, K0, self.dist, criteria=_UNDISTORT_CRITERIA)
        norm = norm.reshape(-1, 2)
        fold = _fold_radius(tuple(self.dist.tolist()), self.model)
        miss = ~(np.linalg.norm(_distort_normalized(norm, self.dist, self.model) - target, axis=1) < _UNDISTORT_TOL)
        miss |= ~(np.linalg.norm(norm, axis=1) < fold)
        if miss.any():
            fixed, good = _newton_undistort(target[miss], target[miss], self.dist, self.model)
            fixed[~good] = np.nan
            norm[miss] = fixed
            if not good.all():
                warnings.warn(
                    f"{int((~good).sum())} of {len(norm)} pixel positions lie outside the region the camera's "
                    f"distortion model describes (no ray maps onto them); their rays are NaN",
                    DataWarning,
                    stacklevel=4,
                )
        return norm

    def ray_function(self) -> "PixelRays":
        """A per-sample pixel -> ray function on plain floats (see :class:`PixelRays`)."""
        return PixelRays(self)

    def rays_to_pixels(self, rays: np.ndarray, *, strict: bool = False) -> np.ndarray:
        """Pixel positions of camera-frame directions or points (x right, y down, z forward).

        Parameters
        ----------
        rays: (n, 3) or (3,) directions (need not be unit) or 3-D points in the camera frame.
            Rows with z <= 0 (behind the camera) or NaN give NaN pixels.
        strict: also give NaN for rays beyond the radius where the distortion polynomial
            folds back. Such rays are outside the calibrated field of view, yet OpenCV's
            formula (and so Pupil's own ``norm_pos``) puts some of them on pixels inside
            the image, where they would pose as other rays. Default False: agree with
            OpenCV ``projectPoints``; use True to place scene objects in the image.

        Returns
        -------
        (n, 2) or (2,) pixels.
        """
        r = np.asarray(rays, dtype=np.float64)
        single = r.ndim == 1
        r = np.atleast_2d(r)
        if r.shape[-1] != 3:
            raise ValueError(f"rays_to_pixels expects (n, 3) rays, got shape {r.shape}")
        out = np.full((len(r), 2), np.nan)
        ok = np.all(np.isfinite(r), axis=1) & (r[:, 2] > 0)
        if strict and np.any(self.dist) and ok.any():
            # Rays beyond the fold of the distortion polynomial would land on other rays' pixels.
            fold = _fold_radius(tuple(self.dist.tolist()), self.model)
            with np.errstate(invalid="ignore", divide="ignore"):
                ok &= np.hypot(r[:, 0], r[:, 1]) / r[:, 2] < fold
        if ok.any():
            pts = np.ascontiguousarray(r[ok].reshape(-1, 1, 3))
            zero = np.zeros(3)
            # OpenCV ignores the skew K[0, 1]: project with a skew-free K, then add
            # skew * y_d (y_d = (v - cy) / fy), which is p = K (x_d, y_d, 1).
            K0 = self.K.copy()
            K0[0, 1] = 0.0
            if self.model == "fisheye":
                px, _ = _cv2().fisheye.projectPoints(pts, zero, zero, K0, self.dist)
            elif self.undistorted:
                norm = r[ok, :2] / r[ok, 2:3]
                px = norm * np.array([self.fx, self.fy]) + self.K[:2, 2]
            else:
                px, _ = _cv2().projectPoints(pts, zero, zero, K0, self.dist)
            px = np.asarray(px, dtype=np.float64).reshape(-1, 2)
            if self.K[0, 1] != 0.0:
                px[:, 0] += self.K[0, 1] * (px[:, 1] - self.K[1, 2]) / self.K[1, 1]
            out[ok] = px
        return out[0] if single else out

    def in_image(self, xy_px: np.ndarray) -> np.ndarray:
        """(n,) bool: pixel positions ((n, 2) or (2,), pixels) inside the image bounds."""
        xy = np.atleast_2d(np.asarray(xy_px, dtype=np.float64))
        return (xy[:, 0] >= 0) & (xy[:, 0] < self.width) & (xy[:, 1] >= 0) & (xy[:, 1] < self.height)

    def to_dict(self) -> dict:
        """The canonical JSON form: ``{"width", "height", "K", "dist", "model"}``."""
        return {
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
            "model": self.model,
        }


#: Error (normalised units) at which the per-sample path stops: 1e-11, 100x below the batch
#: path's own acceptance (``_UNDISTORT_TOL``). The error after a Newton step with the map's
#: Jacobian is estimated as q x the residual before it, q the step's contraction: measured
#: when the sample took two steps (carried along with the cached start), else assumed
#: _Q_UNKNOWN (p99 over the images of the Pupil, Neon and fisheye test cameras; median 1e-4).
_STREAM_TOL = 1e-11
_Q_UNKNOWN = 1e-3
_Q_FLOOR = 1e-5
#: Largest move (normalised units, ~2 px) from the last sample for the cached Newton start.
_CACHE_STEP = 2e-3
#: Grid step of the undistortion map of :class:`PixelRays`, pixels.
MAP_STEP_PX = 8.0
#: The map covers the image plus this fraction of its size on every side.
MAP_MARGIN = 0.15


class PixelRays:
    """Pixel -> unit ray for one sample at a time, on plain Python floats (streaming).

    The same model as :meth:`CameraModel.pixels_to_rays`, at a few microseconds per call:
    a pinhole camera is K^-1 (skew included) and a normalisation. A distorted camera
    would cost an OpenCV call and its checks per sample (65-80 us); instead a map of the
    exact undistorted coordinates on an 8 px grid over the image (+15 % margin) is made
    once, with the same checked undistortion as the batch path. A sample starts from the
    last sample's solution moved by the Jacobian when the gaze moved less than ~2 px (a
    cached Newton start: most samples, outside saccades), else from the bilinear
    interpolation of the map, and takes Newton steps on the distortion formula
    itself (:func:`_distort_xy`, plain floats), with the map's (interpolated) gradient as
    the inverse Jacobian, until its estimated error is below 1e-11 (normalised units, ~1e-8
    px; 100x below the batch path's own acceptance): one evaluation of the distortion from
    a cached start, two from the map (1.4 on average on synthetic 120 Hz gaze). Pixels in a cell none of whose
    corners the model reaches are NaN at once; pixels outside the map, in a cell at the edge
    of the reachable region, or that do not converge go through :meth:`CameraModel.pixels_to_rays`.

    Call it: ``rx, ry, rz = rays(x_px, y_px)`` (NaN pixels give NaN).
    """

    def __init__(self, camera: CameraModel) -> None:
        self.camera = camera
        K = camera.K
        self._fx, self._fy, self._s = float(K[0, 0]), float(K[1, 1]), float(K[0, 1])
        self._cx, self._cy = float(K[0, 2]), float(K[1, 2])
        self._pinhole = camera.undistorted
        if self._pinhole:
            return
        self._k = _coeffs(camera.dist, camera.model)
        self._model = camera.model
        h = MAP_STEP_PX
        mx, my = MAP_MARGIN * camera.width, MAP_MARGIN * camera.height
        self._x0, self._y0 = -mx, -my
        nx = int(np.ceil((camera.width + 2 * mx) / h)) + 1
        ny = int(np.ceil((camera.height + 2 * my) / h)) + 1
        gx = self._x0 + h * np.arange(nx)
        gy = self._y0 + h * np.arange(ny)
        X, Y = np.meshgrid(gx, gy)  # (ny, nx)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataWarning)  # unreachable corners: NaN nodes, fallback
            r = camera.pixel_columns_to_rays(X.ravel(), Y.ravel())
        u = (r[:, 0] / r[:, 2]).reshape(ny, nx)
        v = (r[:, 1] / r[:, 2]).reshape(ny, nx)
        # Inverse Jacobian d(u, v)/d(x_n, y_n) in normalised distorted units, from the map.
        tx, ty = camera._normalize(X, Y)
        du_dy, du_dx = np.gradient(u, axis=(0, 1))
        dv_dy, dv_dx = np.gradient(v, axis=(0, 1))
        dtx_dy, dtx_dx = np.gradient(tx, axis=(0, 1))
        dty_dy, dty_dx = np.gradient(ty, axis=(0, 1))
        # chain rule: d(u)/d(t) = d(u)/d(pixel) . d(pixel)/d(t), with d(t)/d(pixel) constant (K^-1)
        det_t = dtx_dx * dty_dy - dtx_dy * dty_dx
        a = (du_dx * dty_dy - du_dy * dty_dx) / det_t
        b = (-du_dx * dtx_dy + du_dy * dtx_dx) / det_t
        c = (dv_dx * dty_dy - dv_dy * dty_dx) / det_t
        d = (-dv_dx * dtx_dy + dv_dy * dtx_dx) / det_t
        self._nx, self._ny = nx, ny
        self._inv_h = 1.0 / h
        # Flat Python lists: indexing them per sample is several times cheaper than numpy.
        self._u = u.ravel().tolist()
        self._v = v.ravel().tolist()
        self._last = None  # (target x, y, solution u, v, Jacobian a, b, c, d) of the last sample
        self._a, self._b = a.ravel().tolist(), b.ravel().tolist()
        self._c, self._d = c.ravel().tolist(), d.ravel().tolist()

    def __call__(self, x_px: float, y_px: float) -> tuple[float, float, float]:
        ny_ = (y_px - self._cy) / self._fy
        nx_ = (x_px - self._cx - self._s * ny_) / self._fx
        if self._pinhole:
            norm = math.sqrt(nx_ * nx_ + ny_ * ny_ + 1.0)
            return nx_ / norm, ny_ / norm, 1.0 / norm
        last = self._last
        if last is not None and -_CACHE_STEP < nx_ - last[0] < _CACHE_STEP and -_CACHE_STEP < ny_ - last[1] < _CACHE_STEP:
            # Cached Newton start: the previous sample's solution moved by the Jacobian. Gaze
            # moves a pixel or less between samples outside saccades, so this start is ~1e-8
            # off and one step finishes it.
            tx, ty, u, v, a, b, c, d, q = last
            ex, ey = nx_ - tx, ny_ - ty
            u += a * ex + b * ey
            v += c * ex + d * ey
        else:
            fx_ = (x_px - self._x0) * self._inv_h
            fy_ = (y_px - self._y0) * self._inv_h
            if not (0.0 <= fx_ < self._nx - 1 and 0.0 <= fy_ < self._ny - 1):  # also False for NaN
                return self._exact(x_px, y_px)
            i, j = int(fx_), int(fy_)
            ax, ay = fx_ - i, fy_ - j
            k0 = j * self._nx + i
            k1 = k0 + self._nx
            # Bilinear weights of the four nodes around the pixel.
            w00, w01, w10, w11 = (1 - ax) * (1 - ay), ax * (1 - ay), (1 - ax) * ay, ax * ay
            k01, k11 = k0 + 1, k1 + 1
            U, V = self._u, self._v
            u = U[k0] * w00 + U[k01] * w01 + U[k1] * w10 + U[k11] * w11
            v = V[k0] * w00 + V[k01] * w01 + V[k1] * w10 + V[k11] * w11
            if u != u or v != v:
                # A cell with every corner beyond the model's reach: no ray reaches it (the
                # reachable region is a smooth disk-like image, far larger than a cell).
                if U[k0] != U[k0] and U[k01] != U[k01] and U[k1] != U[k1] and U[k11] != U[k11]:
                    return math.nan, math.nan, math.nan
                return self._exact(x_px, y_px)
            A, B, C, D = self._a, self._b, self._c, self._d
            a = A[k0] * w00 + A[k01] * w01 + A[k1] * w10 + A[k11] * w11
            b = B[k0] * w00 + B[k01] * w01 + B[k1] * w10 + B[k11] * w11
            c = C[k0] * w00 + C[k01] * w01 + C[k1] * w10 + C[k11] * w11
            d = D[k0] * w00 + D[k01] * w01 + D[k1] * w10 + D[k11] * w11
            q = _Q_UNKNOWN
        k, model = self._k, self._model
        e_prev = 0.0
        for _ in range(8):
            xd, yd = _distort_xy(u, v, k, model, math.sqrt, math.atan)
            ex, ey = xd - nx_, yd - ny_
            u -= a * ex + b * ey
            v -= c * ex + d * ey
            e = abs(ex) if abs(ex) > abs(ey) else abs(ey)
            if e_prev > 0.0:
                q = e / e_prev  # the contraction of a step here, measured
            # The step just taken leaves about q of the residual e.
            if e * q < _STREAM_TOL:
                self._last = (nx_, ny_, u, v, a, b, c, d, q if q > _Q_FLOOR else _Q_FLOOR)
                norm = math.sqrt(u * u + v * v + 1.0)
                return u / norm, v / norm, 1.0 / norm
            e_prev = e
        self._last = None
        return self._exact(x_px, y_px)

    def _exact(self, x_px: float, y_px: float) -> tuple[float, float, float]:
        r = self.camera.pixel_columns_to_rays(np.array([x_px], dtype=np.float64), np.array([y_px], dtype=np.float64))[0]
        return float(r[0]), float(r[1]), float(r[2])
