"""Scene tracking on rendered simulator video against the simulator's truth (``gazeassist bench track``).

For one rendered trial folder (:func:`gazeassist.sim.video.render_trial_video`) the tracker
runs on every frame, optionally corrupted (sensor noise, motion blur, occluding blobs),
and is compared with ``camera_truth.csv`` and ``keypoints_truth.csv``:

- camera pose error: position (mm) and rotation (deg) of the filtered pose, of the raw
  per-frame PnP, and of the simplest baseline, the head's nominal pose (no tracking);
- keypoint error (px, and deg between the rays of the tracked and the true pixel) over the
  keypoints the truth has in view, median and p95, beside the same baseline;
- speed: frames per second of detection alone (``cv2.aruco``) and of the whole pipeline
  (detection + pose + filter + projection), timed in the same loop on the same frames.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from gazeassist.io.camera_files import load_camera
from gazeassist.io.canonical import read_robot
from gazeassist.io.video import VideoFrames
from gazeassist.scene import SceneTracker, read_scene_objects, read_tag_layout
from gazeassist.scene.project import project_points

#: Image corruptions :func:`corrupt` knows.
CORRUPTIONS = ("none", "noise", "blur", "occlusion")


def corrupt(img: np.ndarray, kind: str, rng: np.random.Generator, k: int) -> np.ndarray:
    """A corrupted copy of a BGR frame ``img`` (frame number ``k`` for slowly varying effects).

    ``noise``: Gaussian sensor noise, s.d. 10 grey levels. ``blur``: linear motion blur
    9 px long in a direction that turns slowly. ``occlusion``: four dark blobs (a hand,
    the arm's shadow) 60-140 px across, drifting across the image.
    """
    if kind == "none":
        return img
    if kind == "noise":
        return np.clip(img.astype(np.float32) + rng.normal(0.0, 10.0, img.shape), 0, 255).astype(np.uint8)
    if kind == "blur":
        n = 9
        ker = np.zeros((n, n), np.float32)
        ang = 0.3 * k
        for s in np.linspace(-(n - 1) / 2, (n - 1) / 2, 4 * n):
            ker[int(round(n // 2 + s * np.sin(ang))), int(round(n // 2 + s * np.cos(ang)))] = 1.0
        return cv2.filter2D(img, -1, ker / ker.sum())
    if kind == "occlusion":
        out = img.copy()
        h, w = img.shape[:2]
        for j in range(4):
            phase = 0.02 * k + 1.7 * j
            cx = int(w * (0.5 + 0.3 * np.sin(phase)))
            cy = int(h * (0.6 + 0.2 * np.cos(1.3 * phase)))
            r = int(30 + 40 * (0.5 + 0.5 * np.sin(0.7 * j + 0.01 * k)))
            cv2.circle(out, (cx, cy), r, (40, 45, 60), -1)
        return out
    raise ValueError(f"unknown corruption '{kind}' (known: {', '.join(CORRUPTIONS)})")


def rotation_error_deg(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """(n,) angle between rotations, degrees (NaN where either is NaN)."""
    out = np.full(len(q_est), np.nan)
    ok = np.all(np.isfinite(q_est), axis=1) & np.all(np.isfinite(q_true), axis=1)
    if ok.any():
        out[ok] = np.rad2deg((Rotation.from_quat(q_est[ok]) * Rotation.from_quat(q_true[ok]).inv()).magnitude())
    return out


def _stats(x: np.ndarray) -> dict:
    x = np.asarray(x, dtype=np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"n": 0, "median": None, "p95": None, "mean": None}
    return {"n": int(x.size), "median": float(np.median(x)), "p95": float(np.percentile(x, 95)), "mean": float(np.mean(x))}


@dataclass
class TrackEvaluation:
    """Errors and speed of one tracking run on a rendered trial."""

    corruption: str
    n_frames: int
    counts: dict
    pose: dict = field(default_factory=dict)
    keypoints: dict = field(default_factory=dict)
    speed: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"corruption": self.corruption, "n_frames": self.n_frames, "counts": self.counts, "pose": self.pose,
                "keypoints": self.keypoints, "speed": self.speed}


def evaluate_tracking(
    rendered: str | Path,
    *,
    corruption: str = "none",
    seed: int = 0,
    max_frames: int | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> TrackEvaluation:
    """Track a rendered trial folder and compare with its truth (see the module docstring)."""
    folder = Path(rendered)
    camera = load_camera(folder / "camera.json")
    layout = read_tag_layout(folder / "tags.toml")
    tracker = SceneTracker(layout, camera, objects=read_scene_objects(folder / "scene.toml"), robot=read_robot(folder / "robot.csv"))
    video = VideoFrames(folder / "world.mp4", folder / "world_timestamps.csv")
    truth = pd.read_csv(folder / "camera_truth.csv")
    kp_truth = pd.read_csv(folder / "keypoints_truth.csv")
    rng = np.random.default_rng(seed)
    total = len(video) if max_frames is None else min(len(video), int(max_frames))
    t_detect, t_all, rows, kp_rows, results = 0.0, 0.0, [], [], []
    tracker.reset()
    for k, (t, img) in enumerate(video):
        if k >= total:
            break
        img = corrupt(img, corruption, rng, k)
        # detection alone (the baseline), then the whole pipeline on the same frame
        t0 = time.perf_counter()
        tracker.detector.detect(img)
        t1 = time.perf_counter()
        r = tracker.push(t, img)
        t2 = time.perf_counter()
        t_detect += t1 - t0
        t_all += t2 - t1
        rows.append([t, r.pose.valid, *r.pose.position_m, *r.pose.rotation_xyzw, r.estimate.ok, *r.estimate.position_m,
                     *r.estimate.rotation_xyzw, r.estimate.n_tags, r.pose.position_std_m if r.pose.valid else np.nan,
                     r.pose.rotation_std_deg if r.pose.valid else np.nan])
        results.append(r)
        if on_frame is not None:
            on_frame(k + 1, total)
    # offline: the smoothed track (Rauch-Tung-Striebel over the whole run), projected again
    smoothed = [tracker._with_pose(r, p) for r, p in zip(results, tracker.kalman.smooth())]
    for r, s_ in zip(results, smoothed):
        for i, n in enumerate(r.names):
            kp_rows.append([r.timestamp_s, n, r.xy_px[i, 0], r.xy_px[i, 1], bool(r.visible[i]), s_.xy_px[i, 0], s_.xy_px[i, 1], bool(s_.visible[i])])
    sm = np.array([[*s_.pose.position_m, *s_.pose.rotation_xyzw, s_.pose.valid] for s_ in smoothed]).reshape(-1, 8)
    est = pd.DataFrame(rows, columns=["timestamp_s", "valid", "x", "y", "z", "qx", "qy", "qz", "qw", "pnp_ok", "px", "py", "pz",
                                      "pqx", "pqy", "pqz", "pqw", "n_tags", "std_pos_m", "std_rot_deg"])
    n = len(est)
    tr = truth.iloc[:n]
    if not np.allclose(tr["timestamp_s"].to_numpy(), est["timestamp_s"].to_numpy(), atol=1e-6):
        raise ValueError("camera_truth.csv and the video's timestamps disagree")
    c_true = tr[["x_m", "y_m", "z_m"]].to_numpy()
    q_true = tr[["qx", "qy", "qz", "qw"]].to_numpy()
    world_nominal = json.loads((folder / "nominal_pose.json").read_text()) if (folder / "nominal_pose.json").exists() else None
    ev = TrackEvaluation(corruption, n, {
        "frames_with_tags": int((est["n_tags"] > 0).sum()), "frames_with_pnp_pose": int(est["pnp_ok"].sum()),
        "frames_with_valid_pose": int(est["valid"].sum()), "measurements_rejected": tracker.kalman.n_rejected,
        "filter_restarts": tracker.kalman.n_restarts, "mean_tags_per_frame": float(est["n_tags"].mean()) if n else 0.0,
    })
    est[["sx", "sy", "sz", "sqx", "sqy", "sqz", "sqw"]] = sm[:, :7]
    est["svalid"] = sm[:, 7].astype(bool)
    for what, cols, qcols, sel in (
        ("filtered", ["x", "y", "z"], ["qx", "qy", "qz", "qw"], est["valid"].to_numpy(bool)),
        ("smoothed", ["sx", "sy", "sz"], ["sqx", "sqy", "sqz", "sqw"], est["svalid"].to_numpy(bool)),
        ("pnp", ["px", "py", "pz"], ["pqx", "pqy", "pqz", "pqw"], est["pnp_ok"].to_numpy(bool)),
    ):
        e_mm = 1000 * np.linalg.norm(est[cols].to_numpy() - c_true, axis=1)
        e_deg = rotation_error_deg(est[qcols].to_numpy(), q_true)
        ev.pose[what] = {"position_mm": _stats(e_mm[sel]), "rotation_deg": _stats(e_deg[sel])}
    # the filter's own uncertainty beside its error (is the covariance honest?)
    ev.pose["filtered"]["reported_std_position_mm"] = _stats(1000 * est["std_pos_m"].to_numpy())
    ev.pose["filtered"]["reported_std_rotation_deg"] = _stats(est["std_rot_deg"].to_numpy())
    if world_nominal is not None:
        c_nom = np.asarray(world_nominal["position_m"])
        q_nom = np.tile(world_nominal["rotation_xyzw"], (n, 1))
        ev.pose["nominal_baseline"] = {"position_mm": _stats(1000 * np.linalg.norm(c_true - c_nom, axis=1)),
                                       "rotation_deg": _stats(rotation_error_deg(q_nom, q_true))}
    # keypoints: the truth's in-view rows
    kp = pd.DataFrame(kp_rows, columns=["timestamp_s", "name", "x", "y", "visible", "sx", "sy", "svisible"])
    kt = kp_truth[kp_truth["timestamp_s"] <= est["timestamp_s"].max() + 1e-9]
    m = kt.merge(kp, on=["timestamp_s", "name"], how="left", suffixes=("_true", ""))
    inview = m["in_view"].to_numpy(bool)
    tracked = m["visible"].fillna(False).to_numpy(bool)
    both = inview & tracked
    xy_t = m[["x_px", "y_px"]].to_numpy()
    xy_e = m[["x", "y"]].to_numpy()
    err_px = np.linalg.norm(xy_e - xy_t, axis=1)
    err_deg = _ray_angle_deg(camera, xy_e, xy_t)
    ev.keypoints["tracked"] = {
        "px": _stats(err_px[both]), "deg": _stats(err_deg[both]),
        "recall": float(both.sum() / max(inview.sum(), 1)), "n_in_view": int(inview.sum()),
        "n_tracked_not_in_view": int((tracked & ~inview).sum()),
        # the tracker has no surface model: rows the simulator hides behind the arm are still written
        "n_tracked_but_hidden_by_arm": int((tracked & inview & ~m["visible_true"].to_numpy(bool)).sum()),
        "n_hidden_by_arm": int((inview & ~m["visible_true"].to_numpy(bool)).sum()),
    }
    s_tracked = m["svisible"].fillna(False).to_numpy(bool)
    s_both = inview & s_tracked
    s_px = np.linalg.norm(m[["sx", "sy"]].to_numpy() - xy_t, axis=1)
    ev.keypoints["smoothed"] = {"px": _stats(s_px[s_both]), "deg": _stats(_ray_angle_deg(camera, m[["sx", "sy"]].to_numpy(), xy_t)[s_both]),
                                "recall": float(s_both.sum() / max(inview.sum(), 1))}
    names = sorted(set(m["name"]))
    ev.keypoints["per_name_median_px"] = {nm: _stats(err_px[both & (m["name"] == nm).to_numpy()])["median"] for nm in names}
    if world_nominal is not None:
        # baseline: project the same 3-D points with the nominal pose instead of the tracked one
        R_nom = Rotation.from_quat(world_nominal["rotation_xyzw"]).as_matrix()
        base = np.full((len(m), 2), np.nan)
        for t, idx in m.groupby("timestamp_s").groups.items():
            idx = np.asarray(idx)
            pts = np.array([_point_3d(tracker, t, nm) for nm in m.loc[idx, "name"]])
            ok = np.all(np.isfinite(pts), axis=1)
            if ok.any():
                xy, _ = project_points(camera, c_nom, R_nom, pts[ok])
                base[idx[ok]] = xy
        e_b = np.linalg.norm(base - xy_t, axis=1)
        ev.keypoints["nominal_baseline"] = {"px": _stats(e_b[inview]), "deg": _stats(_ray_angle_deg(camera, base, xy_t)[inview])}
    ev.speed = {
        "frames": n, "detect_only_fps": n / t_detect if t_detect > 0 else None, "pipeline_fps": n / t_all if t_all > 0 else None,
        "pipeline_over_detect_time": t_all / t_detect if t_detect > 0 else None, "width": camera.width, "height": camera.height,
    }
    return ev


def _point_3d(tracker: SceneTracker, t: float, name: str) -> np.ndarray:
    if name in tracker.objects:
        return tracker.objects[name]
    if tracker.robot is not None and name in tracker.robot.names:
        p = tracker.robot.points_at(float(t))
        return np.full(3, np.nan) if p is None else p[list(tracker.robot.names).index(name)]
    return np.full(3, np.nan)


def _ray_angle_deg(camera, xy_a: np.ndarray, xy_b: np.ndarray) -> np.ndarray:
    out = np.full(len(xy_a), np.nan)
    ok = np.all(np.isfinite(xy_a), axis=1) & np.all(np.isfinite(xy_b), axis=1)
    if ok.any():
        a = camera.pixels_to_rays(xy_a[ok])
        b = camera.pixels_to_rays(xy_b[ok])
        cos = np.clip(np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1), -1, 1)
        out[ok] = np.rad2deg(np.arccos(cos))
    return out
