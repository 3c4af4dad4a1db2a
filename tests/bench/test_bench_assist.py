"""bench assist: the ada-shaped baseline computes what gazeassist computes; the driver returns every row."""

from __future__ import annotations

import numpy as np
import pytest

from gazeassist.bench.assist import AdaStyleControlStep, ControlStep, bench_assist, make_case, make_inputs


@pytest.mark.parametrize(("n", "k"), [(3, 1), (4, 5)])
def test_baseline_and_ours_agree_step_by_step(n, k):
    goals = make_case(n, k, seed=1)
    pos, rot, tw = make_inputs(300, seed=2)
    ours, base = ControlStep(goals), AdaStyleControlStep(goals)
    rng = np.random.default_rng(0)
    for i in range(300):
        fx = None
        if i % 30 == 29:
            p = rng.dirichlet(np.ones(n + 1))
            fx = dict(zip([*goals.keypoints, "fork_tip"], p.tolist()))
        b1, a1 = ours(i * 0.01, pos[i], rot[i], tw[i], fx)
        b2, a2 = base(i * 0.01, pos[i], rot[i], tw[i], fx)
        np.testing.assert_allclose(b1, b2, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(a1, a2, rtol=1e-9, atol=1e-12)
    assert not np.allclose(b1, 1.0 / n)  # the beliefs did move


def test_bench_rows():
    rows = bench_assist(steps=150, baseline_steps=100, cases=((2, 1), (2, 3)))
    names = [r.implementation for r in rows]
    assert names.count("gazeassist") == 2 and names.count("ada-style baseline") == 2
    assert sum(n.startswith("·") for n in names) == 8
    for r in rows:
        assert r.cpu_p99_us >= r.cpu_p50_us > 0
        if r.implementation == "ada-style baseline":
            assert r.max_abs_diff < 1e-9
