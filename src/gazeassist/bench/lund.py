"""Event detectors against the human-labelled Lund 2013 data, scored like Andersson et al. (2017).

Each detector runs on every recording (the screen as a pinhole camera, times
``index / sampFreq``, ``x = y = 0`` lost); its per-sample events are compared with both
human coders by Cohen's kappa per event type (:mod:`gazeassist.events.agreement`),
pooled per stimulus type. The human row (coder MN against coder RA) is computed from the
same files, so it checks the reader and the kappa against the paper's own numbers.

The paper's rows (Andersson et al. 2017, Table of sample-level kappa) are kept in
:data:`PAPER_ROWS` and printed beside ours.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np
import pandas as pd

from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.events.agreement import EVENT_TYPES, kappa_per_event
from gazeassist.io.lund import LundRecording

#: Stimulus types scored, in report order.
BENCH_STIMULI = ("img", "dots")
#: Event types in the report, in column order.
REPORT_TYPES = ("fixation", "saccade", "fixation_or_pursuit", "pso")

#: Andersson et al. (2017) sample-level kappa, (images, dots); None where not reported.
PAPER_ROWS: dict[str, dict[str, tuple[float, float] | None]] = {
    "IVT (45°/s)": {"fixation": (0.67, 0.03), "saccade": (0.75, 0.63)},
    "IHMM": {"fixation": (0.67, 0.03), "saccade": (0.69, 0.60)},
    "LNS (best saccades)": {"fixation": None, "saccade": (0.81, 0.75)},
    "REMoDNaV (vs RA)": {"fixation": (0.55, 0.37), "saccade": (0.78, 0.72)},
    "human MN vs RA": {"fixation": (0.84, 0.65), "saccade": (0.91, 0.81)},
}

#: Parameters that make our detectors match the paper's settings (I-VT at 45 deg/s).
PAPER_SETTINGS: dict[str, dict[str, Any]] = {"ivt": {"velocity_threshold_deg_s": 45.0}}

#: Row names of our detectors in the report.
METHOD_ROWS = {"ivt": "ours I-VT", "idt": "ours I-DT", "ibmm": "ours I-BMM"}
HUMAN_ROW = "ours: MN vs RA"


@dataclass(frozen=True)
class LundScore:
    """Kappa of one labeller (a detector or a coder) on one stimulus type.

    Attributes
    ----------
    row: report row name.
    method: detector name (``ivt`` ...) or ``human``.
    stimulus: ``img``, ``dots`` or ``video``.
    kappa: event type -> Cohen's kappa.
    n_files: recordings pooled.
    n_samples: samples per coder pooled.
    seconds: wall time spent in detection (0 for the human row), s.
    params: detector parameters used.
    """

    row: str
    method: str
    stimulus: str
    kappa: dict[str, float]
    n_files: int
    n_samples: int
    seconds: float = 0.0
    params: dict[str, Any] = field(default_factory=dict)


def _by_stimulus(recordings: Sequence[LundRecording]) -> dict[str, list[int]]:
    groups: dict[str, list[int]] = {}
    for i, r in enumerate(recordings):
        groups.setdefault(r.stimulus, []).append(i)
    return groups


def score_labels(
    recordings: Sequence[LundRecording],
    labels: Sequence[np.ndarray],
    *,
    row: str,
    method: str,
    reference_coders: Sequence[str] = ("MN", "RA"),
    seconds_per_recording: Sequence[float] | None = None,
    params: Mapping[str, Any] | None = None,
) -> list[LundScore]:
    """Kappa per event type and stimulus type of per-recording labels against the coders.

    Parameters
    ----------
    recordings: the data.
    labels: per recording, (n,) event labels, one per gaze sample.
    row, method: names for the report.
    reference_coders: coders stacked as the reference (the paper: MN on RA).
    seconds_per_recording: detection time per recording, s (summed per stimulus).
    params: detector parameters, recorded in the result.
    """
    if len(labels) != len(recordings):
        raise GazeassistError(f"{len(labels)} labellings for {len(recordings)} recordings")
    out = []
    for stimulus, idx in _by_stimulus(recordings).items():
        algo = [np.asarray(labels[i]) for i in idx]
        for i in idx:
            if len(labels[i]) != len(recordings[i]):
                raise GazeassistError(
                    f"{row}: {len(labels[i])} labels for {len(recordings[i])} samples", file=recordings[i].files.get("MN")
                )
        coders = [[recordings[i].labels[c] for i in idx] for c in reference_coders]
        kappa = kappa_per_event(algo, coders, EVENT_TYPES)
        secs = 0.0 if seconds_per_recording is None else float(sum(seconds_per_recording[i] for i in idx))
        out.append(
            LundScore(row, method, stimulus, kappa, len(idx), int(sum(len(recordings[i]) for i in idx)), secs, dict(params or {}))
        )
    return out


def human_scores(recordings: Sequence[LundRecording], coder: str = "MN", reference: str = "RA") -> list[LundScore]:
    """The paper's human row: one coder's labels scored against the other coder's."""
    return score_labels(
        recordings, [r.labels[coder] for r in recordings], row=HUMAN_ROW, method="human", reference_coders=(reference,)
    )


def available_methods() -> tuple[str, ...]:
    """Detector names of :data:`gazeassist.events.METHODS` (empty if the detectors are absent)."""
    try:
        from gazeassist.events import METHODS
    except ImportError:
        return ()
    return tuple(METHODS)


def detect_events(recording: LundRecording, method: str, params: Mapping[str, Any]) -> np.ndarray:
    """Per-sample event names of one detector on one recording (one per gaze sample)."""
    from gazeassist.events import detect_fixations  # the detectors are another layer's work

    result = detect_fixations(recording.gaze, recording.camera, method=method, **dict(params))
    events = np.asarray(result.events.event).astype(str)
    if len(events) != len(recording):
        raise GazeassistError(f"detector '{method}' returned {len(events)} events for {len(recording)} samples")
    return events


@dataclass(frozen=True)
class LundBenchResult:
    """What :func:`run_lund_benchmark` found.

    Attributes
    ----------
    scores: human row first, then one per method and stimulus type.
    labels: method -> per recording, (n,) detector event names.
    data_warnings: method -> number of DataWarnings the detector raised (collected
        instead of printed once per file).
    """

    scores: list[LundScore]
    labels: dict[str, list[np.ndarray]]
    data_warnings: dict[str, int]


def confusion_frame(recordings: Sequence[LundRecording], labels: Sequence[np.ndarray], *, coder: str = "MN", stimulus: str | None = None) -> pd.DataFrame:
    """Sample counts: the coder's label (rows) against the detector's (columns), pooled.

    Shows where a detector's disagreements come from (PSO called saccade, blink
    artefacts called saccade, pursuit called saccade ...).
    """
    idx = [i for i, r in enumerate(recordings) if stimulus is None or r.stimulus == stimulus]
    if not idx:
        return pd.DataFrame()
    human = np.concatenate([recordings[i].labels[coder] for i in idx])
    algo = np.concatenate([np.asarray(labels[i]).astype(str) for i in idx])
    return pd.crosstab(pd.Series(human, name=coder), pd.Series(algo, name="detector"))


def run_lund_benchmark(
    recordings: Sequence[LundRecording],
    methods: Sequence[str],
    params: Mapping[str, Mapping[str, Any]] | None = None,
    *,
    on_file: Callable[[str, str], None] | None = None,
) -> LundBenchResult:
    """Run detectors on every recording and score them; also the human row.

    Parameters
    ----------
    recordings: from :func:`gazeassist.io.lund.read_lund`.
    methods: detector names (``ivt``, ``idt``, ``ibmm``).
    params: method -> keyword parameters for :func:`gazeassist.events.detect_fixations`;
        methods absent here get :data:`PAPER_SETTINGS` (I-VT at 45 deg/s) or defaults.
    on_file: called ``(method, recording)`` after each file (progress bars).

    Returns
    -------
    LundBenchResult
    """
    params = dict(params or {})
    scores = human_scores(recordings)
    warned: dict[str, int] = {}
    all_labels: dict[str, list[np.ndarray]] = {}
    for method in methods:
        p = dict(params.get(method, PAPER_SETTINGS.get(method, {})))
        labels, seconds = [], []
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", DataWarning)
            for r in recordings:
                t0 = time.perf_counter()
                labels.append(detect_events(r, method, p))
                seconds.append(time.perf_counter() - t0)
                if on_file is not None:
                    on_file(method, r.recording)
        warned[method] = sum(1 for w in caught if issubclass(w.category, DataWarning))
        for w in caught:  # anything else is not ours to swallow
            if not issubclass(w.category, DataWarning):
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
        scores += score_labels(
            recordings, labels, row=METHOD_ROWS.get(method, f"ours {method}"), method=method, seconds_per_recording=seconds, params=p
        )
        all_labels[method] = labels
    return LundBenchResult(scores, all_labels, warned)


def results_frame(scores: Sequence[LundScore], *, include_paper: bool = True) -> pd.DataFrame:
    """The report as a table: one row per labeller, columns ``<type>_<stimulus>`` (kappa).

    Paper rows (``source == "paper"``) carry NaN where the paper reports nothing.
    """
    rows: dict[str, dict[str, Any]] = {}
    for s in scores:
        d = rows.setdefault(s.row, {"row": s.row, "source": "ours", "method": s.method})
        for t in REPORT_TYPES:
            d[f"{t}_{s.stimulus}"] = s.kappa.get(t, np.nan)
        d[f"n_files_{s.stimulus}"] = s.n_files
        d[f"n_samples_{s.stimulus}"] = s.n_samples
        d[f"seconds_{s.stimulus}"] = s.seconds
        if s.params:
            d["params"] = " ".join(f"{k}={v}" for k, v in s.params.items())
    if include_paper:
        for name, vals in PAPER_ROWS.items():
            d = {"row": f"paper: {name}", "source": "paper", "method": name}
            for t in ("fixation", "saccade"):
                pair = vals.get(t)
                for j, st in enumerate(BENCH_STIMULI):
                    d[f"{t}_{st}"] = np.nan if pair is None else pair[j]
            rows[d["row"]] = d
    columns = ["row", "source", "method"] + [f"{t}_{st}" for t in REPORT_TYPES for st in BENCH_STIMULI]
    df = pd.DataFrame(list(rows.values()))
    rest = [c for c in df.columns if c not in columns]
    for c in columns:
        if c not in df.columns:
            df[c] = np.nan
    return df[columns + rest]


def must_target_failures(scores: Sequence[LundScore], method: str = "ibmm") -> list[str]:
    """Issue 2's Must targets, as a list of failures (empty when met).

    I-BMM saccade kappa above the paper's IVT on both stimulus types (.75 images, .63
    dots) and fixation kappa >= .67 on images.
    """
    got = {(s.method, s.stimulus): s.kappa for s in scores}
    fails = []
    ivt_sacc = PAPER_ROWS["IVT (45°/s)"]["saccade"]
    for j, st in enumerate(BENCH_STIMULI):
        k = got.get((method, st))
        if k is None:
            fails.append(f"{method} was not scored on {st}")
            continue
        if not k["saccade"] > ivt_sacc[j]:
            fails.append(f"{method} saccade kappa on {st} is {k['saccade']:.3f}, not above IVT's {ivt_sacc[j]:.2f}")
    k = got.get((method, "img"))
    if k is not None and not k["fixation"] >= 0.67:
        fails.append(f"{method} fixation kappa on img is {k['fixation']:.3f}, below 0.67")
    return fails
