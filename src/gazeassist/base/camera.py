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

from dataclasses import dataclass, field

import cv2
import numpy as np

from gazeassist.base.errors import GazeassistError

#: Distortion models understood, and the coefficient counts each accepts.
RADIAL_COEFFS = (0, 4, 5, 8)
FISHEYE_COEFFS = (4,)
#: Stop criteria for the iterative undistortion: (type, max iterations, epsilon).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)


@dataclass(frozen=True)
class CameraModel:
    """Intrinsics of a camera: image size, camera matrix K and distortion.

    Attributes
    ----------
    width, height: image size, pixels.
    K: (3, 3) camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], pixels.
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
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise GazeassistError(f"image size must be positive, got {self.width}x{self.height}", column="width")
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
            if not (np.isfinite(v) and v > 0):
                raise GazeassistError(f"screen geometry: {name} must be positive, got {v}", column=name)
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
        return float(self.K[0, 0])

    @property
    def fy(self) -> float:
        return float(self.K[1, 1])

    # ------------------------------------------------------------------ projections
    def pixels_to_rays(self, xy_px: np.ndarray) -> np.ndarray:
        """Unit camera rays (x right, y down, z forward) through pixel positions.

        Parameters
        ----------
        xy_px: (n, 2) or (2,) pixel positions; NaN rows give NaN rays.

        Returns
        -------
        (n, 3) or (3,) unit vectors.
        """
        xy = np.asarray(xy_px, dtype=np.float64)
        single = xy.ndim == 1
        xy = np.atleast_2d(xy)
        if xy.shape[-1] != 2:
            raise ValueError(f"pixels_to_rays expects (n, 2) pixels, got shape {xy.shape}")
        out = np.full((len(xy), 3), np.nan)
        ok = np.all(np.isfinite(xy), axis=1)
        if ok.any():
            pts = np.ascontiguousarray(xy[ok].reshape(-1, 1, 2))
            if self.model == "fisheye":
                norm = cv2.fisheye.undistortPoints(pts, self.K, self.dist, criteria=_UNDISTORT_CRITERIA)
            elif self.dist.size == 0 or not np.any(self.dist):
                norm = (pts - self.K[:2, 2]) / np.array([self.fx, self.fy])
            else:
                norm = cv2.undistortPoints(pts, self.K, self.dist, criteria=_UNDISTORT_CRITERIA)
            norm = norm.reshape(-1, 2)
            rays = np.column_stack([norm, np.ones(len(norm))])
            out[ok] = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        return out[0] if single else out

    def rays_to_pixels(self, rays: np.ndarray) -> np.ndarray:
        """Pixel positions of camera-frame directions or points (x right, y down, z forward).

        Parameters
        ----------
        rays: (n, 3) or (3,) directions (need not be unit) or 3-D points in the camera frame.
            Rows with z <= 0 (behind the camera) or NaN give NaN pixels.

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
        if ok.any():
            pts = np.ascontiguousarray(r[ok].reshape(-1, 1, 3))
            zero = np.zeros(3)
            if self.model == "fisheye":
                px, _ = cv2.fisheye.projectPoints(pts, zero, zero, self.K, self.dist)
            elif self.dist.size == 0 or not np.any(self.dist):
                norm = r[ok, :2] / r[ok, 2:3]
                px = norm * np.array([self.fx, self.fy]) + self.K[:2, 2]
            else:
                px, _ = cv2.projectPoints(pts, zero, zero, self.K, self.dist)
            out[ok] = np.asarray(px).reshape(-1, 2)
        return out[0] if single else out

    def in_image(self, xy_px: np.ndarray) -> np.ndarray:
        """(n,) bool: pixel positions inside the image bounds."""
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
