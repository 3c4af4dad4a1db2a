"""``gazeassist render-video`` then ``gazeassist track`` on a simulated trial; user errors exit 2."""

from __future__ import annotations

import os

import pandas as pd
import pytest

from gazeassist.cli import main


def _cli(args) -> int:
    """Run ``gazeassist ARGS`` in-process (the real entry point); its exit code."""
    try:
        main([str(a) for a in args])
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, shared_data):
    trial = tmp_path_factory.mktemp("trial")
    from gazeassist.sim import TrialConfig, run_trial

    run_trial(TrialConfig(seed=4)).save(trial)
    out = tmp_path_factory.mktemp("video")
    code = _cli(["render-video", trial, "-o", out, "--max-frames", "4", "--tag-sheet", shared_data / "pupil" / "apriltags_tag36h11_0-23.png"])
    if code == 2 and not os.environ.get("CI"):  # CI installs EGL (see .ci/run): there this fails
        pytest.skip("no OpenGL backend for offscreen rendering")
    assert code == 0
    return out


def test_track_writes_keypoints_and_poses(rendered, tmp_path):
    out = rendered
    kp, poses = tmp_path / "tracked.csv", tmp_path / "poses.csv"
    assert _cli(["track", out / "world.mp4", "--camera", out / "camera.json", "--layout", out / "tags.toml",
                 "--robot", out / "robot.csv", "--scene", out / "scene.toml", "-o", kp, "--poses-out", poses]) == 0
    df = pd.read_csv(kp)
    assert list(df.columns[:4]) == ["timestamp_s", "name", "x_px", "y_px"]
    assert df["timestamp_s"].nunique() == 4
    assert {"fork_tip", "morsel_0", "joint_2"} <= set(df["name"])
    p = pd.read_csv(poses)
    assert len(p) == 4 and p["valid"].all() and (p["n_tags"] > 10).all()
    # the tracked keypoints agree with the simulator's own (1.5 px detection noise there)
    sim = pd.read_csv(out / "keypoints.csv")
    m = df.merge(sim, on=["timestamp_s", "name"], suffixes=("", "_sim"))
    assert len(m) > 20
    err = ((m["x_px"] - m["x_px_sim"]) ** 2 + (m["y_px"] - m["y_px_sim"]) ** 2) ** 0.5
    assert err.median() < 4.0


def test_bad_layout_exits_2(rendered, tmp_path, capsys):
    bad = tmp_path / "tags.toml"
    bad.write_text("family = 'tag36h11'\n")
    assert _cli(["track", rendered / "world.mp4", "--camera", rendered / "camera.json", "--layout", bad, "-o", tmp_path / "k.csv"]) == 2
    assert "edge_m" in capsys.readouterr().err
