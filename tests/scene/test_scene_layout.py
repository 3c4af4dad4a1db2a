"""Tag layout and scene object files: round trip, corner geometry, errors that name file and column."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gazeassist.base.errors import GazeassistError
from gazeassist.scene.layout import (
    TagLayout,
    read_scene_objects,
    read_tag_layout,
    tag_corners_local,
    write_scene_objects,
    write_tag_layout,
)


def _layout():
    rot = Rotation.from_euler("xyz", [[0, 0, 0], [0, 0, 90], [10, -20, 30]], degrees=True).as_quat()
    return TagLayout("tag36h11", 0.05, np.array([3, 7, 11]), np.array([[0.1, -0.3, 0.0], [0.2, -0.4, 0.0], [0.0, 0.1, 0.2]]), rot)


def test_layout_round_trip(tmp_path):
    lay = _layout()
    back = read_tag_layout(write_tag_layout(lay, tmp_path / "tags.toml"))
    assert back.family == lay.family and back.edge_m == lay.edge_m
    np.testing.assert_array_equal(back.ids, lay.ids)
    np.testing.assert_allclose(back.positions_m, lay.positions_m, atol=1e-9)
    np.testing.assert_allclose(back.corners_m(), lay.corners_m(), atol=1e-9)


def test_corners_follow_opencv_order_in_the_tag_frame():
    c = tag_corners_local(0.1)
    # top-left, top-right, bottom-right, bottom-left with x right, y up
    np.testing.assert_allclose(c[:, :2], [[-0.05, 0.05], [0.05, 0.05], [0.05, -0.05], [-0.05, -0.05]])
    lay = _layout()
    corners = lay.corners_m([7])[0]  # turned 90 deg about z: the tag's x is the base's y
    np.testing.assert_allclose(corners[1] - corners[0], [0.0, 0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(corners.mean(axis=0), [0.2, -0.4, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("text", "column"),
    [
        pytest.param('family = "tag36h11"\n[[tag]]\nid = 1\nposition_m = [0, 0, 0]\n', "edge_m", id="no-edge"),
        pytest.param('edge_m = 0.05\n[[tag]]\nid = 1\nposition_m = [0, 0]\n', "position_m", id="short-position"),
        pytest.param('edge_m = 0.05\n[[tag]]\nid = 1\nposition_m = [0, 0, 0]\nrotation_xyzw = [0, 0, 0, 2]\n', "rotation_xyzw", id="not-unit"),
        pytest.param('edge_m = 0.05\nfamily = "qr"\n[[tag]]\nid = 1\nposition_m = [0, 0, 0]\n', "family", id="family"),
        pytest.param('edge_m = 0.05\n[[tag]]\nid = 1\nposition_m = [0, 0, 0]\n[[tag]]\nid = 1\nposition_m = [1, 0, 0]\n', "id", id="duplicate-id"),
        pytest.param('edge_m = 0.05\n', "tag", id="no-tags"),
        pytest.param('edge_m = 0.05\nframe = "camera"\n[[tag]]\nid = 1\nposition_m = [0, 0, 0]\n', "frame", id="frame"),
    ],
)
def test_bad_layouts_name_file_and_column(tmp_path, text, column):
    p = tmp_path / "tags.toml"
    p.write_text(text)
    with pytest.raises(GazeassistError) as info:
        read_tag_layout(p)
    assert info.value.column == column and info.value.file == str(p)


def test_scene_objects_round_trip_and_errors(tmp_path):
    objs = {"morsel_0": np.array([0.01, -0.42, 0.015]), "obstacle": np.array([0.1, -0.2, 0.05])}
    back = read_scene_objects(write_scene_objects(objs, tmp_path / "scene.toml"))
    assert list(back) == list(objs)
    np.testing.assert_allclose(back["obstacle"], objs["obstacle"])
    bad = tmp_path / "bad.toml"
    bad.write_text("[objects.m]\nposition_m = [1, 2]\n")
    with pytest.raises(GazeassistError, match="position_m"):
        read_scene_objects(bad)
    with pytest.raises(GazeassistError, match="not found"):
        read_scene_objects(tmp_path / "missing.toml")
