"""Rendered world video with the tag grid: the tracker recovers the simulator's camera pose and keypoints.

Rendering needs an OpenGL backend (EGL or OSMesa). Without one the tests skip on a
workstation but fail under CI (``CI`` set), where the backend is part of the setup.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

from gazeassist.base.errors import GazeassistError
from gazeassist.io.canonical import read_keypoints
from gazeassist.scene.layout import read_scene_objects, read_tag_layout

N_FRAMES = 8


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, shared_data):
    from gazeassist.sim import TrialConfig, run_trial
    from gazeassist.sim.video import render_trial_video

    trial = run_trial(TrialConfig(seed=3, trial_id="video")).save(tmp_path_factory.mktemp("trial"))
    out = tmp_path_factory.mktemp("rendered")
    try:
        res = render_trial_video(trial, out=out, max_frames=N_FRAMES, tag_sheet=shared_data / "pupil" / "apriltags_tag36h11_0-23.png")
    except GazeassistError as exc:
        if os.environ.get("CI"):
            raise  # CI installs EGL (see .ci/run): a missing backend there is a failure
        pytest.skip(str(exc))
    return trial, out, res


def test_files_beside_the_video(rendered):
    trial, out, res = rendered
    for name in ("world.mp4", "world_timestamps.csv", "tags.toml", "scene.toml", "camera_truth.csv", "keypoints_truth.csv", "camera.json", "robot.csv"):
        assert (out / name).exists(), name
    assert res.n_frames == N_FRAMES
    t = pd.read_csv(out / "world_timestamps.csv")["timestamp_s"].to_numpy()
    # the trial's own keypoint instants
    np.testing.assert_array_equal(t, np.unique(read_keypoints(trial / "keypoints.csv").timestamp_s)[:N_FRAMES])
    lay = read_tag_layout(out / "tags.toml")
    assert len(lay) == 24 and np.allclose(lay.positions_m[:, 2], 0.0)
    assert set(read_scene_objects(out / "scene.toml")) == {"morsel_0", "morsel_1", "morsel_2"}


def test_tracking_the_video_recovers_pose_and_keypoints(rendered):
    from gazeassist.bench.track import evaluate_tracking

    _, out, _ = rendered
    ev = evaluate_tracking(out)
    assert ev.counts["frames_with_pnp_pose"] == N_FRAMES
    assert ev.counts["mean_tags_per_frame"] > 15
    pose = ev.pose["filtered"]
    assert pose["position_mm"]["p95"] < 5.0 and pose["rotation_deg"]["p95"] < 0.3
    kp = ev.keypoints["tracked"]
    assert kp["recall"] == 1.0 and kp["px"]["median"] < 2.0 and kp["n_tracked_not_in_view"] == 0
    # and far better than not tracking the head at all
    assert ev.keypoints["nominal_baseline"]["px"]["median"] > 10 * kp["px"]["median"]


def test_a_missing_tag_sheet_is_a_user_error(tmp_path):
    from gazeassist.sim.video import tag_tiles_from_sheet

    with pytest.raises(GazeassistError, match="sheet not found"):
        tag_tiles_from_sheet(tmp_path / "none.png")


def test_tiles_are_canonical_markers(shared_data):
    import cv2

    from gazeassist.sim.video import tag_tiles_from_sheet

    tiles = tag_tiles_from_sheet(shared_data / "pupil" / "apriltags_tag36h11_0-23.png")
    assert sorted(tiles) == list(range(24))
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11)
    for k in (0, 13):
        core = cv2.resize(tiles[k][32:-32, 32:-32], (8, 8), interpolation=cv2.INTER_AREA) > 128
        assert np.array_equal(core, dictionary.generateImageMarker(k, 8) > 128)
        assert tiles[k][:20].min() > 200  # white quiet zone
