"""Camera pose from synthetic corners with a known pose: exact recovery, honest covariance, RANSAC, one tag."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.camera import CameraModel
from gazeassist.scene.detect import TagDetections
from gazeassist.scene.pose import estimate_camera_pose

from scene_testutil import CAMERA, corners_seen, table_layout, true_pose


def _errors(est, c, R):
    return np.linalg.norm(est.position_m - c), (Rotation.from_quat(est.rotation_xyzw) * Rotation.from_matrix(R).inv()).magnitude()


@pytest.mark.parametrize(
    "camera",
    [
        pytest.param(CAMERA, id="radial"),
        pytest.param(CameraModel.pinhole(1280, 720, 700.0), id="pinhole"),
        pytest.param(CameraModel(width=1280, height=720, K=CAMERA.K, dist=np.array([0.05, -0.01, 0.0, 0.0]), model="fisheye"), id="fisheye"),
    ],
)
def test_exact_corners_give_the_exact_pose(camera):
    lay = table_layout()
    c, R = true_pose(0.3)
    est = estimate_camera_pose(corners_seen(lay, c, R, camera), lay, camera)
    assert est.ok and est.n_tags == len(lay) and est.n_inliers == 4 * len(lay)
    e_p, e_r = _errors(est, c, R)
    assert e_p < 1e-6 and e_r < 1e-6
    assert est.rms_px < 1e-3


def test_covariance_matches_the_spread_under_pixel_noise():
    """Normalised estimation error squared averages the 6 degrees of freedom when the
    covariance is honest (0.8 px corner noise, above the 0.3 px floor)."""
    lay = table_layout()
    c, R = true_pose(0.0)
    clean = corners_seen(lay, c, R)
    rng = np.random.default_rng(1)
    nees = []
    for _ in range(200):
        det = TagDetections(clean.ids, clean.corners_px + rng.normal(0, 0.8, clean.corners_px.shape))
        est = estimate_camera_pose(det, lay, CAMERA)
        err = np.concatenate([est.position_m - c, (Rotation.from_quat(est.rotation_xyzw) * Rotation.from_matrix(R).inv()).as_rotvec()])
        nees.append(err @ np.linalg.solve(est.covariance, err))
    assert 4.5 < np.mean(nees) < 8.0


def test_ransac_drops_a_misplaced_tag():
    lay = table_layout()
    c, R = true_pose(0.0)
    det = corners_seen(lay, c, R)
    corners = det.corners_px.copy()
    corners[3] += [35.0, -20.0]  # one tag decoded where it is not
    est = estimate_camera_pose(TagDetections(det.ids, corners), lay, CAMERA)
    assert est.ok and est.n_inliers == 4 * (len(lay) - 1)
    e_p, e_r = _errors(est, c, R)
    assert e_p < 1e-5 and e_r < 1e-5


def test_one_tag_uses_the_prior_between_the_two_planar_solutions():
    lay = table_layout(edge_m=0.05)
    c, R = true_pose(0.0)
    det = corners_seen(lay, c, R, ids=[lay.ids[5]])
    rng = np.random.default_rng(3)
    det = TagDetections(det.ids, det.corners_px + rng.normal(0, 0.3, det.corners_px.shape))
    with_prior = estimate_camera_pose(det, lay, CAMERA, prior_rotation=Rotation.from_matrix(R))
    assert with_prior.ok and with_prior.n_tags == 1
    assert np.isfinite(with_prior.ambiguity)
    assert _errors(with_prior, c, R)[1] < np.deg2rad(3.0)
    # one small tag: the covariance says the pose is far less certain than with twelve
    many = estimate_camera_pose(corners_seen(lay, c, R), lay, CAMERA)
    assert np.trace(with_prior.covariance[:3, :3]) > 20 * np.trace(many.covariance[:3, :3])


def test_no_known_tag_gives_no_pose():
    lay = table_layout()
    assert not estimate_camera_pose(TagDetections.empty(), lay, CAMERA).ok
    c, R = true_pose(0.0)
    det = corners_seen(lay, c, R, ids=[lay.ids[0]])
    foreign = TagDetections(np.array([999]), det.corners_px)
    est = estimate_camera_pose(foreign, lay, CAMERA)
    assert not est.ok and "no layout tag" in est.reason and np.all(np.isnan(est.position_m))
