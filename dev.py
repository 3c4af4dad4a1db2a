#!/usr/bin/env python3
"""Set up the project's virtual environment and run the main job or the tests.

    python3 dev.py demo [ARGS...]   # gazeassist demo on the embedded simulated default
    python3 dev.py test [ARGS...]   # the test suite (pytest); ARGS go to pytest
    python3 dev.py run ARGS...      # any gazeassist command inside the environment
    python3 dev.py mutate [MODULE...] [--jobs N] [--tests-rev REV] [--tests PATH[,PATH...]]
                          [--sample N --seed S [--match GLOB,...] [--exclude GLOB,...] [--label KEY]]
    python3 dev.py mutate --rerun KEY [--tests PATH[,PATH...]] [--jobs N]
                                    # mutation testing (mutmut) of core modules (default: all of
                                    # CORE_MODULES; or a file, labeling/hmm.py) against their own
                                    # tests (or PATH; as of git REV: before/after); slow, not in CI;
                                    # report in mutation-report/. --sample: a uniformly random
                                    # sample of N of the target's mutants (names filtered by
                                    # --match / --exclude, fnmatch), scored with a 95 % Wilson
                                    # interval and reported as a sample (<KEY>~sample<N>s<S>).
                                    # --rerun: that sample again, after new tests: only its
                                    # survivors run (the others stay killed), as <KEY>+after

Needs only Python 3 (>= 3.10) on the machine. The environment lives in ``.venv``;
it is (re)installed whenever ``pyproject.toml`` changes.
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
STAMP = VENV / ".gazeassist-install-stamp"
#: Extras of the environment: the test tools and the interop libraries the tests check
#: against (pymovements), so no interop test skips under CI.
EXTRAS = "test,interop"


def _venv_python() -> Path:
    return VENV / ("Scripts/python.exe" if os.name == "nt" else "bin/python")


def _ensure_env() -> Path:
    """Create .venv and install the project (editable, with test extras) if stale."""
    if sys.version_info < (3, 10):
        sys.exit(f"gazeassist needs Python >= 3.10, this is {sys.version.split()[0]}")
    if not _venv_python().exists():
        print("creating virtual environment in .venv", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    want = hashlib.sha256((ROOT / "pyproject.toml").read_bytes() + EXTRAS.encode()).hexdigest()
    if not STAMP.exists() or STAMP.read_text().strip() != want:
        py = str(_venv_python())
        print("installing gazeassist and its dependencies into .venv", flush=True)
        subprocess.run([py, "-m", "pip", "install", "-q", "--upgrade", "pip"], check=True)
        subprocess.run([py, "-m", "pip", "install", "-q", "-e", f"{ROOT}[{EXTRAS}]"], check=True)
        STAMP.write_text(want)
    return _venv_python()


#: The core modules mutation testing covers by default (src/gazeassist/<name>/, tests/<name>/).
CORE_MODULES = ("events", "labeling", "intent", "assist", "loop")
MUTATION_WORK = ROOT / "mutation-work"
MUTATION_REPORT = ROOT / "mutation-report"


def _mutmut_config(target: str, tests: str | None = None) -> str:
    """The [tool.mutmut] section for one core module (``labeling``) or one of its files
    (``labeling/hmm.py``): mutate only that, run only the module's tests (or ``tests``: one
    path or several, comma-separated)."""
    module = target.split("/")[0]
    only = f"src/gazeassist/{target}" if target.endswith(".py") else f"src/gazeassist/{module}/*"
    selection = ", ".join(f'"{t.strip()}"' for t in (tests or f"tests/{module}").split(",") if t.strip())
    return f"""
[tool.mutmut]
source_paths = ["src"]
only_mutate = ["{only}"]
pytest_add_cli_args_test_selection = [{selection}]
pytest_add_cli_args = ["-p", "no:cacheprovider", "-q"]
"""


# ---------------------------------------------------------------- mutation scores and samples
#: mutmut statuses that count as killed, and those that count as not killed (a mutant no test
#: of the selection runs, "no tests", is a survivor, not a kill). Others ("not checked",
#: "skipped", "check was interrupted by user") are not counted at all.
KILLED_STATUSES = ("killed", "timeout", "segfault", "caught by type check")
NOT_KILLED_STATUSES = ("survived", "no tests", "suspicious")


def parse_mutmut_results(text: str) -> dict[str, str]:
    """``mutmut results --all true`` output (``    <name>: <status>`` lines) -> {name: status}."""
    out: dict[str, str] = {}
    for line in text.splitlines():
        name, _, status = line.strip().rpartition(": ")
        if name:
            out[name] = status
    return out


def mutation_score(statuses) -> tuple[int, int, dict[str, int]]:
    """(killed, tested, counts per status) of an iterable of mutmut statuses; tested =
    killed + not killed (:data:`KILLED_STATUSES`, :data:`NOT_KILLED_STATUSES`)."""
    counts: dict[str, int] = {}
    for st in statuses:
        counts[st] = counts.get(st, 0) + 1
    killed = sum(counts.get(k, 0) for k in KILLED_STATUSES)
    return killed, killed + sum(counts.get(k, 0) for k in NOT_KILLED_STATUSES), counts


def wilson_interval(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion k / n (default 95 %), as fractions
    in [0, 1]. Unlike the normal approximation it stays inside [0, 1] and is not empty at
    k = 0 or k = n. n = 0: (0, 1), nothing is known."""
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * (p * (1 - p) / n + z2 / (4 * n * n)) ** 0.5
    # at k = 0 (k = n) the bound is exactly 0 (1); clamp the last bit of rounding
    return max(0.0, centre - half) if k else 0.0, min(1.0, centre + half) if k < n else 1.0


def _patterns(text: str | None) -> list[str]:
    return [p.strip() for p in (text or "").split(",") if p.strip()]


def select_mutants(names, match: str | None = None, exclude: str | None = None) -> list[str]:
    """The mutant names (sorted, unique) that match one of the comma-separated fnmatch
    patterns ``match`` (all when ``None``) and none of ``exclude``."""
    import fnmatch

    inc, exc = _patterns(match), _patterns(exclude)
    return sorted({n for n in names
                   if (not inc or any(fnmatch.fnmatchcase(n, p) for p in inc))
                   and not any(fnmatch.fnmatchcase(n, p) for p in exc)})


def sample_mutants(names, n: int, seed: int) -> list[str]:
    """A uniformly random sample (without replacement) of ``n`` of ``names`` (all of them when
    there are no more), the same for the same names and seed whatever their order; sorted."""
    import random

    pool = sorted(set(names))
    if n < 1:
        raise ValueError(f"--sample must be at least 1, got {n}")
    return sorted(random.Random(seed).sample(pool, min(n, len(pool))))


def parse_sample_report(text: str) -> tuple[list[str], list[str]]:
    """(the sampled mutants, the survivors) of a sampled run's report (``<key>.txt``: the
    ``sampled:`` line and one ``## <name>`` heading per survivor)."""
    sample: list[str] = []
    survivors: list[str] = []
    for line in text.splitlines():
        if line.startswith("sampled: "):
            sample = line.split()[1:]
        elif line.startswith("## "):
            survivors.append(line[3:].strip())
    if not sample:
        raise ValueError("not the report of a sampled run (no 'sampled:' line)")
    return sample, survivors


def sample_entry(statuses: dict[str, str], sample: list[str], population: int, seed: int) -> dict:
    """The summary.json entry of a sampled run: score over the sampled mutants only, with the
    95 % Wilson interval (percent), the sample size and the population it was drawn from."""
    killed, tested, counts = mutation_score(statuses.get(n, "not checked") for n in sample)
    lo, hi = wilson_interval(killed, tested)
    return {"sampled": True, "sample_size": len(sample), "population": population, "seed": seed,
            "score_pct": round(100.0 * killed / tested, 1) if tested else None,
            "interval_95_pct": [round(100.0 * lo, 1), round(100.0 * hi, 1)],
            "killed": killed, "not_killed": tested - killed, "counts": counts}


_SHOW_DIFFS = """
import sys
from mutmut.mutation.diff_apply import find_mutant, get_diff_for_mutant
for name in sys.argv[1:]:
    print(f"## {name}")
    print(get_diff_for_mutant(name, path=find_mutant(name).path).strip())
    print()
"""


def _mutate(py: str, args: list[str]) -> int:
    """Run mutmut on each module in its own work folder (mutmut reads its configuration from
    the working directory's pyproject.toml; the project's own stays free of per-module state),
    then write mutation-report/<module>.txt (every survivor) and summary.json (scores)."""
    import json
    import shutil

    opts = {"--jobs": "1", "--tests-rev": None, "--tests": None, "--sample": None, "--seed": "0",
            "--match": None, "--exclude": None, "--label": None, "--rerun": None}
    for flag in opts:
        if flag in args:
            i = args.index(flag)
            opts[flag] = args[i + 1]
            args = args[:i] + args[i + 2:]
    jobs, tests_rev, tests_sel = int(opts["--jobs"]), opts["--tests-rev"], opts["--tests"]
    n_sample, seed = (int(opts["--sample"]) if opts["--sample"] else None), int(opts["--seed"])
    if n_sample is None and (opts["--match"] or opts["--exclude"]):
        print("error: --match/--exclude select the mutants to sample from; give --sample N", file=sys.stderr)
        return 2
    rerun = opts["--rerun"]
    if rerun:  # the sample of an earlier run, its target and (unless given) its tests
        import json

        prev = json.loads((MUTATION_REPORT / "summary.json").read_text()).get(rerun)
        if not prev or not prev.get("sampled") or "target" not in prev:
            print(f"error: {rerun} is not a sampled run in mutation-report/summary.json", file=sys.stderr)
            return 2
        args, n_sample, seed = [prev["target"]], prev["sample_size"], prev["seed"]
        tests_sel = tests_sel or prev["tests"]
    modules = args or [m for m in CORE_MODULES if (ROOT / "src" / "gazeassist" / m).is_dir()]
    unknown = [m for m in modules if not (ROOT / "src" / "gazeassist" / m).exists() or not (ROOT / "tests" / m.split("/")[0]).is_dir()]
    if unknown:
        print(f"error: no src/gazeassist/<m> and tests/<m>/ for: {', '.join(unknown)}", file=sys.stderr)
        return 2
    if subprocess.call([py, "-c", "import mutmut"], stderr=subprocess.DEVNULL) != 0:
        subprocess.run([py, "-m", "pip", "install", "-q", "-e", f"{ROOT}[{EXTRAS},mutation]"], check=True)
    env = dict(os.environ)
    env.setdefault("GAZEASSIST_DATA", str((ROOT / ".." / "shared" / "data").resolve()))
    MUTATION_REPORT.mkdir(exist_ok=True)
    summary_path = MUTATION_REPORT / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    rc = 0
    for module in modules:
        key = (opts["--label"] or module.replace("/", ".").removesuffix(".py")) + (f"@{tests_rev}" if tests_rev else "")
        if rerun:
            key = f"{rerun}+after"
        elif n_sample is not None:
            key += f"~sample{n_sample}s{seed}"
        work = MUTATION_WORK / key
        if rerun and (MUTATION_WORK / rerun / "mutants").is_dir() and not tests_rev:
            # the earlier run's folder: mutmut keeps its mutants and test statistics and collects
            # statistics only for new or changed tests (minutes less per rerun)
            work = MUTATION_WORK / rerun
            (work / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text() + _mutmut_config(module, tests_sel))
        else:
            if work.exists():
                shutil.rmtree(work)
            work.mkdir(parents=True)
            (work / "pyproject.toml").write_text((ROOT / "pyproject.toml").read_text() + _mutmut_config(module, tests_sel))
        if not (work / "src").exists():
            (work / "src").symlink_to(ROOT / "src")
        if not ((work / "tests").exists() or (work / "tests").is_symlink()):  # a reused folder has them
            if tests_rev:  # the tests as they were at that commit (a before/after comparison on today's source)
                archive = subprocess.run(["git", "archive", tests_rev, "tests"], cwd=ROOT, capture_output=True, check=True).stdout
                subprocess.run(["tar", "-x", "-C", str(work)], input=archive, check=True)
            else:
                (work / "tests").symlink_to(ROOT / "tests")
        print(f"mutmut: src/gazeassist/{module} against {tests_sel or 'tests/' + module.split('/')[0]}"
              f"{' at ' + tests_rev if tests_rev else ''} ({jobs} job(s)); work folder {work}", flush=True)
        run_cmd = [py, "-m", "mutmut", "run", "--max-children", str(jobs)]
        if n_sample is None:
            code = subprocess.call(run_cmd, cwd=work, env=env)
        else:
            # mutmut names its mutants only once it has generated them: a run for a name that
            # matches none generates them and collects the test statistics (both cached for the
            # real run), then stops; ``results`` lists every name.
            subprocess.run(run_cmd + ["gazeassist-no-such-mutant"], cwd=work, env=env, capture_output=True)
            listed = subprocess.run([py, "-m", "mutmut", "results", "--all", "true"], cwd=work, env=env,
                                    capture_output=True, text=True).stdout
            pool = select_mutants(parse_mutmut_results(listed), opts["--match"], opts["--exclude"])
            if rerun:
                sample, to_run = parse_sample_report((MUTATION_REPORT / f"{rerun}.txt").read_text())
                pool = [None] * prev["population"]
                print(f"rerun of {rerun}: its {len(to_run)} survivors of {len(sample)} sampled", flush=True)
            else:
                if not pool:
                    print(f"error: no mutant of {module} matches --match {opts['--match']} --exclude {opts['--exclude']}", file=sys.stderr)
                    return 2
                sample = to_run = sample_mutants(pool, n_sample, seed)
                print(f"sample: {len(sample)} of {len(pool)} mutants (seed {seed})", flush=True)
            code = subprocess.call(run_cmd + to_run, cwd=work, env=env) if to_run else 0
        res = subprocess.run([py, "-m", "mutmut", "results", "--all", "true"], cwd=work, env=env, capture_output=True, text=True)
        statuses = parse_mutmut_results(res.stdout)
        if rerun:  # the mutants killed in the earlier run stay killed (tests were only added)
            statuses = {**{n: "killed" for n in sample}, **{n: statuses.get(n, "not checked") for n in to_run}}
        summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}  # another run may have written
        if n_sample is None:
            killed, tested, counts = mutation_score(statuses.values())
            survivors = [n for n, st in statuses.items() if st in NOT_KILLED_STATUSES]
            score = round(100.0 * killed / tested, 1) if tested else None
            summary[key] = {"score_pct": score, "killed": killed, "not_killed": tested - killed, "counts": counts, "mutmut_exit": code}
            lines = [f"{key}: {score} % killed ({killed} of {tested}); statuses {counts}", ""]
        else:
            entry = summary[key] = {**sample_entry(statuses, sample, len(pool), seed), "target": module,
                                    "match": prev.get("match") if rerun else opts["--match"],
                                    "exclude": prev.get("exclude") if rerun else opts["--exclude"],
                                    "tests": tests_sel or f"tests/{module.split('/')[0]}", "mutmut_exit": code}
            if rerun:
                entry["rerun_of"] = rerun
            survivors = [n for n in sample if statuses.get(n) in NOT_KILLED_STATUSES]
            lo, hi = entry["interval_95_pct"]
            lines = [f"{key}: SAMPLE of {len(sample)} of {len(pool)} mutants (seed {seed}): {entry['score_pct']} % killed "
                     f"({entry['killed']} of {entry['killed'] + entry['not_killed']}), 95 % Wilson interval {lo}-{hi} %; "
                     f"statuses {entry['counts']}", "", "sampled: " + " ".join(sample), ""]
        # every survivor's diff from one process (``mutmut show`` per mutant restarts Python each time)
        diffs = subprocess.run([py, "-c", _SHOW_DIFFS, *survivors], cwd=work, env=env, capture_output=True, text=True).stdout
        lines.append(diffs)
        (MUTATION_REPORT / f"{key}.txt").write_text("\n".join(lines) + "\n")
        summary_path.write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
        print(lines[0], flush=True)
        rc = rc or code
    return rc


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in {"demo", "test", "run", "mutate"}:
        print(__doc__)
        return 2
    py = str(_ensure_env())
    cmd, rest = argv[0], argv[1:]
    if cmd == "test":
        return subprocess.call([py, "-m", "pytest", *rest], cwd=ROOT)
    if cmd == "mutate":
        return _mutate(py, rest)
    if cmd == "demo":
        return subprocess.call([py, "-m", "gazeassist", "demo", *rest], cwd=ROOT)
    return subprocess.call([py, "-m", "gazeassist", *rest], cwd=ROOT)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
