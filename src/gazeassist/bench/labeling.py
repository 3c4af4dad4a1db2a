"""``gazeassist bench labeling``: accuracy vs gaze offset (seed Fig. 4.4), labeling speed, and
(``--task``) the held-out protocol on the simulated eating task.

Accuracy sweep: for each offset magnitude (degrees) the seed's synthetic trajectories
(:mod:`gazeassist.labeling.synthetic`, seeds fixed) are labelled by every method with its
default parameters (no tuning per offset), on the true segmentation and, when the event
detector is installed, on the fixations it finds. The sweep runs from 0° in fixed steps
until position-only accuracy falls below 40 %. Outputs ``labeling_accuracy.csv``,
``labeling_gamma.csv`` (Viterbi accuracy per gamma: how the default was chosen) and
``labeling_accuracy.png``.

Held out: the default (``hmm``) was designed with generator seed ``RW_DESIGN_SEED``;
report the sweep with ``--seed`` ``RW_REPORT_SEED`` (or any other). The task protocol is
described at :data:`TASK_DESIGN_SEED` below.

Speed: Viterbi + forward-backward marginals on many fixations x 10 keypoints beside the
in-run cost of computing just the position features (rays + 1 − cos θ) for the same
fixations; and the streaming labelers' per-fixation latency (fixed-gamma Viterbi and the
default HMM, same run) beside the in-run cost of the position step. Outputs
``labeling_speed.csv``.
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

METHODS = ("position", "sequential", "oracle", "viterbi", "offset", "hmm")
LABELS = {
    "hmm": "HMM fitted by EM (default)",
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


def _save_with_shared_legend(fig, axes, path: Path, *, legend_height: float, fontsize: float) -> Path:
    """One legend for every panel (the first panel's lines) below the grid, then save and close.

    ``legend_height``: the figure fraction (0-1) kept free at the bottom for the legend.
    """
    import matplotlib.pyplot as plt

    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=fontsize, frameon=False)
    fig.tight_layout(rect=(0, legend_height, 1, 1))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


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
        "hmm": ("tab:purple", "P", "-"),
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
    return _save_with_shared_legend(fig, axes, path, legend_height=0.11, fontsize=9)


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
    stream = StreamingLabeler(d.camera, d.names, max_gap_s=GAP_S / 2, gamma=DEFAULT_GAMMA)
    # The default streaming labeler (HMM: filter step, plus EM refits on a schedule).
    stream_hmm = StreamingLabeler(d.camera, d.names, max_gap_s=GAP_S / 2)
    # Each record's latency is measured in `passes` runs over the same sequence; "raw" is
    # the first run, "min" the per-fixation minimum, which removes time slices lost to
    # other processes on a shared machine (the intrinsic cost).
    passes = 3
    lat = np.empty((passes, ns))
    lat_hmm = np.empty((passes, ns))
    base = np.empty((passes, ns))
    cam = np.empty((passes, ns))
    pixels = [np.concatenate((r.gaze_xy_px, r.keypoint_xy_px.reshape(-1, 2))) for r in records]
    for p in range(passes):
        stream.reset()
        for i, r in enumerate(records):
            t0 = time.perf_counter_ns()
            stream.push_fixation(r)
            lat[p, i] = time.perf_counter_ns() - t0
        stream_hmm.reset()
        for i, r in enumerate(records):
            t0 = time.perf_counter_ns()
            stream_hmm.push_fixation(r)
            lat_hmm[p, i] = time.perf_counter_ns() - t0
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
    hmm_us = lat_hmm.min(axis=0) / 1e3
    streaming = {
        "n_fixations": ns,
        "raw_p50_us": float(np.percentile(raw_us, 50)),
        "raw_p99_us": float(np.percentile(raw_us, 99)),
        "p50_us": float(np.percentile(min_us, 50)),
        "p99_us": float(np.percentile(min_us, 99)),
        "max_us": float(min_us.max()),
        "mean_us": float(min_us.mean()),
        "hmm_p50_us": float(np.percentile(hmm_us, 50)),
        "hmm_p99_us": float(np.percentile(hmm_us, 99)),
        "hmm_max_us": float(hmm_us.max()),
        "hmm_mean_us": float(hmm_us.mean()),
        "hmm_n_refits": int(stream_hmm._hmm.n_refits),
        "baseline_p50_us": float(np.percentile(base_us, 50)),
        "baseline_p99_us": float(np.percentile(base_us, 99)),
        "camera_p50_us": float(np.percentile(cam_us, 50)),
        "camera_p99_us": float(np.percentile(cam_us, 99)),
    }
    streaming["p99_ratio_to_baseline"] = streaming["p99_us"] / streaming["baseline_p99_us"]
    streaming["hmm_p50_ratio_to_viterbi"] = streaming["hmm_p50_us"] / streaming["p50_us"]
    streaming["hmm_mean_ratio_to_viterbi"] = streaming["hmm_mean_us"] / streaming["mean_us"]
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
        ss = Table(title=f"Streaming labeler, per-fixation latency, 10 keypoints, {streaming['n_fixations']} fixations (fixed-gamma Viterbi unless said)")
        for col in ("", "p50 (µs)", "p99 (µs)"):
            ss.add_column(col, justify="right")
        ss.add_row("push_fixation, single run (raw, includes preemption)", f"{streaming['raw_p50_us']:.0f}", f"{streaming['raw_p99_us']:.0f}")
        ss.add_row("push_fixation, per-fixation min of 3 runs", f"{streaming['p50_us']:.0f}", f"{streaming['p99_us']:.0f}")
        ss.add_row(f"default HMM push_fixation, min of 3 (mean {streaming['hmm_mean_us']:.0f} µs incl. {streaming['hmm_n_refits']} EM refits, max {streaming['hmm_max_us'] / 1e3:.1f} ms)",
                   f"{streaming['hmm_p50_us']:.0f}", f"{streaming['hmm_p99_us']:.0f}")
        ss.add_row("baseline: rays + position feature only (min of 3)", f"{streaming['baseline_p50_us']:.0f}", f"{streaming['baseline_p99_us']:.0f}")
        ss.add_row("  of which the camera call alone (min of 3)", f"{streaming['camera_p50_us']:.0f}", f"{streaming['camera_p99_us']:.0f}")
        console.print(ss)
        console.print(
            f"target: streaming p99 < 200 µs: {'MET' if streaming['p99_us'] < 200 else 'NOT MET'} "
            f"(min-of-3 p99 {streaming['p99_us']:.0f} µs = {streaming['p99_ratio_to_baseline']:.1f}x the position step; "
            f"single-run p99 {streaming['raw_p99_us']:.0f} µs); default HMM p50 {streaming['hmm_p50_ratio_to_viterbi']:.2f}x, "
            f"mean {streaming['hmm_mean_ratio_to_viterbi']:.2f}x the fixed-gamma Viterbi (same run)"
        )
        _write_csv([streaming], out / "labeling_streaming.csv")
        results["speed"] = speed_rows
        results["streaming"] = streaming
    console.print(f"wrote {out / 'labeling_accuracy.csv'}, {out / 'labeling_gamma.csv'}, {png}")
    return results


# ---------------------------------------------------------------------------- the eating task, held out
#: Held-out protocol of the labeling defaults on the simulated eating task.
#:
#: - design set: study master seed ``TASK_DESIGN_SEED`` (its users and trial seeds,
#:   :func:`gazeassist.study.runner.study_plan`), every shipped scenario. Everything about
#:   the default labeler (the HMM's model, priors, EM starts) was designed and checked on
#:   these trials, and the random-walk benchmark's generator seed ``RW_DESIGN_SEED``.
#: - report set: master seed ``TASK_REPORT_SEED``: other simulated users (drawn afresh
#:   from the population) and other trial seeds; nothing was tuned on it. The random-walk
#:   sweep is reported with generator seed ``RW_REPORT_SEED``.
#: Both sets are reported side by side (in-sample = design, held out = report). The
#: baselines are position-only, Viterbi at its fixed default gamma, Viterbi at the best
#: fixed gamma of ``TASK_GAMMAS`` chosen *in hindsight on the set itself* (an upper bound
#: no fixed default reaches), Viterbi at the gamma chosen on the design set (a held-out
#: choice) and the offset-estimating Viterbi. Accuracy is tool-merged
#: (:func:`gazeassist.study.metrics.label_accuracy`: end_effector = fork_tip) against
#: :func:`gazeassist.study.metrics.truth_labels_for_fixations`, on I-BMM fixations; the
#: interval is a 95 % bootstrap over simulated users; the paired comparison is per user.
#: A control relabels each trial against the keypoints of another trial (the informative
#: signal removed): accuracy must collapse.
TASK_DESIGN_SEED = 0
TASK_REPORT_SEED = 1
RW_DESIGN_SEED = 0
RW_REPORT_SEED = 1
TASK_SCENARIOS = ("default", "obstacle", "stuck")
TASK_GAMMAS = (0.01, 0.03, 0.1, 0.3, 0.5, 0.7, 0.8, 0.9, 1.0)
TASK_METHODS = ("position", "viterbi", "offset", "hmm")
TASK_LABELS = {
    "position": "position only",
    "viterbi": "Viterbi, default gamma",
    "viterbi_best_gamma": "Viterbi, best gamma in hindsight",
    "viterbi_design_gamma": "Viterbi, gamma chosen on design set",
    "offset": "Viterbi + offset",
    "hmm": "HMM fitted by EM (default)",
    "hmm_streaming": "HMM, streaming (causal, fresh per trial)",
    "control_hmm": "control: HMM, keypoints of another trial",
}


def simulate_task_trials(scenario: str, seed: int, n_users: int, n_trials: int, *, progress: Progress | None = None) -> list[dict]:
    """Teleoperation trials of one scenario for the study plan of master ``seed``, with I-BMM fixations.

    Returns dicts with ``user``, ``trial``, ``result`` (TrialResult), ``fixations``, ``truth``.
    """
    import warnings

    from gazeassist.base.errors import DataWarning
    from gazeassist.events import detect_fixations
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.study.conditions import make_policy
    from gazeassist.study.metrics import truth_labels_for_fixations
    from gazeassist.study.runner import StudyConfig, study_plan

    cfg = StudyConfig(n_users=n_users, n_trials=n_trials, scenario=scenario, seed=seed, conditions=("teleoperation",))
    plan = study_plan(cfg)
    task = progress.add_task(f"simulating {scenario}, seed {seed}", total=len(plan)) if progress else None
    out = []
    for ui, user, tracker, ti, trial_seed, cond in plan:
        result = run_trial(TrialConfig(user=user, tracker=tracker, seed=trial_seed, scenario=scenario, trial_id=f"{user.user_id}_trial{ti}"),
                           policy=make_policy(cond))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataWarning)
            fix = detect_fixations(result.gaze, result.camera, method=cfg.detector).fixations
        out.append({"user": ui, "trial": ti, "result": result, "fixations": fix, "truth": truth_labels_for_fixations(fix, result.ground_truth)})
        if progress:
            progress.advance(task)
    return out


def _task_labels(trials: list[dict]) -> list[dict[str, np.ndarray]]:
    """Per trial: labels by every method, Viterbi at every gamma and the control."""
    import warnings

    from gazeassist.base.errors import DataWarning

    out = []
    for k, tr in enumerate(trials):
        r, fix = tr["result"], tr["fixations"]
        labs: dict[str, np.ndarray] = {}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DataWarning)
            vit = make_labeler("viterbi")
            feats = vit.features(fix, r.gaze, r.keypoints, r.camera)
            vit.classes_ = feats.names
            for m in TASK_METHODS:
                lab = make_labeler(m)
                if m == "hmm":
                    labs[m] = lab.label(fix, r.gaze, r.keypoints, r.camera)[0]
                    # What the streaming labeler says fixation by fixation (fresh per trial:
                    # generic parameters until its calibration fit), as in the closed loop.
                    hfeats = lab.features(fix, r.gaze, r.keypoints, r.camera)
                    labs["hmm_streaming"] = lab.decode_causal(hfeats)[0]
                else:
                    lab.classes_ = feats.names
                    labs[m] = lab.decode_features(feats)[0]
            for g in TASK_GAMMAS:
                labs[f"gamma={g:g}"] = vit.decode_features(feats, gamma=g)[0]
            other = trials[(k + 1) % len(trials)]["result"]
            if len(trials) > 1:
                try:
                    labs["control_hmm"] = make_labeler("hmm").label(fix, r.gaze, other.keypoints, r.camera)[0]
                except Exception:  # keypoints of another clock range: the control cannot run on this pair
                    pass
        out.append(labs)
    return out


def _bootstrap_ci(per_user_correct: np.ndarray, per_user_n: np.ndarray, *, seed: int = 0, n_boot: int = 2000) -> tuple[float, float]:
    """95 % bootstrap interval (percent) of pooled accuracy, resampling simulated users."""
    rng = np.random.default_rng(seed)
    k = len(per_user_n)
    idx = rng.integers(0, k, size=(n_boot, k))
    acc = per_user_correct[idx].sum(axis=1) / np.maximum(per_user_n[idx].sum(axis=1), 1)
    lo, hi = np.percentile(100.0 * acc, [2.5, 97.5])
    return float(lo), float(hi)


def _score_set(trials: list[dict], labels: list[dict[str, np.ndarray]], design_gamma: dict[str, float] | None) -> tuple[list[dict], dict]:
    """Rows (one per method) for one set of trials of one scenario, and per-user accuracies."""
    from gazeassist.sim.gaze_model import NONE_TARGET
    from gazeassist.study.metrics import merge_tool, tool_share

    users = sorted({t["user"] for t in trials})
    methods = list(labels[0].keys())
    per_user = {m: np.zeros(len(users)) for m in methods}
    n_user = np.zeros(len(users))
    for tr, labs in zip(trials, labels):
        u = users.index(tr["user"])
        truth = merge_tool(tr["truth"])
        n_user[u] += len(truth)
        for m in methods:
            if m in labs:
                per_user[m][u] += np.sum(merge_tool(labs[m]) == truth)
    acc = {m: 100.0 * per_user[m].sum() / max(n_user.sum(), 1) for m in methods}
    gammas = [m for m in methods if m.startswith("gamma=")]
    best_g = max(gammas, key=lambda m: (acc[m], -float(m.split("=")[1])))
    derived = {"viterbi_best_gamma": best_g}
    if design_gamma is not None:
        derived["viterbi_design_gamma"] = design_gamma["gamma"]
    rows = []
    truth_all = np.concatenate([t["truth"] for t in trials]) if trials else np.zeros(0, str)
    extra = [m for m in ("hmm_streaming", "control_hmm") if m in methods]
    for name in list(TASK_METHODS) + list(derived) + extra:
        src = derived.get(name, name)
        pred_all = np.concatenate([labs[src] for labs in labels if src in labs])
        t_all = truth_all if len(pred_all) == len(truth_all) else np.concatenate([t["truth"] for t, labs in zip(trials, labels) if src in labs])
        lo, hi = _bootstrap_ci(per_user[src], n_user)
        is_none, said_none = t_all == NONE_TARGET, pred_all == NONE_TARGET
        rows.append({
            "method": name,
            "gamma": float(src.split("=")[1]) if src.startswith("gamma=") else float("nan"),
            "accuracy_pct": acc[src],
            "ci_low_pct": lo,
            "ci_high_pct": hi,
            "exact_accuracy_pct": 100.0 * float(np.mean(pred_all == t_all)) if len(t_all) else float("nan"),
            "tool_share_labeled_pct": 100.0 * tool_share(pred_all),
            "tool_share_truth_pct": 100.0 * tool_share(t_all),
            "none_precision_pct": 100.0 * float(np.mean(is_none[said_none])) if said_none.any() else float("nan"),
            "none_recall_pct": 100.0 * float(np.mean(said_none[is_none])) if is_none.any() else float("nan"),
            "n_none_truth": int(is_none.sum()),
            "n_fixations": int(len(t_all)),
            "n_users": len(users),
            "n_trials": len(trials),
        })
    user_acc = {m: 100.0 * per_user[m] / np.maximum(n_user, 1) for m in methods}
    user_acc["viterbi_best_gamma"] = user_acc[best_g]
    return rows, {"per_user": user_acc, "best_gamma": float(best_g.split("=")[1])}


def task_protocol(
    *,
    scenarios: tuple[str, ...] = TASK_SCENARIOS,
    n_users: int = 8,
    n_trials: int = 3,
    design_seed: int = TASK_DESIGN_SEED,
    report_seed: int = TASK_REPORT_SEED,
    progress: Progress | None = None,
) -> tuple[list[dict], list[dict]]:
    """The held-out protocol on the eating task: (rows, paired comparisons).

    Rows: one per (set, scenario, method) with accuracy (tool-merged, %, 95 % user
    bootstrap interval), tool share labeled vs truth, ``none`` precision/recall and counts.
    Paired: per scenario and set, the per-user accuracy difference of the default (hmm)
    against the best of {position, Viterbi at its best gamma in hindsight, offset}, with a
    95 % t interval and the paired t-test p value.
    """
    from scipy import stats

    rows, paired = [], []
    for scen in scenarios:
        design_choice = None
        for set_name, seed in (("design", design_seed), ("report", report_seed)):
            trials = simulate_task_trials(scen, seed, n_users, n_trials, progress=progress)
            labels = _task_labels(trials)
            r, info = _score_set(trials, labels, design_choice)
            if set_name == "design":
                design_choice = {"gamma": f"gamma={info['best_gamma']:g}"}
            for row in r:
                rows.append({"set": set_name, "seed": seed, "scenario": scen, **row})
            base = {m: next(x for x in r if x["method"] == m)["accuracy_pct"] for m in ("position", "viterbi_best_gamma", "offset")}
            best = max(base, key=base.get)
            diff = info["per_user"]["hmm"] - info["per_user"][best]
            k = len(diff)
            sd = float(np.std(diff, ddof=1)) if k > 1 else float("nan")
            half = float(stats.t.ppf(0.975, k - 1) * sd / np.sqrt(k)) if k > 1 else float("nan")
            p = float(stats.ttest_rel(info["per_user"]["hmm"], info["per_user"][best]).pvalue) if k > 1 and sd > 0 else float("nan")
            paired.append({"set": set_name, "scenario": scen, "baseline": best, "mean_diff_pct": float(np.mean(diff)),
                           "ci_low_pct": float(np.mean(diff)) - half, "ci_high_pct": float(np.mean(diff)) + half, "p_value": p, "n_users": k})
    return rows, paired


def check_task_targets(rows: list[dict], set_name: str = "report") -> dict:
    """Issue 9's targets per scenario on one set: hmm within 0.5 of the best baseline and >= 93 %; tool share within 2 points."""
    out = {}
    for scen in sorted({r["scenario"] for r in rows if r["set"] == set_name}):
        by = {r["method"]: r for r in rows if r["set"] == set_name and r["scenario"] == scen}
        best = max(by[m]["accuracy_pct"] for m in ("position", "viterbi_best_gamma", "offset"))
        h = by["hmm"]
        out[scen] = {
            "hmm_pct": h["accuracy_pct"],
            "best_baseline_pct": best,
            "within_half_point_of_best": bool(h["accuracy_pct"] >= best - 0.5),
            "at_least_93": bool(h["accuracy_pct"] >= 93.0),
            "tool_share_error_points": h["tool_share_labeled_pct"] - h["tool_share_truth_pct"],
            "tool_share_within_2_points": bool(abs(h["tool_share_labeled_pct"] - h["tool_share_truth_pct"]) <= 2.0),
        }
    return out


def run_task_benchmark(out: Path, *, n_users: int = 8, n_trials: int = 3, scenarios: tuple[str, ...] = TASK_SCENARIOS,
                       design_seed: int = TASK_DESIGN_SEED, report_seed: int = TASK_REPORT_SEED, console: Console | None = None) -> dict:
    """Run :func:`task_protocol`, print the tables, write ``labeling_task.csv`` and ``labeling_task_paired.csv``."""
    console = console or Console(width=160)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console, transient=True) as progress:
        rows, paired = task_protocol(scenarios=scenarios, n_users=n_users, n_trials=n_trials, design_seed=design_seed, report_seed=report_seed, progress=progress)
    _write_csv(rows, out / "labeling_task.csv")
    _write_csv(paired, out / "labeling_task_paired.csv")
    order = ["position", "viterbi", "viterbi_best_gamma", "viterbi_design_gamma", "offset", "hmm", "hmm_streaming", "control_hmm"]
    for scen in scenarios:
        t = Table(title=f"Labeling accuracy on the eating task, scenario '{scen}' (tool-merged %, 95 % CI over users; "
                        f"design seed {design_seed} = in-sample, report seed {report_seed} = held out; {n_users} users x {n_trials} trials each)")
        t.add_column("method")
        for s in ("design", "report"):
            t.add_column(f"{s}: accuracy", justify="right")
        t.add_column("report: tool share labeled / truth", justify="right")
        t.add_column("report: none P / R (n)", justify="right")
        for m in order:
            cells = []
            for s in ("design", "report"):
                r = next((x for x in rows if x["set"] == s and x["scenario"] == scen and x["method"] == m), None)
                if r is None:
                    cells.append("–")
                    continue
                g = f" (γ={r['gamma']:g})" if r["gamma"] == r["gamma"] else ""
                cells.append(f"{r['accuracy_pct']:.1f} [{r['ci_low_pct']:.1f}, {r['ci_high_pct']:.1f}]{g}")
            r = next((x for x in rows if x["set"] == "report" and x["scenario"] == scen and x["method"] == m), None)
            if r is None:
                continue
            pr = "–" if r["none_precision_pct"] != r["none_precision_pct"] else f"{r['none_precision_pct']:.0f}"
            rc = "–" if r["none_recall_pct"] != r["none_recall_pct"] else f"{r['none_recall_pct']:.0f}"
            t.add_row(TASK_LABELS[m], *cells, f"{r['tool_share_labeled_pct']:.1f} / {r['tool_share_truth_pct']:.1f}", f"{pr} / {rc} ({r['n_none_truth']})")
        console.print(t)
    pt = Table(title="Paired per-user difference, HMM minus the best baseline of the set (points, 95 % t interval)")
    for c in ("set", "scenario", "baseline", "mean diff", "95 % CI", "p", "users"):
        pt.add_column(c, justify="right")
    for p in paired:
        pt.add_row(p["set"], p["scenario"], p["baseline"], f"{p['mean_diff_pct']:+.2f}", f"[{p['ci_low_pct']:+.2f}, {p['ci_high_pct']:+.2f}]", f"{p['p_value']:.3f}", str(p["n_users"]))
    console.print(pt)
    targets = check_task_targets(rows, "report")
    for scen, tg in targets.items():
        console.print(f"targets ({scen}, held out): HMM {tg['hmm_pct']:.1f} % vs best baseline {tg['best_baseline_pct']:.1f} %: "
                      f"within 0.5 {'MET' if tg['within_half_point_of_best'] else 'NOT MET'}; >= 93 % {'MET' if tg['at_least_93'] else 'NOT MET'}; "
                      f"tool share error {tg['tool_share_error_points']:+.1f} points: {'MET' if tg['tool_share_within_2_points'] else 'NOT MET'}")
    console.print(f"wrote {out / 'labeling_task.csv'}, {out / 'labeling_task_paired.csv'}")
    return {"rows": rows, "paired": paired, "targets": targets}


# ---------------------------------------------------------------------------- offset sweep, crowded scenes
#: Offset sweep on the eating task (``gazeassist bench labeling --offset-sweep``, issue 19
#: "Labels under the new generator"): every trial is simulated with the default gaze
#: generator (``taskstate``) and re-run at each tracker rotation offset of
#: ``SWEEP_OFFSETS_DEG`` (the session's :class:`~gazeassist.sim.eyetracker.TrackerParams`
#: with ``offset_deg`` replaced; its direction, the parallax, shift, drift and noise stay the
#: session's own, so the offsets are paired on the same gaze). Scenarios: ``default`` and
#: ``crowded`` (large morsels packed together, a box beside the plate, the user farther
#: back, the tracker calibrated at 2.5 m: parallax that is not one rotation).
#:
#: Held out: anything chosen for the labelers is chosen on the design seed
#: ``SWEEP_DESIGN_SEED`` only and reported on ``SWEEP_REPORT_SEEDS`` (study master seeds,
#: fresh users and trials, never looked at while designing). Targets, on the report seeds
#: pooled and per seed: the default (``hmm``) at least 93 % and not behind position-only,
#: at every (scenario, offset).
SWEEP_OFFSETS_DEG = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
SWEEP_SCENARIOS = ("default", "crowded")
SWEEP_DESIGN_SEED = 0
SWEEP_REPORT_SEEDS = (11, 12)
SWEEP_METHODS = ("position", "viterbi", "offset", "hmm", "hmm_streaming")
SWEEP_TARGET_PCT = 93.0


def _sweep_labels(result, fix) -> dict[str, np.ndarray]:
    """Labels of one trial's fixations by every method of :data:`SWEEP_METHODS`."""
    labs: dict[str, np.ndarray] = {}
    vit = make_labeler("viterbi")
    feats = vit.features(fix, result.gaze, result.keypoints, result.camera)
    for m in ("position", "viterbi", "offset"):
        lab = make_labeler(m)
        lab.classes_ = feats.names
        labs[m] = lab.decode_features(feats)[0]
    hmm = make_labeler("hmm")
    hfeats = hmm.features(fix, result.gaze, result.keypoints, result.camera)
    labs["hmm"] = hmm.decode_features(hfeats)[0]
    labs["hmm_streaming"] = hmm.decode_causal(hfeats)[0]
    return labs


def sweep_trials(scenario: str, seed: int, n_users: int, n_trials: int, offsets_deg=SWEEP_OFFSETS_DEG, *,
                 progress: Progress | None = None) -> list[dict]:
    """Teleoperation trials of the study plan of master ``seed``, each at every tracker offset.

    Returns one dict per (trial, offset): ``user``, ``trial``, ``offset_deg``, ``truth``
    (the simulator's looked-at object per I-BMM fixation), ``labels`` (method -> labels).
    """
    import warnings
    from dataclasses import replace

    from gazeassist.base.errors import DataWarning
    from gazeassist.events import detect_fixations
    from gazeassist.sim.trial import TrialConfig, run_trial
    from gazeassist.study.conditions import make_policy
    from gazeassist.study.metrics import truth_labels_for_fixations
    from gazeassist.study.runner import StudyConfig, study_plan

    cfg = StudyConfig(n_users=n_users, n_trials=n_trials, scenario=scenario, seed=seed, conditions=("teleoperation",))
    plan = study_plan(cfg)
    task = progress.add_task(f"sweep {scenario}, seed {seed}", total=len(plan) * len(offsets_deg)) if progress else None
    out = []
    for ui, user, tracker, ti, trial_seed, cond in plan:
        for off in offsets_deg:
            tr = replace(tracker, offset_deg=float(off))
            result = run_trial(TrialConfig(user=user, tracker=tr, seed=trial_seed, scenario=scenario, trial_id=f"{user.user_id}_trial{ti}"),
                               policy=make_policy(cond))
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                fix = detect_fixations(result.gaze, result.camera, method=cfg.detector).fixations
                labels = _sweep_labels(result, fix)
            out.append({"user": ui, "trial": ti, "offset_deg": float(off), "truth": truth_labels_for_fixations(fix, result.ground_truth),
                        "labels": labels, "generator": result.info.get("gaze_generator", "")})
            if progress:
                progress.advance(task)
    return out


def score_sweep(records: list[dict], *, methods=SWEEP_METHODS) -> list[dict]:
    """Accuracy rows (tool-merged %, 95 % bootstrap interval over users) per offset and method."""
    from gazeassist.study.metrics import merge_tool

    rows = []
    for off in sorted({r["offset_deg"] for r in records}):
        recs = [r for r in records if r["offset_deg"] == off]
        users = sorted({r["user"] for r in recs})
        n_user = np.zeros(len(users))
        correct = {m: np.zeros(len(users)) for m in methods}
        for r in recs:
            u = users.index(r["user"])
            truth = merge_tool(r["truth"])
            n_user[u] += len(truth)
            for m in methods:
                correct[m][u] += np.sum(merge_tool(r["labels"][m]) == truth)
        for m in methods:
            lo, hi = _bootstrap_ci(correct[m], n_user)
            rows.append({"offset_deg": off, "method": m, "accuracy_pct": 100.0 * correct[m].sum() / max(n_user.sum(), 1),
                         "ci_low_pct": lo, "ci_high_pct": hi, "n_fixations": int(n_user.sum()), "n_users": len(users),
                         "n_trials": len(recs)})
    return rows


def sweep_confusion(records: list[dict], method: str = "hmm") -> list[dict]:
    """Off-diagonal counts (offset, truth, predicted, count), tool-merged, largest first."""
    from gazeassist.study.metrics import merge_tool

    counts: dict[tuple, int] = {}
    for r in records:
        for t, p in zip(merge_tool(r["truth"]), merge_tool(r["labels"][method])):
            if t != p:
                key = (r["offset_deg"], str(t), str(p))
                counts[key] = counts.get(key, 0) + 1
    return [{"method": method, "offset_deg": k[0], "truth": k[1], "predicted": k[2], "count": v}
            for k, v in sorted(counts.items(), key=lambda kv: (kv[0][0], -kv[1]))]


def offset_sweep_protocol(*, scenarios=SWEEP_SCENARIOS, offsets_deg=SWEEP_OFFSETS_DEG, n_users: int = 6, n_trials: int = 2,
                          design_seed: int = SWEEP_DESIGN_SEED, report_seeds=SWEEP_REPORT_SEEDS,
                          progress: Progress | None = None) -> tuple[list[dict], list[dict]]:
    """(accuracy rows, confusion rows) of the sweep: one set per seed (design, then each report
    seed) and the report seeds pooled (``set`` = ``report``, ``seed`` = -1)."""
    rows, confusion = [], []
    for scen in scenarios:
        pooled = []
        for set_name, seed in [("design", design_seed)] + [("report_seed", s) for s in report_seeds]:
            recs = sweep_trials(scen, seed, n_users, n_trials, offsets_deg, progress=progress)
            for r in recs:
                r["user"] = (seed, r["user"])  # users of different seeds are different people
            for row in score_sweep(recs):
                rows.append({"scenario": scen, "set": set_name, "seed": seed, **row})
            for m in ("hmm", "position"):
                for c in sweep_confusion(recs, m):
                    confusion.append({"scenario": scen, "set": set_name, "seed": seed, **c})
            if set_name != "design":
                pooled.extend(recs)
        for row in score_sweep(pooled):
            rows.append({"scenario": scen, "set": "report", "seed": -1, **row})
    return rows, confusion


def check_sweep_targets(rows: list[dict]) -> list[dict]:
    """Per (scenario, offset, report set or seed): the default >= 93 % and >= position-only."""
    out = []
    keys = sorted({(r["scenario"], r["offset_deg"], r["set"], r["seed"]) for r in rows if r["set"] != "design"})
    for scen, off, set_name, seed in keys:
        by = {r["method"]: r["accuracy_pct"] for r in rows if (r["scenario"], r["offset_deg"], r["set"], r["seed"]) == (scen, off, set_name, seed)}
        out.append({"scenario": scen, "offset_deg": off, "set": set_name, "seed": seed, "hmm_pct": by["hmm"], "position_pct": by["position"],
                    "at_least_93": bool(by["hmm"] >= SWEEP_TARGET_PCT), "not_behind_position": bool(by["hmm"] >= by["position"])})
    return out


def plot_sweep(rows: list[dict], path: Path) -> Path:
    """Accuracy (%) vs offset (log scale), one panel per scenario; report pooled solid, design dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scens = sorted({r["scenario"] for r in rows}, key=lambda s: (s != "default", s))
    fig, axes = plt.subplots(1, len(scens), figsize=(6.2 * len(scens), 5.0), squeeze=False, sharey=True)
    colors = {"position": "tab:gray", "viterbi": "tab:blue", "offset": "tab:green", "hmm": "tab:purple", "hmm_streaming": "tab:pink"}
    for ax, scen in zip(axes[0], scens):
        for m in SWEEP_METHODS:
            for set_name, ls in (("report", "-"), ("design", ":")):
                pts = sorted((r["offset_deg"], r["accuracy_pct"], r["ci_low_pct"], r["ci_high_pct"]) for r in rows
                             if r["scenario"] == scen and r["set"] == set_name and r["method"] == m)
                if not pts:
                    continue
                x, y, lo, hi = map(np.asarray, zip(*pts))
                ax.plot(x, y, color=colors[m], linestyle=ls, marker="o" if set_name == "report" else None, markersize=4,
                        label=f"{TASK_LABELS.get(m, m)} ({'held out' if set_name == 'report' else 'design'})")
                if set_name == "report":
                    ax.fill_between(x, lo, hi, color=colors[m], alpha=0.12, linewidth=0)
        ax.axhline(SWEEP_TARGET_PCT, color="tab:red", linewidth=0.8, linestyle="-.", label="target 93 %")
        ax.set_xscale("log", base=2)
        ax.set_xticks(sorted({r["offset_deg"] for r in rows}))
        ax.get_xaxis().set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
        ax.set_xlabel("tracker rotation offset (degrees)")
        ax.set_title(f"scenario '{scen}', taskstate gaze")
        ax.grid(True, alpha=0.3)
    axes[0][0].set_ylabel("fixations labelled correctly (tool-merged %)")
    return _save_with_shared_legend(fig, axes, path, legend_height=0.16, fontsize=8)


def run_sweep_benchmark(out: Path, *, scenarios=SWEEP_SCENARIOS, offsets_deg=SWEEP_OFFSETS_DEG, n_users: int = 6, n_trials: int = 2,
                        design_seed: int = SWEEP_DESIGN_SEED, report_seeds=SWEEP_REPORT_SEEDS, console: Console | None = None) -> dict:
    """Run :func:`offset_sweep_protocol`; print the table; write ``labeling_sweep.csv``,
    ``labeling_sweep_confusion.csv``, ``labeling_sweep_targets.csv`` and ``labeling_sweep.png``."""
    console = console or Console(width=170)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn(), console=console, transient=True) as progress:
        rows, confusion = offset_sweep_protocol(scenarios=scenarios, offsets_deg=offsets_deg, n_users=n_users, n_trials=n_trials,
                                                design_seed=design_seed, report_seeds=report_seeds, progress=progress)
    targets = check_sweep_targets(rows)
    _write_csv(rows, out / "labeling_sweep.csv")
    if confusion:
        _write_csv(confusion, out / "labeling_sweep_confusion.csv")
    _write_csv(targets, out / "labeling_sweep_targets.csv")
    png = plot_sweep(rows, out / "labeling_sweep.png")
    for scen in scenarios:
        t = Table(title=f"Labeling accuracy vs tracker offset, scenario '{scen}', taskstate gaze (tool-merged %, held out = report seeds "
                        f"{', '.join(map(str, report_seeds))} pooled [95 % CI over users]; design = seed {design_seed}; "
                        f"{n_users} users x {n_trials} trials per seed)")
        t.add_column("offset (deg)", justify="right")
        for m in SWEEP_METHODS:
            t.add_column(f"{m}: held out", justify="right")
            t.add_column("design", justify="right")
        for off in offsets_deg:
            cells = []
            for m in SWEEP_METHODS:
                for s in ("report", "design"):
                    r = next(x for x in rows if x["scenario"] == scen and x["set"] == s and x["offset_deg"] == off and x["method"] == m)
                    cells.append(f"{r['accuracy_pct']:.1f} [{r['ci_low_pct']:.0f}, {r['ci_high_pct']:.0f}]" if s == "report" else f"{r['accuracy_pct']:.1f}")
            t.add_row(f"{off:g}", *cells)
        console.print(t)
    bad = [x for x in targets if not (x["at_least_93"] and x["not_behind_position"])]
    pooled = [x for x in targets if x["set"] == "report"]
    console.print(f"targets (held out, pooled): HMM >= 93 % at {sum(x['at_least_93'] for x in pooled)}/{len(pooled)} (scenario, offset) cells, "
                  f"not behind position-only at {sum(x['not_behind_position'] for x in pooled)}/{len(pooled)}")
    for x in bad:
        console.print(f"  NOT MET: {x['scenario']} {x['offset_deg']:g}° {x['set'] if x['seed'] < 0 else 'seed ' + str(x['seed'])}: "
                      f"HMM {x['hmm_pct']:.1f} %, position {x['position_pct']:.1f} %")
    console.print(f"wrote {out / 'labeling_sweep.csv'}, {out / 'labeling_sweep_confusion.csv'}, {out / 'labeling_sweep_targets.csv'}, {png}")
    return {"rows": rows, "confusion": confusion, "targets": targets}
