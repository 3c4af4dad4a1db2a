"""``gazeassist bench events``: speed of event detection beside in-run baselines.

Batch: the detectors (fit + predict + fixations + per-sample events, via
:func:`gazeassist.events.detect_fixations`) on hours of synthetic 120 Hz gaze, against a
plain numpy pass over the same pixel arrays: pinhole pixels -> unit rays -> angle between
consecutive rays (``atan2(|a x b|, a . b)``) / dt. That is the least any ray-based
detector has to do, so the ratio says what classification and post-processing cost on top.

Streaming: per-push latency of :class:`gazeassist.events.StreamingDetector` over many
samples, beside the same loop calling a function that does nothing (the cost of the loop
and the clock themselves). I-VT also runs on the same gaze seen through Pupil Core's two
default (distorted) world cameras, reported as a ratio to the undistorted run, beside the
per-sample OpenCV undistortion the streaming detector used before (on fewer pushes).

A second, tuned numpy baseline (in place, chord angle) is printed too: it is the stricter
yardstick, since the plain pass spends time in ``np.cross`` and temporaries.

Times are the best of ``repeats`` runs (batch) so other load on the machine inflates them
less; ratios, not absolute times, are the result.
"""

from __future__ import annotations

import gc
import time
import warnings

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from gazeassist.base import CameraModel, DataWarning
from gazeassist.io.pupil_export import PUPIL_CORE_DEFAULT_CAMERA, PUPIL_CORE_V3_DEFAULT_CAMERA
from gazeassist.events import StreamingDetector, detect_fixations, make_detector
from gazeassist.events.synthetic import synthetic_gaze

RATE_HZ = 120.0
#: Targets from the issue: batch ratio to the baseline, and streaming p99.
TARGET_RATIO = {"ivt": 2.0, "ibmm": 5.0}
TARGET_P99_US = 50.0
#: The camera of the synthetic recording (a Pupil Core-like 1280x720 world camera).
CAMERA = CameraModel.pinhole(1280, 720, 900.0)


def numpy_baseline(x_px: np.ndarray, y_px: np.ndarray, timestamp_s: np.ndarray, camera: CameraModel) -> np.ndarray:
    """Plain numpy angular velocity (deg/s) between consecutive samples, from pixels."""
    nx = (x_px - camera.K[0, 2]) / camera.fx
    ny = (y_px - camera.K[1, 2]) / camera.fy
    r = np.column_stack([nx, ny, np.ones_like(nx)])
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    a, b = r[:-1], r[1:]
    c = np.cross(a, b)
    return np.degrees(np.arctan2(np.linalg.norm(c, axis=1), np.einsum("ij,ij->i", a, b))) / np.diff(timestamp_s)


def tuned_baseline(x_px: np.ndarray, y_px: np.ndarray, timestamp_s: np.ndarray, camera: CameraModel) -> np.ndarray:
    """The same velocity as :func:`numpy_baseline`, written for speed (in-place, chord angle).

    A stricter yardstick than the plain pass: what a careful numpy author gets for the
    velocity alone.
    """
    r = np.empty((len(x_px), 3))
    np.subtract(x_px, camera.K[0, 2], out=r[:, 0])
    r[:, 0] /= camera.fx
    np.subtract(y_px, camera.K[1, 2], out=r[:, 1])
    r[:, 1] /= camera.fy
    r[:, 2] = 1.0
    r /= np.sqrt(np.einsum("ij,ij->i", r, r))[:, None]
    d = r[1:] - r[:-1]
    a = np.sqrt(np.einsum("ij,ij->i", d, d))
    a *= 0.5
    np.arcsin(a, out=a)
    a *= 2.0 * 180.0 / np.pi
    a /= np.diff(timestamp_s)
    return a


def best_of(fn, repeats: int) -> tuple[float, object]:
    """(fastest wall time of ``repeats`` calls of ``fn``, seconds; the last result)."""
    best, out = np.inf, None
    for _ in range(repeats):
        gc.collect()
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _latency_stats_us(lat_ns: np.ndarray) -> dict:
    """p50, p99, p99.9, max and mean of per-call latencies (given in ns), microseconds."""
    return {
        "p50_us": float(np.percentile(lat_ns, 50)) / 1e3,
        "p99_us": float(np.percentile(lat_ns, 99)) / 1e3,
        "p999_us": float(np.percentile(lat_ns, 99.9)) / 1e3,
        "max_us": float(lat_ns.max()) / 1e3,
        "mean_us": float(lat_ns.mean()) / 1e3,
    }


def _latencies(push, T, X, Y, C) -> np.ndarray:
    n = len(T)
    lat = np.empty(n, dtype=np.int64)
    clock = time.perf_counter_ns
    for i in range(n):
        a = clock()
        push(T[i], X[i], Y[i], C[i])
        lat[i] = clock() - a
    return lat


def _noop(t, x, y, c):
    return None


def run_events_benchmark(*, hours: float, pushes: int, repeats: int, seed: int, console: Console) -> dict:
    """Run the batch and streaming measurements and print two tables; returns the numbers."""
    n_batch = int(round(hours * 3600 * RATE_HZ))
    results: dict = {"batch": {}, "streaming": {}}
    methods = ("ivt", "ibmm", "idt")
    with Progress(TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console, transient=True) as progress:
        task = progress.add_task("synthetic gaze", total=3 + len(methods) * (1 + repeats) + 2 * len(methods))
        gaze, _ = synthetic_gaze(hours * 3600.0, RATE_HZ, CAMERA, seed=seed, blink_rate_hz=0.1)
        progress.advance(task)
        x, y, t = gaze.x_px, gaze.y_px, gaze.timestamp_s
        progress.update(task, description="numpy baseline")
        base_s, _ = best_of(lambda: numpy_baseline(x, y, t, CAMERA), repeats)
        tuned_s, _ = best_of(lambda: tuned_baseline(x, y, t, CAMERA), repeats)
        progress.advance(task)
        results["batch"]["baseline"] = {"seconds": base_s}
        results["batch"]["tuned_baseline"] = {"seconds": tuned_s}
        for m in methods:
            progress.update(task, description=f"batch {m}")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                detect_fixations(gaze.slice(slice(0, 10_000)), CAMERA, method=m)  # warm-up
                progress.advance(task)
                secs = np.inf
                res = None
                for _ in range(repeats):
                    s, res = best_of(lambda: detect_fixations(gaze, CAMERA, method=m), 1)
                    secs = min(secs, s)
                    progress.advance(task)
            results["batch"][m] = {"seconds": secs, "n_fixations": len(res.fixations)}

        # Streaming: the first `pushes` samples (regenerated if the batch data is shorter).
        if pushes > len(gaze):
            sgaze, _ = synthetic_gaze(pushes / RATE_HZ + 1.0, RATE_HZ, CAMERA, seed=seed + 1, blink_rate_hz=0.1)
        else:
            sgaze = gaze
        sl = slice(0, pushes)
        T = sgaze.timestamp_s[sl].tolist()
        X = sgaze.x_px[sl].tolist()
        Y = sgaze.y_px[sl].tolist()
        C = sgaze.confidence[sl].tolist()
        calib = sgaze.slice(slice(0, min(len(sgaze), int(300 * RATE_HZ))))  # 5 min calibration
        progress.update(task, description="streaming loop baseline")
        base_lat = _latencies(_noop, T, X, Y, C)
        for m in methods:
            progress.update(task, description=f"streaming {m} ({pushes:,} pushes)")
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                det = make_detector(m).fit(calib, CAMERA)
            sd = StreamingDetector(det, CAMERA)
            progress.advance(task)
            lat = _latencies(sd.push, T, X, Y, C)
            n_fix = sd._n_fix + len(sd.flush())
            progress.advance(task)
            results["streaming"][m] = {**_latency_stats_us(lat), "n_fixations": n_fix}
        results["streaming"]["loop"] = _latency_stats_us(base_lat)

        # Distorted cameras: the same rays as pixels of Pupil Core's default cameras.
        progress.update(task, description="streaming ivt, distorted cameras")
        xy = np.column_stack([sgaze.x_px[sl], sgaze.y_px[sl]])
        rays = CAMERA.pixels_to_rays(xy)
        for tag, cam in (("pupil-3.x (8 coeff)", PUPIL_CORE_V3_DEFAULT_CAMERA), ("pupil-2.x (5 coeff)", PUPIL_CORE_DEFAULT_CAMERA)):
            dxy = cam.rays_to_pixels(rays)
            DX, DY = dxy[:, 0].tolist(), dxy[:, 1].tolist()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DataWarning)
                dcal = synthetic_gaze(1.0, RATE_HZ, CAMERA, seed=seed)[0]
                det = make_detector("ivt").fit(dcal, cam)
                sd = StreamingDetector(det, cam)
                lat = _latencies(sd.push, T, DX, DY, C)
                results["streaming"][f"ivt {tag}"] = {**_latency_stats_us(lat), "n_fixations": sd._n_fix + len(sd.flush())}
                # Before: one OpenCV undistortion (with its checks) per sample.
                old = StreamingDetector(det, cam)
                old._ray = lambda x, y, cam=cam: tuple(float(v) for v in cam.pixels_to_rays(np.array([x, y])))
                m = min(len(T), 20_000)
                lat = _latencies(old.push, T[:m], DX[:m], DY[:m], C[:m])
                results["streaming"][f"ivt {tag}, per-sample OpenCV (before)"] = {**_latency_stats_us(lat), "n_fixations": old._n_fix + len(old.flush()), "pushes": m}
        progress.advance(task)

    table = Table(title=f"Batch detection, {n_batch:,} samples of synthetic {RATE_HZ:.0f} Hz gaze ({hours:g} h), best of {repeats}")
    for col in ("run", "seconds", "M samples/s", "x baseline", "x tuned", "target", "fixations"):
        table.add_column(col, justify="right" if col != "run" else "left")
    table.add_row("numpy baseline (pixels -> rays -> velocity)", f"{base_s:.3f}", f"{n_batch / base_s / 1e6:.2f}", "1.00", f"{base_s / tuned_s:.2f}", "", "")
    table.add_row("tuned numpy baseline (same, in place, chord angle)", f"{tuned_s:.3f}", f"{n_batch / tuned_s / 1e6:.2f}", f"{tuned_s / base_s:.2f}", "1.00", "", "")
    names = {"ivt": "I-VT (fit + predict + fixations + events)", "ibmm": "I-BMM (fit + predict + fixations + events)", "idt": "I-DT (fit + predict + fixations + events)"}
    for m in methods:
        r = results["batch"][m]
        ratio = r["seconds"] / base_s
        r["ratio"] = ratio
        target = TARGET_RATIO.get(m)
        tcell = "" if target is None else (f"[green]<= {target:g}x met[/green]" if ratio <= target else f"[red]<= {target:g}x missed[/red]")
        r["ratio_tuned"] = r["seconds"] / tuned_s
        table.add_row(names[m], f"{r['seconds']:.3f}", f"{n_batch / r['seconds'] / 1e6:.2f}", f"{ratio:.2f}", f"{r['ratio_tuned']:.2f}", tcell, f"{r['n_fixations']:,}")
    console.print(table)

    st = Table(title=f"Streaming: latency per push over {pushes:,} pushes (120 Hz gaze, detector fitted on 5 min)")
    for col in ("run", "p50 us", "p99 us", "p99.9 us", "max us", "mean us", "x undistorted (p50)", "target p99", "fixations"):
        st.add_column(col, justify="right" if col != "run" else "left")
    lp = results["streaming"]["loop"]
    st.add_row("loop + clock baseline (no-op push)", f"{lp['p50_us']:.2f}", f"{lp['p99_us']:.2f}", f"{lp['p999_us']:.1f}", f"{lp['max_us']:.0f}", f"{lp['mean_us']:.2f}", "", "", "")
    # Medians: on a shared machine the means follow the load spikes (see max us).
    ref = results["streaming"]["ivt"]["p50_us"]
    for m in list(methods) + [k for k in results["streaming"] if k.startswith("ivt ")]:
        r = results["streaming"][m]
        ok = r["p99_us"] < TARGET_P99_US
        tcell = f"[green]< {TARGET_P99_US:g} met[/green]" if ok else f"[red]< {TARGET_P99_US:g} missed[/red]"
        ratio = f"{r['p50_us'] / ref:.2f}" if m.startswith("ivt") else ""
        r["ratio_undistorted"] = r["p50_us"] / ref
        name = f"StreamingDetector({m})" if "pushes" not in r else f"StreamingDetector({m}; {r['pushes']:,} pushes)"
        st.add_row(name, f"{r['p50_us']:.2f}", f"{r['p99_us']:.2f}", f"{r['p999_us']:.1f}", f"{r['max_us']:.0f}", f"{r['mean_us']:.2f}", ratio, tcell, f"{r['n_fixations']:,}")
    console.print(st)
    return results
