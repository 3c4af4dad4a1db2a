"""The pure helpers of ``dev.py mutate``: mutmut's result lines, the score, the Wilson
interval, the choice and sampling of mutants (the mutmut runs themselves are not tested here:
they take minutes)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest

_spec = importlib.util.spec_from_file_location("gazeassist_dev", Path(__file__).resolve().parents[1] / "dev.py")
dev = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(dev)


def test_results_lines_are_read_as_name_and_status():
    text = ("    gazeassist.loop.assist_loop.xǁAssistLoopǁstep__mutmut_3: survived\n"
            "    gazeassist.loop.assist_loop.x_user_twist__mutmut_1: no tests\n"
            "\n"
            "    gazeassist.events.ivt.x_f__mutmut_12: killed\n")
    assert dev.parse_mutmut_results(text) == {
        "gazeassist.loop.assist_loop.xǁAssistLoopǁstep__mutmut_3": "survived",
        "gazeassist.loop.assist_loop.x_user_twist__mutmut_1": "no tests",
        "gazeassist.events.ivt.x_f__mutmut_12": "killed",
    }


def test_score_counts_no_tests_as_survivors_and_ignores_unchecked():
    statuses = ["killed"] * 5 + ["timeout", "segfault", "caught by type check"] + ["survived", "no tests", "suspicious"] \
        + ["not checked", "skipped"]
    killed, tested, counts = dev.mutation_score(statuses)
    assert (killed, tested) == (8, 11)
    assert counts == {"killed": 5, "timeout": 1, "segfault": 1, "caught by type check": 1, "survived": 1,
                      "no tests": 1, "suspicious": 1, "not checked": 1, "skipped": 1}
    assert dev.mutation_score([]) == (0, 0, {})


def _wilson_reference(k, n, z=1.959963984540054):
    """Wilson (1927): the p whose normal test at level z just accepts k of n, the roots of
    (p̂ − p)² = z² p (1 − p) / n, solved here as a quadratic in p."""
    ph = k / n
    a, b, c = 1 + z * z / n, -(2 * ph + z * z / n), ph * ph
    d = math.sqrt(b * b - 4 * a * c)
    return (-b - d) / (2 * a), (-b + d) / (2 * a)


@pytest.mark.parametrize("k,n", [(1, 5), (4, 5), (50, 60), (72, 80), (30, 100), (99, 100), (7, 9)])
def test_wilson_interval_is_the_root_pair_of_the_score_test(k, n):
    lo, hi = dev.wilson_interval(k, n)
    rlo, rhi = _wilson_reference(k, n)
    assert lo == pytest.approx(rlo, abs=1e-12) and hi == pytest.approx(rhi, abs=1e-12)
    assert lo < k / n < hi


def test_wilson_interval_known_values_and_edges():
    # 4 of 5: 37.55 % - 96.38 % (the usual tables); 80 of 100: 71.1 % - 86.7 %
    assert dev.wilson_interval(4, 5) == pytest.approx((0.3755, 0.9638), abs=1e-4)
    assert dev.wilson_interval(80, 100) == pytest.approx((0.7112, 0.8666), abs=1e-4)
    # all killed / none killed: the bound at the observed side is exact, the other is not 0 or 1
    lo, hi = dev.wilson_interval(60, 60)
    assert hi == 1.0 and lo == pytest.approx(60 / (60 + 1.959963984540054 ** 2))
    lo, hi = dev.wilson_interval(0, 60)
    assert lo == 0.0 and hi == pytest.approx(1.959963984540054 ** 2 / (60 + 1.959963984540054 ** 2))
    assert dev.wilson_interval(0, 0) == (0.0, 1.0)
    # a wider interval for a higher level, a narrower one for a larger sample
    assert dev.wilson_interval(8, 10, z=2.5758)[0] < dev.wilson_interval(8, 10)[0]
    assert dev.wilson_interval(80, 100)[1] - dev.wilson_interval(80, 100)[0] \
        < dev.wilson_interval(8, 10)[1] - dev.wilson_interval(8, 10)[0]
    with pytest.raises(ValueError, match="k=6, n=5"):
        dev.wilson_interval(6, 5)
    with pytest.raises(ValueError):
        dev.wilson_interval(-1, 5)


NAMES = ["gazeassist.loop.assist_loop.xǁAssistLoopǁstep__mutmut_1",
         "gazeassist.loop.assist_loop.xǁAssistLoopǁstep__mutmut_2",
         "gazeassist.loop.assist_loop.xǁLoopConfigǁ__post_init____mutmut_1",
         "gazeassist.loop.assist_loop.x_user_twist__mutmut_1",
         "gazeassist.events.ibmm.x_mixture_threshold__mutmut_1",
         "gazeassist.events.ivt.x_ivt__mutmut_1"]


def test_select_by_include_and_exclude_patterns():
    assert dev.select_mutants(NAMES, "*xǁAssistLoopǁ*") == NAMES[:2]
    assert dev.select_mutants(NAMES, "*xǁAssistLoopǁ*, *x_user_twist*") == sorted(NAMES[:2] + [NAMES[3]])
    assert dev.select_mutants(NAMES, None, "gazeassist.loop.*") == sorted(NAMES[4:])
    assert dev.select_mutants(NAMES, "gazeassist.events.*", "gazeassist.events.ibmm.*") == [NAMES[5]]
    assert dev.select_mutants(NAMES + NAMES[:1]) == sorted(NAMES)  # unique
    assert dev.select_mutants(NAMES, "*XǁASSISTLOOPǁ*") == []  # case matters (fnmatchcase)


def test_sample_is_uniform_reproducible_and_order_free():
    pool = [f"m.x_f__mutmut_{i}" for i in range(50)]
    a = dev.sample_mutants(pool, 10, seed=3)
    assert len(a) == len(set(a)) == 10 and set(a) <= set(pool) and a == sorted(a)
    assert dev.sample_mutants(list(reversed(pool)), 10, seed=3) == a
    assert dev.sample_mutants(pool, 10, seed=4) != a
    assert dev.sample_mutants(pool, 80, seed=3) == sorted(pool)  # more than there are: all
    with pytest.raises(ValueError, match="at least 1"):
        dev.sample_mutants(pool, 0, seed=3)
    # uniform: over 4000 draws of 10 of 50 every name is drawn 800 times on average; a sampler
    # biased to the sorted order (e.g. the first n, or names by their position) is far off
    hits = dict.fromkeys(pool, 0)
    for s in range(4000):
        for n in dev.sample_mutants(pool, 10, seed=s):
            hits[n] += 1
    # binomial(4000, 0.2): sd 25.3; 5 sd over 50 names fails by chance with p < 1e-5
    assert max(abs(h - 800) for h in hits.values()) < 5 * 25.3


def test_sample_entry_scores_only_the_sample():
    statuses = {"a": "killed", "b": "survived", "c": "no tests", "d": "killed", "e": "survived", "f": "killed"}
    e = dev.sample_entry(statuses, ["a", "b", "c", "d"], population=6, seed=7)
    lo, hi = dev.wilson_interval(2, 4)
    assert e == {"sampled": True, "sample_size": 4, "population": 6, "seed": 7, "score_pct": 50.0,
                 "interval_95_pct": [round(100 * lo, 1), round(100 * hi, 1)], "killed": 2, "not_killed": 2,
                 "counts": {"killed": 2, "survived": 1, "no tests": 1}}
    # a sampled mutant that did not run (missing from the results) counts in neither
    e = dev.sample_entry({"a": "killed"}, ["a", "z"], population=2, seed=0)
    assert (e["killed"], e["not_killed"], e["score_pct"]) == (1, 0, 100.0)


def test_config_selects_the_target_and_every_test_path():
    cfg = dev._mutmut_config("loop/assist_loop.py", "tests/loop/a.py, tests/loop/b.py")
    assert 'only_mutate = ["src/gazeassist/loop/assist_loop.py"]' in cfg
    assert 'pytest_add_cli_args_test_selection = ["tests/loop/a.py", "tests/loop/b.py"]' in cfg
    cfg = dev._mutmut_config("events")
    assert 'only_mutate = ["src/gazeassist/events/*"]' in cfg
    assert 'pytest_add_cli_args_test_selection = ["tests/events"]' in cfg


def test_a_sampled_report_gives_back_its_sample_and_survivors():
    text = ("x~sample3s1: SAMPLE of 3 of 10 mutants (seed 1): 66.7 % killed (2 of 3) ...\n\n"
            "sampled: m.x_a__mutmut_1 m.x_b__mutmut_2 m.xǁCǁf__mutmut_3\n\n"
            "## m.xǁCǁf__mutmut_3\n--- src/m.py\n+++ src/m.py\n@@ -1 +1 @@\n-a\n+b\n\n")
    assert dev.parse_sample_report(text) == (["m.x_a__mutmut_1", "m.x_b__mutmut_2", "m.xǁCǁf__mutmut_3"],
                                             ["m.xǁCǁf__mutmut_3"])
    with pytest.raises(ValueError, match="not the report of a sampled run"):
        dev.parse_sample_report("x: 90.0 % killed\n\n## m.x_a__mutmut_1\n")
