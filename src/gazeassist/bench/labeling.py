"""``gazeassist bench labeling``: accuracy vs gaze offset (seed Fig. 4.4) and labeling speed.

Accuracy sweep: for each offset magnitude (degrees) the seed's synthetic trajectories
(:mod:`gazeassist.labeling.synthetic`, seeds fixed) are labelled by every method with its
default parameters (no tuning per offset), on the true segmentation and, when the event
detector is installed, on the fixations it finds. The sweep runs from 0° in fixed steps
until position-only accuracy falls below 40 %. Outputs ``labeling_accuracy.csv``,
``labeling_gamma.csv`` (Viterbi accuracy per gamma: how the default was chosen) and
``labeling_accuracy.png``.

Speed: Viterbi + forward-backward marginals on many fixations x 10 keypoints beside the
in-run cost of computing just the position features (rays + 1 − cos θ) for the same
fixations; and the streaming labeler's per-fixation latency beside the in-run cost of its
position step. Outputs ``labeling_speed.csv``.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gazeassist.bench.events import best_of
from gazeassist.labeling import StreamingLabeler, make_labeler, records_from_recording
from gazeassist.labeling.decoding import forward_backward, viterbi
from gazeassist.labeling.features import position_distance
from gazeassist.labeling.fixation_rays import FixationFeatures, features_from_rays, fixation_rays, position_features, velocity_features
from gazeassist.labeling.labelers import DEFAULT_GAMMA, DEFAULT_TEMPERATURE, chain_inputs
from gazeassist.labeling.synthetic import GAP_S, SyntheticLabelingData, make_synthetic

METHODS = ("position", "sequential", "oracle", "viterbi", "offset")
LABELS = {
    "position": "position only",
    "sequential": "sequential (seed)",
    "oracle": "oracle (true previous label)",
    "viterbi": "Viterbi (ours)",
    "offset": "Viterbi + offset estimate (ours)",
}
GAMMAS = (0.003, 0.01, 0.03, 0.1, 0.3, 0.5, 0.8, 1.0)
STOP_BELOW_PCT = 40.0
MAX_OFFSET_DEG = 60.0


# ---------------------------------------------------------------------------- accuracy
def _score(labeler, features: FixationFeatures, truth: np.ndarray, scored: np.ndarray) -> tuple[float, float]:
    """(accuracy %, mean negative log-likelihood of the truth) over ``scored`` fixations."""
    true_labels = truth if labeler.method == "oracle" else None
    labels, proba = labeler.decode_features(features, true_labels=true_labels)
    acc = 100.0 * float(np.mean(labels[scored] == truth[scored]))
    idx = {n: i for i, n in enumerate(features.names)}
    rows = np.flatnonzero(scored)
    p = proba[rows, [idx[t] for t in truth[scored]]]
    return acc, float(-np.mean(np.log(np.clip(p, 1e-12, None))))


def _labelers(names):
    out = {}
    for m in METHODS:
        lab = make_labeler(m, max_gap_s=GAP_S / 2)
        lab.classes_ = tuple(names)
        out[m] = lab
    return out


def _detected_truth(d: SyntheticLabelingData, fixations) -> np.ndarray:
    """Majority true keypoint over each detected fixation's samples ("" when none)."""
    t = d.gaze.timestamp_s
    lo = np.searchsorted(t, fixations.start_s, side="left")
    hi = np.searchsorted(t, fixations.end_s, side="right")
    out = np.empty(len(fixations), dtype=object)
    for i, (a, b) in enumerate(zip(lo, hi)):
        lab = d.sample_label[a:b]
        lab = lab[lab >= 0]
        out[i] = d.names[int(np.bincount(lab).argmax())] if lab.size else ""
    return out.astype(str)


def _detector():
    try:
        from gazeassist.events import detect_fixations
    except ImportError:
        return None
    return detect_fixations


def accuracy_sweep(
    *,
    trajectories: int,
    step_deg: float,
    seed: int,
    progress: Progress | None = None,
    with_detector: bool = True,
) -> tuple[list[dict], list[dict]]:
    """Rows of (segmentation, offset_deg, method, accuracy_pct, nll, n_fixations) and gamma rows."""
    rows, gamma_rows = [], []
    detect = _detector() if with_detector else None
    task = progress.add_task("accuracy sweep", total=int(MAX_OFFSET_DEG / step_deg) + 1) if progress else None
    offset = 0.0
    while offset <= MAX_OFFSET_DEG + 1e-9:
        d = make_synthetic(n_trajectories=trajectories, offset_deg=offset, seed=seed)
        labelers = _labelers(d.names)
        truth = d.fixations.extra["label"]
        feats = labelers["viterbi"].features(d.fixations, d.gaze, d.keypoints, d.camera)
        scored = np.ones(len(truth), dtype=bool)
        acc_pos = None
        for m, lab in labelers.items():
            acc, nll = _score(lab, feats, truth, scored)
            rows.append({"segmentation": "true", "offset_deg": offset, "method": m, "accuracy_pct": acc, "nll": nll, "n_fixations": len(truth)})
            if m == "position":
                acc_pos = acc
        for g in GAMMAS:
            u, p, lk, _ = chain_inputs(feats, g)
            path = viterbi(u, p, lk)
            acc = 100.0 * float(np.mean(np.asarray(feats.names)[path] == truth))
            gamma_rows.append({"offset_deg": offset, "gamma": g, "viterbi_accuracy_pct": acc})
        if detect is not None:
            det = detect(d.gaze, d.camera).fixations
            dtruth = _detected_truth(d, det)
            dscored = dtruth != ""
            dfeats = labelers["viterbi"].features(det, d.gaze, d.keypoints, d.camera)
            dtruth_full = np.where(dscored, dtruth, "none")
            for m, lab in labelers.items():
                acc, nll = _score(lab, dfeats, dtruth_full, dscored)
                rows.append({"segmentation": "detector", "offset_deg": offset, "method": m, "accuracy_pct": acc, "nll": nll, "n_fixations": int(dscored.sum())})
        if progress:
            progress.advance(task)
        if acc_pos is not None and acc_pos < STOP_BELOW_PCT:
            break
        offset = round(offset + step_deg, 6)
    if progress:
        progress.update(task, completed=progress.tasks[task].total)
    return rows, gamma_rows


def check_targets(rows: list[dict], segmentation: str = "true") -> dict:
    """The issue's targets on one segmentation: per offset, Viterbi vs oracle and vs sequential."""
    by = {}
    for r in rows:
        if r["segmentation"] == segmentation:
            by.setdefault(r["offset_deg"], {})[r["method"]] = r["accuracy_pct"]
    oracle_ok, seq_ok, checked_seq = True, True, 0
    worst_oracle_gap, worst_seq_margin = 0.0, np.inf
    for off, acc in by.items():
        gap = acc["oracle"] - acc["viterbi"]
        worst_oracle_gap = max(worst_oracle_gap, gap)
        oracle_ok &= gap <= 2.0
        if acc["position"] < 50.0:
            checked_seq += 1
            margin = acc["viterbi"] - acc["sequential"]
            worst_seq_margin = min(worst_seq_margin, margin)
            seq_ok &= margin >= 10.0
    return {
        "viterbi_within_2_of_oracle": bool(oracle_ok),
        "worst_oracle_minus_viterbi": float(worst_oracle_gap),
        "viterbi_10_above_sequential_where_position_below_50": bool(seq_ok) if checked_seq else None,
        "worst_viterbi_minus_sequential": float(worst_seq_margin) if checked_seq else None,
        "offsets_with_position_below_50": checked_seq,
    }


def plot_accuracy(rows: list[dict], path: Path, subtitle: str | None = None) -> Path:
    """Accuracy (%) vs offset (degrees), one panel per segmentation."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    segs = [s for s in ("true", "detector") if any(r["segmentation"] == s for r in rows)]
    fig, axes = plt.subplots(1, len(segs), figsize=(6.4 * len(segs), 5.4), squeeze=False, sharey=True)
    styles = {
        "position": ("tab:gray", "o", "--"),
        "sequential": ("tab:orange", "s", "-"),
        "oracle": ("black", "^", ":"),
        "viterbi": ("tab:blue", "D", "-"),
        "offset": ("tab:green", "v", "-"),
    }
    titles = {"true": "true segmentation", "detector": "fixations from the event detector"}
    for ax, seg in zip(axes[0], segs):
        for m in METHODS:
            pts = sorted((r["offset_deg"], r["accuracy_pct"]) for r in rows if r["segmentation"] == seg and r["method"] == m)
            if not pts:
                continue
            x, y = zip(*pts)
            c, mk, ls = styles[m]
            ax.plot(x, y, color=c, marker=mk, linestyle=ls, markersize=4, linewidth=1.6, label=LABELS[m])
        ax.axhline(25.0, color="tab:red", linewidth=0.8, linestyle="-.", label="chance (4 keypoints)")
        ax.set_xlabel("gaze offset (degrees)")
        ax.set_title(f"Labeling accuracy, {titles[seg]}")
        ax.set_ylim(20, 101)
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("fixations labelled correctly (%)")
    if subtitle:
        fig.suptitle(subtitle, fontsize=10, color="0.3")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=9, frameon=False)
    fig.tight_layout(rect=(0, 0.11, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _write_csv(rows: list[dict], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
    return path


# ---------------------------------------------------------------------------- speed
def speed_benchmark(n_fixations: int, *, seed: int, repeats: int = 3, n_stream: int = 3000, progress: Progress | None = None) -> tuple[list[dict], dict]:
    """Batch stage timings (10 keypoints) and streaming latency percentiles."""
    # Short fixations (~0.13 s at 30 Hz) keep the keypoint table of 100 k fixations small.
    per_fix = 5.0
    d = make_synthetic(
        n_trajectories=1, n_samples=int(n_fixations * per_fix), n_keypoints=10, offset_deg=5.0,
        median_fixation_s=0.1, fixation_range_s=(0.07, 0.3), seed=seed,
    )
    f = d.fixations
    m = len(f)
    task = progress.add_task("speed", total=7) if progress else None

    def step():
        if progress:
            progress.advance(task)

    def pos():
        rays = fixation_rays(f, d.gaze, d.keypoints, d.camera)
        return rays, position_features(rays)

    t_pos, (rays, position) = best_of(pos, repeats)
    step()
    t_vel, velocity = best_of(lambda: velocity_features(rays), repeats)
    step()
    feats = FixationFeatures(rays, position, velocity)
    u, p, lk, _ = chain_inputs(feats, DEFAULT_GAMMA)
    t_vit, _ = best_of(lambda: viterbi(u, p, lk), repeats)
    step()
    t_fb, _ = best_of(lambda: forward_backward(u, p, lk, DEFAULT_TEMPERATURE), repeats)
    step()
    rows = [
        {"stage": "position features (rays + 1 - cos): baseline", "seconds": t_pos},
        {"stage": "velocity features (n^2 keypoint rotations per fixation)", "seconds": t_vel},
        {"stage": "Viterbi path", "seconds": t_vit},
        {"stage": "forward-backward marginals", "seconds": t_fb},
        {"stage": "Viterbi + marginals", "seconds": t_vit + t_fb},
        {"stage": "whole labeling (both features + Viterbi + marginals)", "seconds": t_pos + t_vel + t_vit + t_fb},
    ]
    for r in rows:
        r["fixations_per_s"] = m / r["seconds"]
        r["ratio_to_position_features"] = r["seconds"] / t_pos
        r["n_fixations"] = m
        r["n_keypoints"] = 10

    # Streaming: per-fixation latency of push_fixation vs the same records' position step.
    ns = min(n_stream, m)
    sub = type(f)(f.start_s[:ns], f.end_s[:ns], f.x_px[:ns], f.y_px[:ns])
    records = list(records_from_recording(sub, d.gaze, d.keypoints))
    stream = StreamingLabeler(d.camera, d.names, max_gap_s=GAP_S / 2)
    # Each record's latency is measured in `passes` runs over the same sequence; "raw" is
    # the first run, "min" the per-fixation minimum, which removes time slices lost to
    # other processes on a shared machine (the intrinsic cost).
    passes = 3
    lat = np.empty((passes, ns))
    base = np.empty((passes, ns))
    cam = np.empty((passes, ns))
    pixels = [np.concatenate((r.gaze_xy_px, r.keypoint_xy_px.reshape(-1, 2))) for r in records]
    for p in range(passes):
        stream.reset()
        for i, r in enumerate(records):
            t0 = time.perf_counter_ns()
            stream.push_fixation(r)
            lat[p, i] = time.perf_counter_ns() - t0
        for i, r in enumerate(records):
            t0 = time.perf_counter_ns()
            g, kp = stream._rays(r)
            position_distance(g[None, :], kp)
            base[p, i] = time.perf_counter_ns() - t0
        # The camera call alone (part of both rows above): the floor of the rays step.
        for i, px in enumerate(pixels):
            t0 = time.perf_counter_ns()
            d.camera.pixels_to_rays(px)
            cam[p, i] = time.perf_counter_ns() - t0
        step()
    raw_us, min_us, base_us, cam_us = lat[0] / 1e3, lat.min(axis=0) / 1e3, base.min(axis=0) / 1e3, cam.min(axis=0) / 1e3
    streaming = {
        "n_fixations": ns,
        "raw_p50_us": float(np.percentile(raw_us, 50)),
        "raw_p99_us": float(np.percentile(raw_us, 99)),
        "p50_us": float(np.percentile(min_us, 50)),
        "p99_us": float(np.percentile(min_us, 99)),
        "max_us": float(min_us.max()),
        "baseline_p50_us": float(np.percentile(base_us, 50)),
        "baseline_p99_us": float(np.percentile(base_us, 99)),
        "camera_p50_us": float(np.percentile(cam_us, 50)),
        "camera_p99_us": float(np.percentile(cam_us, 99)),
    }
    streaming["p99_ratio_to_baseline"] = streaming["p99_us"] / streaming["baseline_p99_us"]
    return rows, streaming


# ---------------------------------------------------------------------------- driver
def run_labeling_benchmark(
    out: Path,
    *,
    trajectories: int = 200,
    quick: bool = False,
    speed_fixations: int | None = None,
    skip_speed: bool = False,
    seed: int = 0,
    step_deg: float | None = None,
    console: Console | None = None,
) -> dict:
    """Run both sections, write CSV/PNG into ``out``, print tables; returns the numbers."""
    console = console or Console()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    step = step_deg if step_deg is not None else (5.0 if quick else 2.5)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console, transient=True) as progress:
        rows, gamma_rows = accuracy_sweep(trajectories=trajectories, step_deg=step, seed=seed, progress=progress)
        speed_rows, streaming = ([], None)
        if not skip_speed:
            n = speed_fixations or (10_000 if quick else 100_000)
            speed_rows, streaming = speed_benchmark(n, seed=seed, progress=progress)
    _write_csv(rows, out / "labeling_accuracy.csv")
    _write_csv(gamma_rows, out / "labeling_gamma.csv")
    png = plot_accuracy(
        rows, out / "labeling_accuracy.png",
        subtitle=f"seed Fig. 4.4 set-up: {trajectories} trajectories x 1000 samples at 30 Hz, 4 keypoints, 0.5° gaze noise, "
        f"constant offset rotation; default parameters (γ = {DEFAULT_GAMMA:g}), seed {seed}",
    )

    results = {"accuracy": rows, "gamma": gamma_rows, "targets": {}}
    for seg in ("true", "detector"):
        seg_rows = [r for r in rows if r["segmentation"] == seg]
        if not seg_rows:
            if seg == "detector":
                console.print("[yellow]event detector not available: the detector-segmentation sweep was skipped[/yellow]")
            continue
        table = Table(title=f"Labeling accuracy (%) vs gaze offset, {seg} segmentation, {trajectories} trajectories, defaults")
        table.add_column("offset (deg)", justify="right")
        for m in METHODS:
            table.add_column(LABELS[m], justify="right")
        table.add_column("fixations", justify="right")
        by = {}
        for r in seg_rows:
            by.setdefault(r["offset_deg"], {})[r["method"]] = r
        for off in sorted(by):
            table.add_row(f"{off:g}", *[f"{by[off][m]['accuracy_pct']:.1f}" for m in METHODS], str(by[off]["viterbi"]["n_fixations"]))
        console.print(table)
        t = check_targets(rows, seg)
        results["targets"][seg] = t
        s10 = t["viterbi_10_above_sequential_where_position_below_50"]
        console.print(
            f"targets ({seg}): Viterbi within 2 points of oracle at every offset: "
            f"{'MET' if t['viterbi_within_2_of_oracle'] else 'NOT MET'} (worst oracle − Viterbi {t['worst_oracle_minus_viterbi']:.1f}); "
            f"Viterbi ≥ sequential + 10 where position-only < 50 %: "
            + ("n/a (position-only never below 50 %)" if s10 is None else f"{'MET' if s10 else 'NOT MET'} (worst margin {t['worst_viterbi_minus_sequential']:.1f} over {t['offsets_with_position_below_50']} offsets)")
        )
    gt = Table(title=f"Viterbi accuracy (%) by gamma, true segmentation (default gamma {DEFAULT_GAMMA:g})")
    gt.add_column("offset (deg)", justify="right")
    for g in GAMMAS:
        gt.add_column(f"γ={g:g}", justify="right")
    byg = {}
    for r in gamma_rows:
        byg.setdefault(r["offset_deg"], {})[r["gamma"]] = r["viterbi_accuracy_pct"]
    for off in sorted(byg):
        gt.add_row(f"{off:g}", *[f"{byg[off][g]:.1f}" for g in GAMMAS])
    console.print(gt)

    if speed_rows:
        _write_csv(speed_rows, out / "labeling_speed.csv")
        st = Table(title=f"Labeling speed, {speed_rows[0]['n_fixations']} fixations x 10 keypoints (best of 3)")
        st.add_column("stage")
        st.add_column("seconds", justify="right")
        st.add_column("fixations/s", justify="right")
        st.add_column("x position features", justify="right")
        for r in speed_rows:
            st.add_row(r["stage"], f"{r['seconds']:.3f}", f"{r['fixations_per_s']:,.0f}", f"{r['ratio_to_position_features']:.2f}")
        console.print(st)
        ratio = speed_rows[4]["ratio_to_position_features"]
        console.print(f"target: Viterbi + marginals within 3x of the position features: {'MET' if ratio <= 3 else 'NOT MET'} ({ratio:.2f}x)")
        ss = Table(title=f"Streaming labeler, per-fixation latency, 10 keypoints, {streaming['n_fixations']} fixations")
        for col in ("", "p50 (µs)", "p99 (µs)"):
            ss.add_column(col, justify="right")
        ss.add_row("push_fixation, single run (raw, includes preemption)", f"{streaming['raw_p50_us']:.0f}", f"{streaming['raw_p99_us']:.0f}")
        ss.add_row("push_fixation, per-fixation min of 3 runs", f"{streaming['p50_us']:.0f}", f"{streaming['p99_us']:.0f}")
        ss.add_row("baseline: rays + position feature only (min of 3)", f"{streaming['baseline_p50_us']:.0f}", f"{streaming['baseline_p99_us']:.0f}")
        ss.add_row("  of which the camera call alone (min of 3)", f"{streaming['camera_p50_us']:.0f}", f"{streaming['camera_p99_us']:.0f}")
        console.print(ss)
        console.print(
            f"target: streaming p99 < 200 µs: {'MET' if streaming['p99_us'] < 200 else 'NOT MET'} "
            f"(min-of-3 p99 {streaming['p99_us']:.0f} µs = {streaming['p99_ratio_to_baseline']:.1f}x the position step; "
            f"single-run p99 {streaming['raw_p99_us']:.0f} µs)"
        )
        _write_csv([streaming], out / "labeling_streaming.csv")
        results["speed"] = speed_rows
        results["streaming"] = streaming
    console.print(f"wrote {out / 'labeling_accuracy.csv'}, {out / 'labeling_gamma.csv'}, {png}")
    return results
