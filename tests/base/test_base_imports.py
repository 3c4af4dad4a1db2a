"""Start-up: the base names load lazily, so the CLI's --help needs neither numpy nor OpenCV."""

import subprocess
import sys

import pytest


def _loaded(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys; print(' '.join(sorted(sys.modules)))"],
                         capture_output=True, text=True, check=True).stdout.split()
    return set(out)


@pytest.mark.parametrize(
    "code, absent",
    [
        pytest.param("import gazeassist.cli", {"numpy", "cv2", "scipy", "pandas"}, id="cli"),
        pytest.param("import gazeassist.base.errors", {"numpy", "cv2"}, id="errors"),
        pytest.param("from gazeassist.base import CameraModel; CameraModel.pinhole(64, 48, 50.0).pixels_to_rays([1.0, 2.0])", {"cv2"}, id="pinhole"),
    ],
)
def test_heavy_modules_stay_unloaded(code, absent):
    assert not (_loaded(code) & absent)


def test_lazy_names_are_the_real_ones_and_unknown_names_fail():
    import gazeassist.base as base
    from gazeassist.base.camera import CameraModel
    from gazeassist.base.errors import GazeassistError

    assert base.CameraModel is CameraModel and base.GazeassistError is GazeassistError
    assert set(base.__all__) <= set(dir(base))
    with pytest.raises(AttributeError, match="no attribute 'Nope'"):
        base.Nope  # noqa: B018


def test_distorted_camera_loads_opencv_on_use():
    assert "cv2" in _loaded(
        "from gazeassist.base import CameraModel\n"
        "CameraModel(64, 48, [[50.0, 0, 32], [0, 50.0, 24], [0, 0, 1]], [-0.1, 0.01, 0, 0]).pixels_to_rays([10.0, 20.0])"
    )
