"""Tag detection on the official tag36h11 sheet (read in place): ids and the corner order, pinned."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gazeassist.scene.detect import TagDetector

#: The sheet's grid: 4 columns x 6 rows, tag k at row k // 4, column k % 4; each tag's black
#: square is 256 px (8 modules of 32 px) with its top-left pixel at (128 + 384 c, 128 + 384 r).
SHEET_NAME = "apriltags_tag36h11_0-23.png"


@pytest.fixture(scope="module")
def sheet(shared_file):
    path = shared_file("pupil/" + SHEET_NAME)
    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


def test_every_tag_on_the_sheet_is_found(sheet):
    det = TagDetector().detect(sheet)
    np.testing.assert_array_equal(det.ids, np.arange(24))


def test_corner_order_on_the_official_sheet(sheet):
    """OpenCV's corner 0 is the printed square's bottom-right: the sheet shows each marker
    turned half a turn against cv2.aruco's canonical image, and corners run clockwise on the
    page from there (bottom-right, bottom-left, top-left, top-right)."""
    det = TagDetector(refine="none").detect(sheet)
    for k, corners in zip(det.ids, det.corners_px):
        r, c = divmod(int(k), 4)
        x0, y0 = 128 + 384 * c, 128 + 384 * r
        x1, y1 = x0 + 255, y0 + 255  # the square's last pixel
        expected = np.array([[x1, y1], [x0, y1], [x0, y0], [x1, y0]], dtype=float)
        np.testing.assert_allclose(corners, expected, atol=1.0, err_msg=f"tag {k}")


def test_sheet_tags_are_the_canonical_markers_turned_half_a_turn(sheet):
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    for k in (0, 5, 23):
        r, c = divmod(k, 4)
        x0, y0 = 128 + 384 * c, 128 + 384 * r
        printed = cv2.resize(sheet[y0 : y0 + 256, x0 : x0 + 256], (8, 8), interpolation=cv2.INTER_AREA) > 128
        canonical = dictionary.generateImageMarker(k, 8) > 128
        assert np.array_equal(np.rot90(canonical, 2), printed)
        assert not np.array_equal(canonical, printed)


def test_generated_marker_corner_zero_is_top_left():
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    img = cv2.copyMakeBorder(cv2.resize(dictionary.generateImageMarker(7, 8), (160, 160), interpolation=cv2.INTER_NEAREST),
                             40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    det = TagDetector().detect(cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    assert det.ids.tolist() == [7]
    np.testing.assert_allclose(det.corners_px[0], [[40, 40], [199, 40], [199, 199], [40, 199]], atol=1.0)


def test_ids_outside_the_layout_are_counted_not_returned(sheet):
    d = TagDetector(ids=[1, 2, 3])
    det = d.detect(sheet)
    assert det.ids.tolist() == [1, 2, 3]
    assert d.n_foreign == 21


def test_blank_image_has_no_tags():
    det = TagDetector().detect(np.full((100, 120), 200, np.uint8))
    assert len(det) == 0 and det.corners_px.shape == (0, 4, 2)
