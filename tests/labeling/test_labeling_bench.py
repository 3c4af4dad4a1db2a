"""The labeling benchmark's pieces on a tiny sweep (the full run is `gazeassist bench labeling`)."""

from __future__ import annotations

import numpy as np

from gazeassist.bench.labeling import accuracy_sweep, check_targets, plot_accuracy, speed_benchmark


def test_tiny_sweep_has_the_seed_shape_and_writes_a_plot(tmp_path):
    rows, gamma_rows = accuracy_sweep(trajectories=3, step_deg=25.0, seed=1, with_detector=False)
    offsets = sorted({r["offset_deg"] for r in rows})
    assert offsets[0] == 0.0 and len(offsets) >= 2
    acc = {(r["offset_deg"], r["method"]): r["accuracy_pct"] for r in rows}
    assert all(acc[(0.0, m)] > 98 for m in ("position", "sequential", "oracle", "viterbi", "offset"))
    last = offsets[-1]
    assert acc[(last, "position")] < 60  # position-only falls ...
    assert acc[(last, "oracle")] > acc[(last, "position")] + 20  # ... the oracle stays high
    assert {r["gamma"] for r in gamma_rows} >= {0.01, 1.0}
    png = plot_accuracy(rows, tmp_path / "acc.png")
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_check_targets_logic():
    def rows(pos, seq, ora, vit):
        return [{"segmentation": "true", "offset_deg": 10.0, "method": m, "accuracy_pct": a} for m, a in zip(("position", "sequential", "oracle", "viterbi"), (pos, seq, ora, vit))]
    t = check_targets(rows(45.0, 70.0, 90.0, 89.0))
    assert t["viterbi_within_2_of_oracle"] and t["viterbi_10_above_sequential_where_position_below_50"]
    t = check_targets(rows(45.0, 85.0, 90.0, 87.0))
    assert not t["viterbi_within_2_of_oracle"] and not t["viterbi_10_above_sequential_where_position_below_50"]
    assert check_targets(rows(80.0, 85.0, 90.0, 89.0))["viterbi_10_above_sequential_where_position_below_50"] is None


def test_speed_section_reports_ratios():
    rows, streaming = speed_benchmark(300, seed=0, repeats=1, n_stream=50)
    stages = {r["stage"]: r for r in rows}
    assert all(r["seconds"] > 0 and np.isfinite(r["fixations_per_s"]) for r in rows)
    assert streaming["n_fixations"] == 50 and streaming["p99_us"] >= streaming["p50_us"] > 0
