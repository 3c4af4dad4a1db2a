"""Across-seed tables of the fair goal study: one row per (generator, seed) run, from each run's ``metrics.json``.

The registered protocol (:mod:`gazeassist.study.preregistration`) runs ``gazeassist study``
once per generator and fresh seed (``--gaze-generator G --seed S --mismatch 0,0.25,0.5
--control --dask ADDR``); :func:`protocol_rows` reads the folders back and lays out what
the report must say per run: the beliefs' log-loss integrals on teleoperation trials,
H1/H2 (offline beliefs on teleoperation trials), H3 (goal inference vs goal-agnostic
assistance), the uninformative control, and the mismatch control before (weight 1) and
after the study's trust in gaze (the calibrated weight alone, and with the joystick check).
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from gazeassist.base.errors import GazeassistError


def _get(d: dict, *keys, default=float("nan")):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return default
        d = d[k]
    return d


def protocol_row(metrics: dict) -> dict:
    """The summary row of one run's metrics.json content."""
    cfg = metrics.get("config", {})
    tele = _get(metrics, "conditions", "teleoperation", default={})
    hyp = metrics.get("hypotheses", {})
    row = {"gaze_generator": cfg.get("gaze_generator", "glance"), "seed": cfg.get("seed"), "n_users": tele.get("n_users"),
           "n_trials_per_condition": cfg.get("n_trials"), "gaze_model": cfg.get("gaze_model"),
           "trust_weight_mean": _get(metrics, "trust", "gaze_weight_mean")}
    for b in ("joystick", "gaze", "fused", "fused_nocheck", "fused_uncal"):
        row[f"{b}_LL"] = tele.get(f"{b}_log_loss_integral_time", float("nan"))
    for h in ("H1_teleoperation", "H2_teleoperation"):
        row[f"{h}_p"] = _get(hyp, h, "p_value")
        row[f"{h}_holds"] = _get(hyp, h, "holds", default=None)
    for k, v in hyp.items():
        if k.startswith("H3_"):
            row[f"{k}_p"] = v.get("p_value")
            row[f"{k}_holds"] = v.get("holds")
            row[f"{k}_diff_s"] = v.get("mean_diff")
    for c, d in metrics.get("conditions", {}).items():
        row[f"time_{c}_s"] = d.get("completion_time_s_mean")
        row[f"success_{c}"] = d.get("success_rate")
    row["control_no_gain"] = _get(metrics, "control", "gaze_brings_no_gain", default=None)
    for lvl, m in (metrics.get("mismatch") or {}).items():
        for kind in ("trusted", "weight_only", "uncalibrated"):
            row[f"mismatch_{lvl}_{kind}_fused_minus_joy"] = _get(m, "no_harm", kind, "fused_minus_joystick")
            row[f"mismatch_{lvl}_{kind}_no_harm"] = _get(m, "no_harm", kind, "holds", default=None)
    return row


def protocol_rows(folders) -> pd.DataFrame:
    """One row per run folder (each with a metrics.json of a goal study)."""
    rows = []
    for f in folders:
        p = Path(f) / "metrics.json"
        if not p.exists():
            raise GazeassistError("not a study output folder (no metrics.json)", file=p)
        rows.append({"folder": str(f), **protocol_row(json.loads(p.read_text()))})
    return pd.DataFrame(rows)
