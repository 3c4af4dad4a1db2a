"""Obstacle-study plots: concern and beta over time beside the gaze timeline; study outcomes.

- :func:`plot_concern_timeline` — one trial: when the user looked at the obstacle (the
  simulator's truth and, when given, the closed loop's labeled fixations), the concern
  score r(t), beta(t), and the arm's clearance with the robot's margin Δ(beta) and the
  precarious obstacle's hidden knock-over margin;
- :func:`plot_concern_pair` — the same for several trials side by side (fixed vs gaze-based);
- :func:`plot_study` — knock-over rate, minimum clearance and completion time per
  condition and obstacle kind;
- :func:`plot_cost_harm` — the obstacle sweep: cost (safe-obstacle completion time)
  against harm (precarious knock-over rate) of every condition and setting, each
  condition's Pareto front and the setting chosen on the design seeds.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from gazeassist.report.plots import save_figure  # noqa: E402


def _margin(log: pd.DataFrame) -> np.ndarray | None:
    if "margin_m" in log:
        return log["margin_m"].to_numpy()
    return None


def _draw(axes, log: pd.DataFrame, result, fixations, title: str) -> None:
    t = log["t_s"].to_numpy()
    ax_g, ax_r, ax_b, ax_c = axes
    # gaze timeline: truth dwells on the obstacle (top lane), detected obstacle labels (bottom lane)
    if result is not None and len(result.fixations_truth):
        ft = result.fixations_truth
        for _, f in ft[ft["target"] == "obstacle"].iterrows():
            ax_g.axvspan(f["start_s"], f["end_s"], ymin=0.55, ymax=0.95, color="#ff7f0e", lw=0)
    if fixations is not None and len(fixations):
        lab = np.asarray(fixations.extra["label"]).astype(str) == "obstacle"
        for s, e in zip(fixations.start_s[lab], fixations.end_s[lab]):
            ax_g.axvspan(s, e, ymin=0.05, ymax=0.45, color="#d62728", lw=0)
    elif "obstacle_fixation" in log:
        on = log["obstacle_fixation"].to_numpy() > 0
        ax_g.fill_between(t, 0.05, 0.45, where=on, color="#d62728", lw=0, transform=ax_g.get_xaxis_transform())
    ax_g.set_yticks([0.25, 0.75], ["labeled\n(closed loop)", "truth"])
    ax_g.set_ylim(0, 1)
    ax_g.set_title(title, fontsize=10)
    ax_g.set_ylabel("obstacle\nfixations")
    ax_r.plot(t, log["r"].to_numpy(), color="#2ca02c", lw=1)
    ax_r.axhline(0, color="k", lw=0.5)
    ax_r.set_ylabel("concern r")
    ax_b.plot(t, log["beta"].to_numpy(), color="#1f77b4", lw=1.2)
    ax_b.set_ylabel("beta")
    ax_c.plot(t, log["clearance_m"].to_numpy() * 100, color="k", lw=1, label="arm clearance")
    m = _margin(log)
    if m is not None:
        ax_c.plot(t, m * 100, color="#1f77b4", lw=1, ls="--", label="robot margin Δ(beta)")
    if result is not None:
        hidden = _hidden_margin(result)
        if hidden:
            ax_c.axhline(hidden * 100, color="#d62728", lw=1, ls=":", label="hidden knock-over margin")
        ko = result.info.get("knockover_time_s")
        if ko is not None:
            for ax in axes:
                ax.axvline(ko, color="#d62728", lw=1.5)
            ax_c.text(ko, ax_c.get_ylim()[1] * 0.9, " knocked over", color="#d62728", fontsize=8, va="top")
        done = result.info.get("completion_time_s")
        if done is not None:
            for ax in axes:
                ax.axvline(done, color="#7f7f7f", lw=1, ls="-.")
    ax_c.set_ylabel("cm")
    ax_c.set_xlabel("time (s)")
    ax_c.legend(fontsize=7, loc="upper right")


def _hidden_margin(result) -> float:
    try:
        from gazeassist.sim.scenario import load_scenario

        sc = load_scenario(result.info["scenario"])
        if result.info.get("obstacle_kind") == "precarious":
            return float(sc.obstacle_hidden_margin_m or 0.05)
    except Exception:  # noqa: BLE001 - a recorded trial without a known scenario: no line
        pass
    return 0.0


def _with_margin(log: pd.DataFrame) -> pd.DataFrame:
    if "margin_m" in log or "beta" not in log:
        return log
    from gazeassist.study.obstacle_policies import ObstacleAssistParams
    from gazeassist.assist.obstacle import ObstacleCost
    from gazeassist.base.obstacles import BoxObstacle

    p = ObstacleAssistParams()
    cost = ObstacleCost(BoxObstacle("obstacle", np.zeros(3), np.ones(3)), margin_m=p.margin_m, margin_exponent=p.margin_exponent,
                        beta_ref=p.beta0, margin_range_m=tuple(p.margin_range_m))
    out = log.copy()
    out["margin_m"] = [cost.margin_at(b) if np.isfinite(b) else np.nan for b in log["beta"]]
    return out


def plot_concern_timeline(log: pd.DataFrame, result, fixations, path: str | Path, *, title: str = "") -> Path:
    """One trial's gaze on the obstacle, concern r, beta and clearance over time (PNG)."""
    fig, axes = plt.subplots(4, 1, figsize=(8, 7), sharex=True, gridspec_kw={"height_ratios": [0.6, 1, 1, 1.3]})
    _draw(axes, _with_margin(log), result, fixations, title)
    fig.tight_layout()
    return save_figure(fig, path)


def plot_concern_pair(trials: dict, path: str | Path) -> Path:
    """Several trials side by side: ``{name: (log, TrialResult, labeled fixations or None)}``."""
    n = len(trials)
    fig, axes = plt.subplots(4, n, figsize=(6.5 * n, 7), sharex="col", squeeze=False,
                             gridspec_kw={"height_ratios": [0.6, 1, 1, 1.3]})
    for j, (name, (log, result, fx)) in enumerate(trials.items()):
        ko = result.info.get("knocked_over") if result is not None else None
        _draw(axes[:, j], _with_margin(log), result, fx, f"{name}: {result.info['trial_id'] if result is not None else ''}"
              f"{' — knocked over' if ko else ''}")
    fig.tight_layout()
    return save_figure(fig, path)


def plot_study(table: pd.DataFrame, path: str | Path) -> Path:
    """Knock-over rate (precarious), minimum clearance and completion time per condition and kind.

    One legend for the figure (the kinds' colours hold in every panel). The clearance panel
    shades the range of the precarious obstacle's hidden knock-over margins drawn for these
    trials (``hidden_margin_m``): a precarious trial whose clearance fell below its own
    margin knocked it over. Clearance in cm, as in report.html and the console.
    """
    from matplotlib.patches import Patch

    conds = list(dict.fromkeys(table["condition"]))
    # "pair": the two-box scene (a safe and a precarious box in every trial; knock-overs and
    # clearance are the precarious box's)
    kinds = [k for k in ("safe", "precarious", "pair") if k in set(table["kind"])]
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    x = np.arange(len(conds))
    w = 0.8 / max(len(kinds), 1)
    colors = {"safe": "#2ca02c", "precarious": "#d62728", "pair": "#9467bd"}
    rng = np.random.default_rng(0)
    for i, kind in enumerate(kinds):
        sel = table[table["kind"] == kind]
        off = (i - (len(kinds) - 1) / 2) * w
        rate = [sel[sel["condition"] == c]["knockover"].mean() for c in conds]
        n = [int((sel["condition"] == c).sum()) for c in conds]
        axes[0].bar(x + off, rate, w, color=colors[kind])
        for xi, (r, k) in enumerate(zip(rate, n)):
            axes[0].text(xi + off, (r if np.isfinite(r) else 0) + 0.01, f"n={k}", ha="center", fontsize=7)
        for ax, col, scale in ((axes[1], "min_clearance_m", 100.0), (axes[2], "completion_time_s", 1.0)):
            data = [sel[sel["condition"] == c][col].dropna().to_numpy() * scale for c in conds]
            bp = ax.boxplot([d if len(d) else [np.nan] for d in data], positions=x + off, widths=w * 0.9, patch_artist=True,
                            showfliers=False)
            for b in bp["boxes"]:
                b.set_facecolor(colors[kind])
                b.set_alpha(0.35)
            for xi, d in enumerate(data):  # the trials themselves: with few users a box is a line
                ax.scatter(np.full(len(d), xi + off) + rng.uniform(-w / 5, w / 5, len(d)), d, s=16, color=colors[kind],
                           edgecolor="black", lw=0.4, zorder=3)
    handles = [Patch(color=colors[k], label="safe + precarious box (precarious box's outcomes)" if k == "pair" else f"{k} obstacle")
               for k in kinds]
    if ("precarious" in kinds or "pair" in kinds) and "hidden_margin_m" in table:
        hm = table.loc[table["kind"].isin(("precarious", "pair")), "hidden_margin_m"].dropna().to_numpy() * 100
        if len(hm):
            lo, hi = float(hm.min()), float(hm.max())
            if hi - lo < 0.05:
                axes[1].axhline(lo, color="#d62728", ls=":", lw=1.2)
            else:
                axes[1].axhspan(lo, hi, color="#d62728", alpha=0.10, lw=0)
            span = f"{lo:.1f} cm" if hi - lo < 0.05 else f"{lo:.1f}–{hi:.1f} cm, drawn per trial"
            handles.append(Patch(facecolor="#d62728", alpha=0.25, label=f"precarious: hidden knock-over margin ({span})"))
    axes[0].set_ylabel("knock-over rate")
    axes[0].set_ylim(0, 1.08)
    axes[0].set_title("Knock-overs", fontsize=10)
    axes[1].set_ylabel("minimum arm–obstacle clearance (cm)")
    axes[1].set_title("Closest approach", fontsize=10)
    axes[2].set_ylabel("completion time (s, successful trials)")
    axes[2].set_title("Completion time", fontsize=10)
    for ax in axes:
        ax.set_xticks(x, conds)
        ax.set_xlabel("condition")
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle("Obstacle study: conditions × obstacle kinds (paired: same users and seeds)")
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False, bbox_to_anchor=(0.5, -0.02))
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    return save_figure(fig, path)


#: Colours of the sweep's conditions (colour-blind safe, Okabe–Ito).
SWEEP_COLORS = {"none": "#000000", "fixed": "#E69F00", "distance": "#56B4E9", "gaze": "#009E73",
                "gaze+distance": "#CC79A7", "learned": "#D55E00"}


def plot_cost_harm(points: pd.DataFrame, pareto: pd.DataFrame, chosen: dict[str, str], path: str | Path, *,
                   scene: str = "single") -> Path:
    """Cost vs harm of the obstacle sweep, one panel per seed set (design, report).

    Every (condition, setting) is a point at (mean completion time on the safe obstacle over
    successful trials, s; precarious knock-over rate), pooled over the set's seeds; each
    condition's Pareto front is a step line; the setting chosen on the design seeds is
    ringed in both panels (on the report panel it is the held-out result). Lower left is
    better. ``scene="pair"``: the two-box scene, whose cost is the pair trials' completion time.
    """
    pooled = points[points["seed"] == -1]
    sets = [s for s in ("design", "report") if s in set(pooled["seed_set"])]
    fig, axes = plt.subplots(1, len(sets), figsize=(6.2 * len(sets), 4.6), squeeze=False, sharey=True)
    for ax, sset in zip(axes[0], sets):
        p = pooled[pooled["seed_set"] == sset]
        for cond, g in p.groupby("condition", sort=False):
            col = SWEEP_COLORS.get(str(cond), "#777777")
            ax.scatter(g["safe_time_s"], g["knockover_rate"], color=col, s=28, label=str(cond), zorder=3)
            for _, r in g.iterrows():
                if cond != "none":
                    ax.annotate(str(r["setting"]).split("=")[-1], (r["safe_time_s"], r["knockover_rate"]), fontsize=7,
                                xytext=(3, 3), textcoords="offset points", color=col)
            pick = g[g["setting"] == chosen.get(str(cond))]
            if len(pick):
                ax.scatter(pick["safe_time_s"], pick["knockover_rate"], s=140, facecolors="none", edgecolors=col, lw=1.8, zorder=4)
            if len(pareto):
                f = pareto[(pareto["seed_set"] == sset) & (pareto["condition"] == cond)].sort_values("safe_time_s")
                if len(f) > 1:
                    ax.step(f["safe_time_s"], f["knockover_rate"], where="post", color=col, lw=1.2, alpha=0.8)
        n = int(p["n_precarious"].max()) if len(p) else 0
        ax.set_title(f"{sset} seeds (n = {n} precarious trials per point); ringed: chosen on design seeds", fontsize=9)
        ax.set_xlabel("completion time with a safe and a precarious box, s (cost)" if scene == "pair"
                      else "completion time with the safe obstacle, s (cost)")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel("precarious knock-over rate (harm)")
    axes[0][-1].legend(fontsize=8, loc="upper right")
    fig.tight_layout()
    return save_figure(fig, path)
