"""Camera files: canonical JSON, Pupil world.intrinsics (msgpack), Neon scene_camera.json."""

from __future__ import annotations

import json

import msgpack
import numpy as np
import pytest

from gazeassist.base import CameraModel, GazeassistError
from gazeassist.io.camera_files import NEON_SCENE_RESOLUTION, load_camera, save_camera

K_720 = [[829.3510515270362, 0.0, 659.9293047259697], [0.0, 799.5709408845464, 373.0776462356668], [0.0, 0.0, 1.0]]
DIST_720 = [-0.43738542863224966, 0.190570781428104, -0.00125233833830639, 0.0018723428760170056, -0.039219091259637684, 0.0, 0.0, 0.0]
K_1080 = [[1101.42, 0.0, 961.1], [0.0, 1101.18, 530.2], [0.0, 0.0, 1.0]]
DIST_1080 = [-0.0548, 0.0180, -0.0202, 0.0065]


def pupil_entry(K, dist, res, cam_type):
    # Exactly what Pupil Capture writes: dist_coefs nested one level, resolution a list.
    return {"camera_matrix": K, "dist_coefs": [dist], "resolution": list(res), "cam_type": cam_type}


def write_intrinsics(path, entries: dict) -> None:
    data = {"version": 1}
    for res, entry in entries.items():
        data[str(res)] = entry
    path.write_bytes(msgpack.packb(data, use_bin_type=True))


def test_canonical_json_round_trip(tmp_path):
    for cam in (
        CameraModel(1280, 720, K_720, DIST_720[:5]),
        CameraModel(1920, 1080, K_1080, DIST_1080, "fisheye"),
        CameraModel.from_screen(1024, 768, 0.38, 0.30, 0.67),
    ):
        path = save_camera(cam, tmp_path / "sub" / "camera.json")
        data = json.loads(path.read_text())
        assert set(data) == {"width", "height", "K", "dist", "model"}
        back = load_camera(path)
        assert back.resolution == cam.resolution and back.model == cam.model
        np.testing.assert_array_equal(back.K, cam.K)
        np.testing.assert_array_equal(back.dist, cam.dist)
        px = np.array([[100.0, 200.0], [640.0, 360.0]])
        np.testing.assert_array_equal(back.pixels_to_rays(px), cam.pixels_to_rays(px))


def test_pupil_radial_intrinsics(tmp_path):
    path = tmp_path / "world.intrinsics"
    write_intrinsics(path, {(1280, 720): pupil_entry(K_720, DIST_720, (1280, 720), "radial")})
    cam = load_camera(path)
    assert cam.model == "radial" and cam.resolution == (1280, 720)
    np.testing.assert_array_equal(cam.K, K_720)
    np.testing.assert_array_equal(cam.dist, DIST_720)
    assert cam.dist.size == 8
    assert load_camera(path, resolution=(1280, 720)).resolution == (1280, 720)


def test_pupil_fisheye_intrinsics(tmp_path):
    path = tmp_path / "world.intrinsics"
    write_intrinsics(path, {(1920, 1080): pupil_entry(K_1080, DIST_1080, (1920, 1080), "fisheye")})
    cam = load_camera(path)
    assert cam.model == "fisheye" and cam.resolution == (1920, 1080)
    np.testing.assert_array_equal(cam.dist, DIST_1080)


def test_pupil_multi_resolution_selection(tmp_path):
    path = tmp_path / "world.intrinsics"
    write_intrinsics(
        path,
        {
            (1280, 720): pupil_entry(K_720, DIST_720, (1280, 720), "radial"),
            (1920, 1080): pupil_entry(K_1080, DIST_1080, (1920, 1080), "fisheye"),
        },
    )
    assert load_camera(path, resolution=(1920, 1080)).model == "fisheye"
    assert load_camera(path, resolution=(1280, 720)).model == "radial"
    with pytest.raises(GazeassistError, match=r"several resolutions.*say which"):
        load_camera(path)
    with pytest.raises(GazeassistError, match=r"no intrinsics for resolution \(640, 480\)") as exc:
        load_camera(path, resolution=(640, 480))
    assert exc.value.file == str(path)


def test_pupil_entry_without_resolution_field_uses_its_key(tmp_path):
    path = tmp_path / "world.intrinsics"
    entry = pupil_entry(K_720, DIST_720, (1280, 720), "radial")
    del entry["resolution"]
    write_intrinsics(path, {(1280, 720): entry})
    assert load_camera(path).resolution == (1280, 720)


def test_resolution_mismatch_is_an_error(tmp_path):
    path = save_camera(CameraModel(1280, 720, K_720), tmp_path / "cam.json")
    with pytest.raises(GazeassistError, match="camera is 1280x720 px but the data is 1920x1080 px") as exc:
        load_camera(path, resolution=(1920, 1080))
    assert exc.value.file == str(path)


def test_neon_scene_camera(tmp_path, shared_file):
    path = shared_file("pupil/scene_camera_930013.json")
    cam = load_camera(path)
    assert cam.resolution == NEON_SCENE_RESOLUTION == (1600, 1200)
    assert cam.model == "radial" and cam.dist.size == 8
    assert cam.fx == pytest.approx(886.090966109691) and cam.K[1, 2] == pytest.approx(589.9226815293772)
    # The principal point is 31 px right of the image centre, about 2 degrees at f = 886 px.
    ray = cam.pixels_to_rays([800.0, 600.0])
    assert np.degrees(np.arccos(ray[2])) == pytest.approx(2.1, abs=0.1)
    np.testing.assert_allclose(cam.pixels_to_rays(cam.K[:2, 2]), [0, 0, 1], atol=1e-12)


@pytest.mark.parametrize(
    "content, match",
    [
        pytest.param(b"", "empty", id="empty"),
        pytest.param(b"   \n", "empty", id="blank"),
        pytest.param(b"\xc1\xff\x00garbage\x93", "neither JSON nor Pupil msgpack", id="garbage"),
        pytest.param(b"[1, 2, 3]", "must be an object", id="json-list"),
        pytest.param(b'{"foo": 1}', "unrecognised camera JSON", id="json-unknown"),
        pytest.param(b'{"K": [[1,0,0],[0,1,0],[0,0,1]], "height": 10}', "lacks 'width'", id="json-no-width"),
        pytest.param(b'{"K": "abc", "width": 10, "height": 10}', "3x3|malformed", id="json-K-string"),
        pytest.param(b'{"K": [[1,0],[0,1,0]], "width": 10, "height": 10}', "malformed|3x3", id="json-ragged"),
        pytest.param(b'{"K": [[1,0,0],[0,1,0],[0,0,1]], "width": "wide", "height": 10}', "malformed", id="json-width-text"),
        pytest.param(b'{"camera_matrix": [[1,0,0],[0,1,0],[0,0,1]], "distortion_coefficients": [[1, 2, 3]]}', "coefficients, got 3", id="neon-3-coefs"),
        pytest.param(msgpack.packb(7), "msgpack map", id="msgpack-int"),
        pytest.param(msgpack.packb({"version": 1}), "no camera entry", id="msgpack-no-entry"),
        pytest.param(msgpack.packb({"(1, 1)": {"camera_matrix": "x", "dist_coefs": [[0, 0, 0, 0]]}}), "malformed|3x3", id="msgpack-bad-K"),
    ],
)
def test_bad_camera_files(tmp_path, content, match):
    path = tmp_path / "camera.bin"
    path.write_bytes(content)
    with pytest.raises(GazeassistError, match=match) as exc:
        load_camera(path)
    assert exc.value.file == str(path)


def test_missing_camera_file(tmp_path):
    with pytest.raises(GazeassistError, match="not found"):
        load_camera(tmp_path / "nope.json")


def test_canonical_json_with_a_byte_order_mark_loads(tmp_path):
    cam = CameraModel.pinhole(640, 480, 500.0)
    p = tmp_path / "camera.json"
    p.write_bytes(("\ufeff" + json.dumps(cam.to_dict())).encode("utf-8"))  # as Windows Notepad saves it
    got = load_camera(p)
    assert got.resolution == (640, 480) and got.fx == 500.0


def test_a_folder_given_as_camera_is_a_user_error_naming_the_file_inside(tmp_path):
    from gazeassist.base import GazeassistError
    from gazeassist.io.camera_files import load_camera as _load

    with pytest.raises(GazeassistError, match="is a folder, not a camera file") as exc:
        _load(tmp_path)
    assert "pass that file" not in str(exc.value)
    (tmp_path / "world.intrinsics").write_bytes(b"")
    with pytest.raises(GazeassistError, match="this folder holds world.intrinsics: pass that file"):
        _load(tmp_path)
