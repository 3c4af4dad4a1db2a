"""Glance plots (matplotlib, Agg, PNG): a Fig. 3.4-style timeline and per-mode bars (seed Sec. 3.2.4)."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from gazeassist.analysis.glances import GROUPS, THESIS_TOOL_SHARE, GlanceAnalysis  # noqa: E402

_COLOURS = {"tool": "#1f77b4", "goal": "#2ca02c", "other_morsel": "#bcbd22", "robot_body": "#d62728", "obstacle": "#9467bd",
            "none": "#c7c7c7", "other": "#8c564b"}
_MODE_COLOURS = {0: "#fde0c5", 1: "#d4e8fb", 2: "#e3d7f0"}


def plot_glance_timeline(res: GlanceAnalysis, path: str | Path, *, title: str = "") -> Path:
    """Glances per object group over time; control segments shaded by mode; planning (P) and monitoring (M) marked."""
    fig, ax = plt.subplots(figsize=(10, 3.2))
    rows = {g: i for i, g in enumerate(GROUPS)}
    for _, s in res.segments.iterrows():
        ax.axvspan(s["start_s"], s["end_s"], color=_MODE_COLOURS.get(int(s["mode"]), "#eeeeee"), lw=0)
    for _, g in res.glances.iterrows():
        y = rows[g["group"]]
        ax.barh(y, g["end_s"] - g["start_s"], left=g["start_s"], height=0.6, color=_COLOURS[g["group"]])
        if g["kind"]:
            ax.text(0.5 * (g["start_s"] + g["end_s"]), y + 0.45, "P" if g["kind"] == "planning" else "M", ha="center", va="bottom", fontsize=8)
    ax.set_yticks(range(len(GROUPS)), GROUPS)
    ax.set_ylim(-0.6, len(GROUPS) - 0.2)
    ax.invert_yaxis()
    ax.set_xlabel("time (s)  —  shading: joystick input (mode 0 orange, 1 blue, 2 purple)")
    ax.set_title(title or "glances (P planning, M monitoring)")
    return _save(fig, path)


def plot_mode_bars(modes: pd.DataFrame, shares: Sequence[float], path: str | Path) -> Path:
    """Per mode: monitoring glances per minute of input and share of segments with >= 2; beside it the tool share per trial vs the thesis."""
    fig, axes = plt.subplots(1, 3, figsize=(11, 3.2))
    m = modes.sort_values("mode")
    axes[0].bar(m["mode"].astype(str), m["monitoring_per_min"].fillna(0), color="#2ca02c")
    axes[0].set_title("monitoring glances / min of input")
    axes[0].set_xlabel("joystick mode")
    axes[1].bar(m["mode"].astype(str), m["share_segments_repeated_monitoring"].fillna(0), color="#1f77b4")
    axes[1].set_title("segments with >= 2 monitoring glances")
    axes[1].set_xlabel("joystick mode")
    axes[1].set_ylim(0, 1)
    s = np.asarray(shares, dtype=float)
    axes[2].hist(s[np.isfinite(s)], bins=np.linspace(0, 1, 21), color="#7f7f7f")
    axes[2].axvspan(THESIS_TOOL_SHARE[0] - THESIS_TOOL_SHARE[1], THESIS_TOOL_SHARE[0] + THESIS_TOOL_SHARE[1], color="#ff7f0e", alpha=0.4, label="thesis 68.1 ± 2.1 %")
    axes[2].set_title("share of fixations on tool, per trial")
    axes[2].legend(fontsize=8)
    return _save(fig, path)


def _save(fig, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_failure_scores(trials: Sequence, thresholds: dict, path: str | Path, *, max_trials: int = 4) -> Path:
    """Failure-cue scores over time for a few trials, stuck episodes shaded, thresholds dashed.

    ``trials``: :class:`gazeassist.bench.failure.TrialScores`; ``thresholds``: ``{cue: threshold}``.
    """
    trials = list(trials)[:max_trials]
    fig, axes = plt.subplots(len(trials), 1, figsize=(10, 2.2 * max(len(trials), 1)), squeeze=False)
    colours = {"gaze": "#1f77b4", "gaze_shuffled": "#aec7e8", "robot_state": "#d62728"}
    for ax, tr in zip(axes[:, 0], trials):
        for a, b in tr.episodes:
            ax.axvspan(a, b, color="#ffbb78", alpha=0.6, lw=0)
        for cue, s in tr.scores.items():
            ax.plot(tr.timestamp_s, s, color=colours.get(cue, "k"), lw=1.2, label=cue)
            if cue in thresholds:
                ax.axhline(thresholds[cue], color=colours.get(cue, "k"), ls="--", lw=0.8)
        ax.set_ylabel(tr.name, fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper left")
    axes[-1, 0].set_xlabel("time (s)  —  shaded: stuck episodes (the world's flag)")
    return _save(fig, path)
