"""The labeling benchmark's pieces on a tiny sweep (the full run is `gazeassist bench labeling`)."""

from __future__ import annotations

import numpy as np

from gazeassist.bench.labeling import accuracy_sweep, check_targets, plot_accuracy, speed_benchmark


def test_tiny_sweep_has_the_seed_shape_and_writes_a_plot(tmp_path):
    rows, gamma_rows = accuracy_sweep(trajectories=3, step_deg=25.0, seed=1, with_detector=False)
    offsets = sorted({r["offset_deg"] for r in rows})
    assert offsets[0] == 0.0 and len(offsets) >= 2
    acc = {(r["offset_deg"], r["method"]): r["accuracy_pct"] for r in rows}
    assert all(acc[(0.0, m)] > 98 for m in ("position", "sequential", "oracle", "viterbi", "offset", "hmm"))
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


def test_task_protocol_reports_design_and_held_out_sets():
    from gazeassist.bench.labeling import check_task_targets, task_protocol

    rows, paired = task_protocol(scenarios=("default",), n_users=2, n_trials=1, design_seed=0, report_seed=1)
    sets = {(r["set"], r["method"]) for r in rows}
    for m in ("position", "viterbi", "viterbi_best_gamma", "offset", "hmm"):
        assert ("design", m) in sets and ("report", m) in sets
    assert ("report", "viterbi_design_gamma") in sets and ("design", "viterbi_design_gamma") not in sets
    by = {(r["set"], r["method"]): r for r in rows}
    # Fresh users: the two sets are different trials.
    assert by[("design", "hmm")]["n_fixations"] != by[("report", "hmm")]["n_fixations"] or by[("design", "hmm")]["accuracy_pct"] != by[("report", "hmm")]["accuracy_pct"]
    # The hindsight gamma is the best of the grid, so no fixed gamma beats it.
    assert by[("report", "viterbi_best_gamma")]["accuracy_pct"] >= by[("report", "viterbi")]["accuracy_pct"]
    for r in rows:
        assert r["ci_low_pct"] <= r["accuracy_pct"] <= r["ci_high_pct"] and r["n_users"] == 2
    # The control (keypoints of another trial) labels far worse than the real thing.
    assert by[("report", "control_hmm")]["accuracy_pct"] < by[("report", "hmm")]["accuracy_pct"] - 20
    assert {p["set"] for p in paired} == {"design", "report"}
    t = check_task_targets(rows)["default"]
    assert set(t) >= {"within_half_point_of_best", "at_least_93", "tool_share_within_2_points"}
