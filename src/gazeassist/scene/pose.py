"""World-camera pose from detected tags: one PnP over every visible corner.

The corners of all tags the layout knows are undistorted through the camera model
(:meth:`CameraModel.pixels_to_rays`, which handles the radial and fisheye models and
refuses pixels beyond the lens's fold) and solved together in normalised coordinates:

- two or more tags: ``cv2.solvePnPRansac`` (a misdecoded or badly localised tag is an
  outlier), then Levenberg-Marquardt refinement (``cv2.solvePnPRefineLM``) on the inliers;
- one tag: ``cv2.solvePnPGeneric`` with ``SOLVEPNP_IPPE_SQUARE``, which returns both
  poses a small square allows (the planar ambiguity); the one nearer a prior rotation
  (the tracker's prediction) wins when their reprojection errors are alike, else the better fit;
- no tag: no pose.

The pose is the camera centre ``position_m`` in the base frame and the camera->base
rotation (``p_base = R @ p_cam + c``; camera x right, y down, z forward). Its covariance
(6x6 over ``[dc (m), dtheta (rad)]`` with ``R_true = exp(dtheta) R``, dtheta in the base
frame) is ``sigma^2 (J^T J)^-1`` from the Jacobian of the normalised reprojection, sigma
from the residuals (not below ``min_sigma_px``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.scene.detect import TagDetections
from gazeassist.scene.layout import TagLayout, tag_corners_local

_EYE = np.eye(3)
#: OpenCV's default LM stop (20 iterations, eps 1.2e-7) halts short of the optimum in
#: normalised coordinates (residuals ~1e-3): errors came out 1.25x the least-squares ones.
_LM_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-14)


@dataclass(frozen=True)
class CameraPoseEstimate:
    """One frame's camera pose from tags (or why there is none).

    Attributes
    ----------
    ok: a pose was found.
    position_m: (3,) camera centre, base frame (NaN when not ok).
    rotation_xyzw: (4,) camera->base rotation (NaN when not ok).
    covariance: (6, 6) over ``[dc_m, dtheta_rad]`` (NaN when not ok).
    n_tags: layout tags seen. n_points: corners used. n_inliers: corners kept by RANSAC.
    rms_px: reprojection RMS over the inliers, pixels.
    ambiguity: for one tag, the ratio of the two IPPE solutions' errors (<= 1; near 1 = ambiguous); NaN otherwise.
    reason: why not ok ("" when ok).
    """

    ok: bool
    position_m: np.ndarray
    rotation_xyzw: np.ndarray
    covariance: np.ndarray
    n_tags: int
    n_points: int
    n_inliers: int
    rms_px: float
    ambiguity: float = float("nan")
    reason: str = ""

    @classmethod
    def failed(cls, reason: str, n_tags: int = 0, n_points: int = 0) -> "CameraPoseEstimate":
        nan3 = np.full(3, np.nan)
        return cls(False, nan3, np.full(4, np.nan), np.full((6, 6), np.nan), n_tags, n_points, 0, float("nan"), reason=reason)

    @property
    def rotation(self) -> Rotation:
        return Rotation.from_quat(self.rotation_xyzw)


def project_normalized(points_m: np.ndarray, position_m: np.ndarray, R_cam_to_base: np.ndarray) -> np.ndarray:
    """(n, 2) normalised image coordinates (x/z, y/z) of base-frame points; (n, 3) camera-frame points as second value."""
    p_cam = (np.asarray(points_m) - position_m) @ R_cam_to_base  # R^T (X - c), row-wise
    return p_cam[:, :2] / p_cam[:, 2:3], p_cam


def pose_jacobian(points_m: np.ndarray, position_m: np.ndarray, R_cam_to_base: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(2n, 6) Jacobian of the normalised projections w.r.t. ``[dc, dtheta]`` (central differences)."""
    J = np.empty((2 * len(points_m), 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = h
        out = []
        for s in (1.0, -1.0):
            c = position_m + s * d[:3]
            R = Rotation.from_rotvec(s * d[3:]).as_matrix() @ R_cam_to_base
            out.append(project_normalized(points_m, c, R)[0].ravel())
        J[:, k] = (out[0] - out[1]) / (2 * h)
    return J


def _undistort_jacobians(camera: CameraModel, px: np.ndarray, norm: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """(n, 2, 2) d(normalised coordinates)/d(pixel) at each corner.

    The inverse of the forward lens Jacobian d(pixel)/d(normalised) (central differences
    through :meth:`CameraModel.rays_to_pixels`, one batched projection): the same matrix as
    differencing the undistortion, at a fraction of its cost.
    """
    n = len(norm)
    base = np.column_stack([norm, np.ones(n)])
    pts = []
    for k in range(2):
        for sgn in (1.0, -1.0):
            q = base.copy()
            q[:, k] += sgn * h
            pts.append(q)
    xy = camera.rays_to_pixels(np.concatenate(pts)).reshape(4, n, 2)
    D = np.empty((n, 2, 2))
    D[:, :, 0] = (xy[0] - xy[1]) / (2 * h)
    D[:, :, 1] = (xy[2] - xy[3]) / (2 * h)
    A = np.full((n, 2, 2), np.nan)
    det = D[:, 0, 0] * D[:, 1, 1] - D[:, 0, 1] * D[:, 1, 0]
    ok = np.isfinite(det) & (np.abs(det) > 1e-12)
    A[ok] = np.linalg.inv(D[ok])
    A[~ok] = np.eye(2) / max(camera.fx, camera.fy)
    return A


def _from_cv(rvec: np.ndarray, tvec: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(camera centre, camera->base matrix) from OpenCV's object->camera ``rvec, tvec``."""
    R_co = cv2.Rodrigues(np.asarray(rvec, dtype=np.float64))[0]
    R = R_co.T
    return -R @ np.asarray(tvec, dtype=np.float64).reshape(3), R


def _to_cv(position_m: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    R_co = R.T
    return cv2.Rodrigues(R_co)[0], (-R_co @ position_m).reshape(3, 1)


def estimate_camera_pose(
    detections: TagDetections,
    layout: TagLayout,
    camera: CameraModel,
    *,
    prior_rotation: Rotation | None = None,
    ransac_px: float = 3.0,
    max_rms_px: float = 4.0,
    min_sigma_px: float = 0.3,
    ambiguity_ratio: float = 0.6,
) -> CameraPoseEstimate:
    """The camera pose from one frame's detections (see the module docstring).

    Parameters
    ----------
    detections: tags found in the frame; ids not in ``layout`` are ignored.
    layout: where the tags are.
    camera: intrinsics of the frames.
    prior_rotation: expected camera->base rotation (e.g. the tracker's prediction), to
        pick between the two poses a single tag allows.
    ransac_px: RANSAC inlier threshold, pixels.
    max_rms_px: a solution with a larger inlier reprojection RMS is rejected, pixels.
    min_sigma_px: floor of the corner noise used for the covariance, pixels.
    ambiguity_ratio: with one tag, when the better IPPE solution's error is more than this
        share of the other's, the prior decides.
    """
    rows = [k for k, i in enumerate(detections.ids) if layout.index(int(i)) is not None]
    n_tags = len(rows)
    if n_tags == 0:
        return CameraPoseEstimate.failed("no layout tag in view")
    ids = detections.ids[rows]
    px = detections.corners_px[rows].reshape(-1, 2)
    obj = layout.corners_m(ids).reshape(-1, 3)
    rays = camera.pixels_to_rays(px)
    good = np.all(np.isfinite(rays), axis=1) & (rays[:, 2] > 0)
    if n_tags == 1 and not good.all():
        return CameraPoseEstimate.failed("the tag's corners cannot be undistorted", 1, int(good.sum()))
    obj, rays, px = obj[good], rays[good], px[good]
    img = rays[:, :2] / rays[:, 2:3]
    f = 0.5 * (camera.fx + camera.fy)  # pixels per normalised unit, for thresholds
    n_points = len(img)
    if n_points < 4:
        return CameraPoseEstimate.failed("fewer than 4 usable corners", n_tags, n_points)
    ambiguity = float("nan")
    if n_tags == 1:
        local = tag_corners_local(layout.edge_m)
        n_sol, rvecs, tvecs, errs = cv2.solvePnPGeneric(
            local, np.ascontiguousarray(img.reshape(-1, 1, 2)), _EYE, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
        )
        if n_sol == 0:
            return CameraPoseEstimate.failed("PnP found no solution", 1, n_points)
        k = layout.index(int(ids[0]))
        R_bt = Rotation.from_quat(layout.rotations_xyzw[k]).as_matrix()
        p_t = layout.positions_m[k]
        cands = []
        for rv, tv, e in zip(rvecs, tvecs, np.ravel(errs)):
            c_t, R_t = _from_cv(rv, tv)  # camera in the tag's frame
            cands.append((float(e), R_bt @ c_t + p_t, R_bt @ R_t))
        cands.sort(key=lambda x: x[0])
        best = 0
        if len(cands) > 1:
            ambiguity = cands[0][0] / max(cands[1][0], 1e-15)
            if prior_rotation is not None and ambiguity > ambiguity_ratio:
                P = prior_rotation.as_matrix()
                angles = [np.arccos(np.clip((np.trace(P.T @ R) - 1) / 2, -1, 1)) for _, _, R in cands]
                best = int(np.argmin(angles))
        _, c, R = cands[best]
        inliers = np.arange(n_points)
    else:
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj, np.ascontiguousarray(img.reshape(-1, 1, 2)), _EYE, None,
            reprojectionError=ransac_px / f, confidence=0.999, iterationsCount=200, flags=cv2.SOLVEPNP_SQPNP,
        )
        if not ok or inl is None or len(inl) < 4:
            return CameraPoseEstimate.failed("RANSAC found no consistent pose", n_tags, n_points)
        inliers = np.asarray(inl).reshape(-1)
        # RANSAC's inliers agree with a model from a minimal sample; good corners far from
        # that sample fail its threshold (about 3 of 48 at 0.8 px noise, and the pose came
        # out 1.3x worse). Re-select the inliers against the refined pose, and refit.
        for _ in range(2):
            rvec, tvec = cv2.solvePnPRefineLM(obj[inliers], img[inliers].reshape(-1, 1, 2), _EYE, None, rvec, tvec, criteria=_LM_CRITERIA)
            c, R = _from_cv(rvec, tvec)
            proj_all, _ = project_normalized(obj, c, R)
            again = np.flatnonzero(np.linalg.norm(proj_all - img, axis=1) * f <= ransac_px)
            if len(again) < 4 or np.array_equal(again, inliers):
                break
            inliers = again
        else:
            rvec, tvec = cv2.solvePnPRefineLM(obj[inliers], img[inliers].reshape(-1, 1, 2), _EYE, None, rvec, tvec, criteria=_LM_CRITERIA)
            c, R = _from_cv(rvec, tvec)
    proj, p_cam = project_normalized(obj[inliers], c, R)
    if np.any(p_cam[:, 2] <= 0):
        return CameraPoseEstimate.failed("solution puts tags behind the camera", n_tags, n_points)
    # Residuals back in pixels through each corner's local undistortion Jacobian A
    # (d normalised / d pixel): the lens stretches pixel noise differently across the image.
    A = _undistort_jacobians(camera, px[inliers], img[inliers])
    r_norm = proj - img[inliers]
    r_px = np.linalg.solve(A, r_norm[..., None])[..., 0]
    rms = float(np.sqrt(np.mean(np.sum(r_px**2, axis=1))))
    if rms > max_rms_px:
        return CameraPoseEstimate.failed(f"reprojection RMS {rms:.1f} px above {max_rms_px} px", n_tags, n_points)
    dof = r_px.size - 6
    sigma_px = max(min_sigma_px, float(np.sqrt(np.sum(r_px**2) / dof)) if dof > 0 else min_sigma_px)
    # The solve weighs every corner alike in normalised coordinates; its covariance is the
    # sandwich (J^T J)^-1 J^T S J (J^T J)^-1 with S the corners' normalised noise sigma^2 A A^T.
    J = pose_jacobian(obj[inliers], c, R)
    bread = np.linalg.pinv(J.T @ J)
    S_blocks = sigma_px**2 * np.einsum("nij,nkj->nik", A, A)
    Jb = J.reshape(-1, 2, 6)
    meat = np.einsum("nai,nab,nbj->ij", Jb, S_blocks, Jb)
    cov = bread @ meat @ bread
    cov = 0.5 * (cov + cov.T)
    quat = Rotation.from_matrix(R).as_quat()
    return CameraPoseEstimate(True, c, quat, cov, n_tags, n_points, len(inliers), rms, ambiguity)
