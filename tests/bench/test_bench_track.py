"""Image corruptions of the tracking benchmark, and the rotation error it reports."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.bench.track import CORRUPTIONS, corrupt, rotation_error_deg


@pytest.mark.parametrize("kind", [c for c in CORRUPTIONS if c != "none"])
def test_corruptions_change_the_frame_but_not_its_shape(kind):
    rng = np.random.default_rng(0)
    img = np.zeros((120, 160, 3), np.uint8)
    img[40:80, 60:100] = 255
    out = corrupt(img, kind, rng, 3)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert np.count_nonzero(out != img) > 100


def test_blur_spreads_an_edge():
    img = np.zeros((60, 60, 3), np.uint8)
    img[:, 30:] = 255
    out = corrupt(img, "blur", np.random.default_rng(0), 0)
    row = out[30, :, 0].astype(int)
    assert ((row > 10) & (row < 245)).sum() >= 4


def test_rotation_error_in_degrees():
    a = Rotation.from_euler("z", [[0], [10], [30]], degrees=True).as_quat()
    b = Rotation.from_euler("z", [[0], [0], [0]], degrees=True).as_quat()
    np.testing.assert_allclose(rotation_error_deg(a, b), [0, 10, 30], atol=1e-9)
    assert np.isnan(rotation_error_deg(np.full((1, 4), np.nan), b[:1])[0])
