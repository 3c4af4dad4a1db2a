"""The simulator's speed measurements (bench/sim.py): whole trial and parts, and single world calls."""

from __future__ import annotations

import numpy as np

from gazeassist.bench.sim import bench_world


def test_bench_world_rows():
    """Every world call is reported against the one in-run MuJoCo floor (was sim/world_bench.py's test)."""
    rows = bench_world(n_calls=20)
    assert [r.operation.split(" ")[0] for r in rows] == [
        "mujoco", "EatingWorld.step", "EatingWorld.keypoints_image", "EatingWorld.project",
    ]
    assert all(np.isfinite(r.us_per_call) and r.us_per_call > 0 for r in rows)
    assert len({r.baseline_us for r in rows}) == 1
    assert all(np.isfinite(r.ratio) for r in rows[1:])
