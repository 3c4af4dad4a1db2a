"""Feature math against hand-computed cases, including the |cos| pitfall (DESIGN.md 1, 2)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.labeling.features import position_distance, rotation_between, rotation_distance, velocity_distance


def ray(yaw_deg: float, pitch_deg: float = 0.0) -> np.ndarray:
    """Unit ray turned yaw about the camera y axis, then pitch about x (z forward)."""
    return Rotation.from_euler("yx", [yaw_deg, pitch_deg], degrees=True).apply([0.0, 0.0, 1.0])


@pytest.mark.parametrize("theta_deg", [0.0, 0.5, 10.0, 90.0, 180.0])
def test_position_is_one_minus_cos(theta_deg):
    assert position_distance(ray(0), ray(theta_deg)) == pytest.approx(1 - np.cos(np.deg2rad(theta_deg)), abs=1e-15)


def test_position_keeps_precision_for_tiny_angles():
    theta = 1e-7  # rad: 1 − a·b would round to 0 or to a multiple of 1.1e-16
    a = np.array([0.0, 0.0, 1.0])
    b = np.array([np.sin(theta), 0.0, np.cos(theta)])
    assert position_distance(a, b) == pytest.approx(theta**2 / 2, rel=1e-6)


def test_position_argmin_picks_nearest_while_abs_cos_picks_farthest():
    gaze = ray(0)
    kps = np.stack([ray(2.0), ray(60.0), ray(25.0)])
    assert int(np.argmin(position_distance(gaze, kps))) == 0
    # The seed's |cos θ| is a similarity: minimising it selects the farthest keypoint.
    assert int(np.argmin(np.abs(kps @ gaze))) == 1


def test_position_broadcasts_and_propagates_nan():
    gaze = np.stack([ray(0), ray(10)])
    kps = np.stack([[ray(0), ray(10)], [ray(0), [np.nan] * 3]])
    p = position_distance(gaze[:, None], kps)
    assert p.shape == (2, 2)
    assert p[0, 0] == 0 and p[1, 0] == pytest.approx(1 - np.cos(np.deg2rad(10)))
    assert np.isnan(p[1, 1])


def test_rotation_between_maps_a_onto_b_with_the_angle_between():
    a = np.stack([ray(0), ray(10, 5), ray(-30, 20)])
    b = np.stack([ray(20), ray(10, 5), ray(40, -10)])
    r = rotation_between(a, b)
    np.testing.assert_allclose(r.apply(a), b, atol=1e-12)
    expected = np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))
    np.testing.assert_allclose(r.magnitude(), expected, atol=1e-12)
    assert r.magnitude()[1] == 0.0


def test_rotation_between_antiparallel_is_half_turn():
    a = np.array([[0.0, 0.0, 1.0]])
    r = rotation_between(a, -a)
    assert r.magnitude()[0] == pytest.approx(np.pi)
    np.testing.assert_allclose(r.apply(a), -a, atol=1e-12)


def test_rotation_distance_hand_cases():
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    quarter_z = Rotation.from_euler("z", 90, degrees=True).as_quat()  # (0, 0, sin45, cos45)
    assert rotation_distance(ident, ident) == 0.0
    assert rotation_distance(ident, -ident) == 0.0  # q and −q are the same rotation
    assert rotation_distance(ident, quarter_z) == pytest.approx(0.5)  # 1 − cos²45°
    phi = np.deg2rad(3.0)
    q = Rotation.from_rotvec([0, phi, 0]).as_quat()
    assert rotation_distance(ident, q) == pytest.approx(np.sin(phi / 2) ** 2, rel=1e-9)
    assert rotation_distance(ident, q) == pytest.approx((phi / 2) ** 2, rel=1e-3)


def test_velocity_zero_for_the_keypoint_that_moved_like_the_gaze():
    # Gaze moves from ray A to ray B. Keypoint 0 was at A and is now at B; keypoint 1 sits
    # still at C; keypoint 2 went from D to E along another direction.
    A, B, C, D, E = ray(0), ray(15), ray(-20), ray(5, 10), ray(5, -5)
    prev_kp = np.stack([A, C, D])
    kp = np.stack([B, C, E])
    v = velocity_distance(A, B, prev_kp, kp)
    assert v.shape == (3, 3)
    assert v[0, 0] == pytest.approx(0.0, abs=1e-15)
    assert np.all(np.delete(v.ravel(), 0) > 1e-4)


def test_velocity_hand_value_same_axis():
    # δf: 0° -> 15° about y; from keypoint 0 (at 0°) to keypoint 1 (at 10°): rotation of
    # 10° about the same axis, so d_v = sin²(5° / 2).
    v = velocity_distance(ray(0), ray(15), np.stack([ray(0), ray(0)]), np.stack([ray(0), ray(10)]))
    assert v[0, 1] == pytest.approx(np.sin(np.deg2rad(2.5)) ** 2, rel=1e-9)
    assert v[0, 0] == pytest.approx(np.sin(np.deg2rad(7.5)) ** 2, rel=1e-9)


def test_velocity_uses_the_gaze_rotation_not_the_gaze_position():
    # Same gaze *displacement* at two different places in the image gives the same
    # feature against keypoints with the same displacement: it is a rotation between
    # the mean gaze rays of fixations t−1 and t (δf_t), not a position (δp_t).
    v1 = velocity_distance(ray(0), ray(10), np.stack([ray(0)]), np.stack([ray(8)]))
    v2 = velocity_distance(ray(20), ray(30), np.stack([ray(20)]), np.stack([ray(28)]))
    assert v1[0, 0] == pytest.approx(v2[0, 0], rel=1e-9)


def test_velocity_vectorised_matches_single_and_nan_for_invisible():
    rng = np.random.default_rng(0)
    def rays(shape):
        r = rng.normal(size=shape + (3,)) * 0.2
        r[..., 2] = 1.0
        return r / np.linalg.norm(r, axis=-1, keepdims=True)
    g0, g1, k0, k1 = rays((6,)), rays((6,)), rays((6, 4)), rays((6, 4))
    k1[2, 3] = np.nan
    batch = velocity_distance(g0, g1, k0, k1)
    for t in range(6):
        np.testing.assert_allclose(batch[t], velocity_distance(g0[t], g1[t], k0[t], k1[t]), equal_nan=True)
    assert np.all(np.isnan(batch[2, :, 3])) and np.all(np.isfinite(batch[2, :, :3]))


def test_velocity_closed_form_equals_explicit_scipy_rotations():
    # The feature avoids building the n² keypoint rotations; check it against doing so.
    rng = np.random.default_rng(7)
    def rays(shape):
        r = rng.normal(size=shape + (3,)) * 0.5
        r[..., 2] = 1.0
        return r / np.linalg.norm(r, axis=-1, keepdims=True)
    m, n = 20, 5
    g0, g1, k0, k1 = rays((m,)), rays((m,)), rays((m, n)), rays((m, n))
    fast = velocity_distance(g0, g1, k0, k1)
    q_f = rotation_between(g0, g1).as_quat()
    for t in range(m):
        for i in range(n):
            for j in range(n):
                q_k = rotation_between(k0[t, i], k1[t, j]).as_quat()[0]
                assert fast[t, i, j] == pytest.approx(rotation_distance(q_f[t], q_k), abs=1e-12)


def test_minimal_rotation_quat_matches_scipy():
    from gazeassist.labeling.features import minimal_rotation_quat

    a = np.stack([ray(0), ray(10, 5), ray(-30, 20), ray(3)])
    b = np.stack([ray(20), ray(10, 5), ray(40, -10), ray(3.0000001)])
    q = minimal_rotation_quat(a, b)
    ref = rotation_between(a, b).as_quat()
    np.testing.assert_allclose(np.abs(np.sum(q * ref, axis=1)), 1.0, atol=1e-12)  # same rotation
    np.testing.assert_allclose(Rotation.from_quat(q).apply(a), b, atol=1e-12)
    # The single-pair path (streaming) is the same formula.
    for i in range(len(a)):
        np.testing.assert_allclose(minimal_rotation_quat(a[i], b[i]), q[i], atol=1e-15)
    # NaN rays (a fixation without gaze) give NaN, not an exception.
    assert np.all(np.isnan(minimal_rotation_quat(np.full(3, np.nan), b[0])))


def test_several_antiparallel_pairs_are_half_turns_about_orthogonal_axes():
    a = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.6, 0.0, 0.8]])
    r = rotation_between(a, -a)
    np.testing.assert_allclose(r.magnitude(), np.pi, atol=1e-12)
    np.testing.assert_allclose(r.apply(a), -a, atol=1e-12)
    axes = r.as_rotvec() / np.pi
    np.testing.assert_allclose(np.einsum("ij,ij->i", axes, a), 0.0, atol=1e-12)
