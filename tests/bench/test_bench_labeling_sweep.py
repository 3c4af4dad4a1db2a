"""The labeling offset sweep (`gazeassist bench labeling --offset-sweep`) and its crowded scene."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.bench.labeling import check_sweep_targets, plot_sweep, score_sweep, sweep_confusion, sweep_trials
from gazeassist.sim.eyetracker import parallax_rays
from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.trial import gaze_scene
from gazeassist.sim.world import EatingWorld


def _min_separation_deg(world: EatingWorld, names: list[str]) -> float:
    """Smallest angle (deg) between the named keypoints as the world camera sees them at t = 0."""
    all_names, xy, vis = world.keypoint_pixels(0.0)
    assert vis.all()
    idx = [all_names.index(n) for n in names]
    rays = world.camera.pixels_to_rays(xy[idx])
    ang = np.degrees(np.arccos(np.clip(rays @ rays.T, -1.0, 1.0)))
    np.fill_diagonal(ang, np.inf)
    return float(ang.min())


@pytest.fixture(scope="module")
def worlds():
    return {s: [EatingWorld(load_scenario(s), seed=k) for k in range(4)] for s in ("default", "crowded")}


def test_crowded_scene_packs_the_morsels_closer_than_the_default(worlds):
    morsels = ["morsel_0", "morsel_1", "morsel_2"]
    crowded = [_min_separation_deg(w, morsels) for w in worlds["crowded"]]
    default = [_min_separation_deg(w, morsels) for w in worlds["default"]]
    assert max(crowded) < 3.5  # closest pair about 2 deg apart
    assert np.mean(crowded) < 0.7 * np.mean(default)
    for w in worlds["crowded"]:
        m = np.array([w.keypoints_world()[n] for n in morsels])
        gaps = [np.linalg.norm(m[i] - m[j]) for i in range(3) for j in range(i + 1, 3)]
        assert min(gaps) >= 0.044 - 1e-9  # touching spheres would be 2 x 2 cm


def test_crowded_scene_brings_the_arm_keypoints_closer(worlds):
    arm = ["joint_4", "joint_5", "joint_6", "end_effector", "fork_tip"]
    crowded = np.mean([_min_separation_deg(w, arm) for w in worlds["crowded"]])
    default = np.mean([_min_separation_deg(w, arm) for w in worlds["default"]])
    assert crowded < 0.9 * default


def test_crowded_scene_objects_have_extent(worlds):
    w = worlds["crowded"][0]
    ext = gaze_scene(w).extents
    assert ext["obstacle"].radius_m >= 0.04  # the box beside the plate, 8 cm wide
    assert ext["morsel_0"].radius_m == pytest.approx(0.02)
    assert ext["morsel_0"].radius_m > gaze_scene(worlds["default"][0]).extents["morsel_0"].radius_m
    # the box is seen from the user's seat
    names, _, vis = w.keypoint_pixels(0.0)
    assert vis[names.index("obstacle")]


def test_crowded_scene_parallax_depends_on_depth(worlds):
    """Tracker calibrated at 2.5 m, task at ~0.7-1.1 m: the error differs for the near arm and the far plate."""
    sc = load_scenario("crowded")
    w = worlds["crowded"][0]
    c, R = w.head_camera.pose_matrix(0.0)
    kp = w.keypoints_world()
    pts = np.array([kp["joint_3"], kp["morsel_0"]])
    v = (pts - c) @ R
    depth = np.linalg.norm(v, axis=1)
    rays = v / depth[:, None]
    seen = parallax_rays(rays, depth, sc.tracker.eye_offset_m, sc.tracker.calibration_depth_m)
    err_deg = np.degrees(np.arccos(np.clip(np.sum(seen * rays, axis=1), -1, 1)))
    assert sc.tracker.calibration_depth_m == 2.5 and np.all(err_deg > 0.4)
    assert abs(depth[0] - depth[1]) > 0.2  # the elbow ~1.2 m away, the plate ~0.9 m
    near, far = np.argsort(depth)
    assert err_deg[near] > err_deg[far] + 0.3  # nearer: larger error


def _records():
    """Two users, two offsets: position always right at 1 deg, the HMM wrong once at 8 deg."""
    truth = np.array(["morsel_0", "fork_tip", "end_effector", "none"])
    good = {m: truth.copy() for m in ("position", "viterbi", "offset", "hmm", "hmm_streaming")}
    bad = {m: truth.copy() for m in good}
    bad["hmm"] = np.array(["morsel_1", "end_effector", "fork_tip", "none"])  # tool-merged: 1 error of 4
    bad["position"] = np.array(["morsel_1", "morsel_2", "none", "obstacle"])
    recs = []
    for u in range(2):
        recs.append({"user": u, "offset_deg": 1.0, "truth": truth, "labels": good})
        recs.append({"user": u, "offset_deg": 8.0, "truth": truth, "labels": bad})
    return recs


def test_score_sweep_merges_the_tool_and_counts_per_offset():
    rows = score_sweep(_records())
    acc = {(r["offset_deg"], r["method"]): r for r in rows}
    assert acc[(1.0, "hmm")]["accuracy_pct"] == 100.0
    assert acc[(8.0, "hmm")]["accuracy_pct"] == 75.0  # fork_tip <-> end_effector is no error
    assert acc[(8.0, "position")]["accuracy_pct"] == 0.0
    assert acc[(8.0, "hmm")]["n_fixations"] == 8 and acc[(8.0, "hmm")]["n_users"] == 2
    conf = sweep_confusion(_records(), "hmm")
    assert conf == [{"method": "hmm", "offset_deg": 8.0, "truth": "morsel_0", "predicted": "morsel_1", "count": 2}]


def test_sweep_targets_flag_cells_below_93_or_behind_position():
    rows = [{"scenario": "s", "set": "report", "seed": -1, **r} for r in score_sweep(_records())]
    rows += [{"scenario": "s", "set": "design", "seed": 0, **r} for r in score_sweep(_records())]
    t = {x["offset_deg"]: x for x in check_sweep_targets(rows)}
    assert set(t) == {1.0, 8.0}  # design rows are not targets
    assert t[1.0]["at_least_93"] and t[1.0]["not_behind_position"]
    assert not t[8.0]["at_least_93"] and t[8.0]["not_behind_position"]


def test_tiny_sweep_pairs_offsets_on_the_same_trial(tmp_path):
    recs = sweep_trials("crowded", 5, 1, 1, (0.5, 16.0))
    assert [r["offset_deg"] for r in recs] == [0.5, 16.0]
    # the same simulated gaze (truth per fixation) measured at two offsets
    assert recs[0]["generator"] == recs[1]["generator"] == "taskstate"
    rows = [{"scenario": "crowded", "set": "report", "seed": -1, **r} for r in score_sweep(recs)]
    acc = {(r["offset_deg"], r["method"]): r["accuracy_pct"] for r in rows}
    assert acc[(16.0, "position")] < acc[(0.5, "position")] - 10  # a 16 deg offset hurts position-only ...
    assert acc[(16.0, "hmm")] > acc[(16.0, "position")] + 10  # ... not the HMM with its calibration rotation
    png = plot_sweep(rows, tmp_path / "sweep.png")
    assert png.read_bytes()[:4] == b"\x89PNG"
