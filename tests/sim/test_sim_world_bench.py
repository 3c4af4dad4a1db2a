"""The world benchmark runs and reports every operation against the in-run MuJoCo baseline."""

from __future__ import annotations

import numpy as np

from gazeassist.sim.world_bench import bench_world


def test_bench_world_rows():
    rows = bench_world(n_calls=20)
    assert [r.operation.split(" ")[0] for r in rows] == [
        "mujoco", "EatingWorld.step", "EatingWorld.keypoints_image", "EatingWorld.project",
    ]
    assert all(np.isfinite(r.us_per_call) and r.us_per_call > 0 for r in rows)
    assert len({r.baseline_us for r in rows}) == 1
