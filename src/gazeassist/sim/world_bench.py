"""Speed of the simulated world, measured against MuJoCo's own floor in the same run.

:func:`bench_world` times the world's per-call operations and, side by side, the bare
MuJoCo position stage a kinematic step cannot avoid (``mj_kinematics`` + ``mj_comPos`` +
``mj_collision`` on the same model). Ratios to that baseline are what to compare across
machines; absolute times depend on the machine and its load. ``gazeassist bench sim`` can
print these rows next to its whole-trial numbers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import mujoco
import numpy as np

from gazeassist.sim.scenario import load_scenario
from gazeassist.sim.world import EatingWorld


@dataclass(frozen=True)
class BenchRow:
    """One timed operation: microseconds per call, and the ratio to the MuJoCo baseline."""

    operation: str
    us_per_call: float
    baseline_us: float

    @property
    def ratio(self) -> float:
        return self.us_per_call / self.baseline_us


def _time(fn, n: int, repeats: int = 3) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def bench_world(scenario: str = "default", n_calls: int = 2000, seed: int = 0) -> list[BenchRow]:
    """Time ``step``, ``keypoints_image`` and ``project`` against the MuJoCo floor.

    Parameters
    ----------
    scenario: shipped scenario name or TOML path.
    n_calls: calls per timing (best of three).
    seed: world seed.
    """
    world = EatingWorld(load_scenario(scenario), seed=seed)
    m, d = world.model, world.data

    def floor() -> None:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_collision(m, d)

    base = _time(floor, n_calls)
    rng = np.random.default_rng(seed)
    twists = rng.normal(0.0, 0.03, size=(n_calls, 6))
    i = [0]

    def step() -> None:
        world.step(twists[i[0] % n_calls], 0.01)
        i[0] += 1
        if i[0] % 500 == 0:  # stay in the workspace
            world.reset()

    t_kp = [0.0]

    def keypoints() -> None:
        t_kp[0] += 1 / 30  # a new head pose every frame, as in a trial
        world.keypoints_image(t_kp[0])

    pts = np.array(list(world.keypoints_world().values()))
    t_pr = [0.0]

    def project() -> None:
        t_pr[0] += 1 / 120
        world.project(pts, t_pr[0])

    rows = [BenchRow("mujoco floor (kinematics+comPos+collision)", base, base)]
    world.reset()
    rows.append(BenchRow("EatingWorld.step (DLS + collision)", _time(step, n_calls), base))
    rows.append(BenchRow("EatingWorld.keypoints_image (11 points, occlusion)", _time(keypoints, n_calls), base))
    rows.append(BenchRow("EatingWorld.project (11 points, new head pose)", _time(project, n_calls), base))
    return rows


if __name__ == "__main__":  # pragma: no cover - manual run: python -m gazeassist.sim.world_bench
    for r in bench_world():
        print(f"{r.operation:55s} {r.us_per_call:8.1f} us  {r.ratio:6.2f} x floor")
