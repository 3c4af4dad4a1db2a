"""``gazeassist study-protocol DIR...``: the registered goal protocol's runs side by side, across seeds."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from gazeassist.cli._app import app, console, file_option


def _fmt(v, spec: str = ".3f") -> str:
    try:
        if v is None or v != v:
            return "–"
    except TypeError:
        return str(v)
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v, spec)


def _holds(v) -> str:
    return "–" if v is None or (isinstance(v, float) and v != v) else ("holds" if bool(v) else "fails")


@app.command("study-protocol")
def study_protocol_command(
    folders: list[Path] = typer.Argument(..., help="Output folders of `gazeassist study` runs (one per generator and seed), each with a metrics.json."),
    out: Optional[Path] = file_option(None, "-o", "--out", example="rows.csv", help="Also write the rows as CSV (one row per run, every summary column)."),
) -> None:
    """The registered goal protocol across seeds (issue 19): per run, the beliefs' log-loss integrals on
    teleoperation trials, H1/H2/H3, the uninformative control and the mismatch control (fused − joystick,
    nats, for the study's trust, the calibrated weight alone and weight 1), then how many seeds each
    hypothesis holds on, per generator."""
    from gazeassist.study.protocol_summary import protocol_rows

    df = protocol_rows(folders).sort_values(["gaze_generator", "seed"])
    t = Table(title="Runs: log-loss integral (time) on teleoperation trials, nats; H = one-sided Wilcoxon across users")
    for c in ("generator", "seed", "users", "joystick", "gaze", "fused", "fused w only", "fused w=1", "H1", "H2", "H3 j+g vs agnostic",
              "control: no gain"):
        t.add_column(c)
    for _, r in df.iterrows():
        t.add_row(str(r["gaze_generator"]), str(r["seed"]), str(r["n_users"]), _fmt(r["joystick_LL"]), _fmt(r["gaze_LL"]),
                  _fmt(r["fused_LL"]), _fmt(r.get("fused_nocheck_LL")), _fmt(r["fused_uncal_LL"]),
                  f"{_holds(r['H1_teleoperation_holds'])} p={_fmt(r['H1_teleoperation_p'])}",
                  f"{_holds(r['H2_teleoperation_holds'])} p={_fmt(r['H2_teleoperation_p'])}",
                  f"{_holds(r.get('H3_joystick+gaze_vs_goal-agnostic_holds'))} Δ={_fmt(r.get('H3_joystick+gaze_vs_goal-agnostic_diff_s'), '.2f')} s",
                  _fmt(r["control_no_gain"]))
    console.print(t)
    levels = sorted({c.split("_")[1] for c in df.columns if c.startswith("mismatch_") and c.endswith("_fused_minus_joy")}, key=float)
    if levels:
        m = Table(title="Mismatch control: fused − joystick log-loss integral, nats (no harm: ≤ 0.05), trained at the thesis level")
        for c in ("generator", "seed", *[f"level {lv}: {k}" for lv in levels for k in ("trusted", "w only", "w=1")]):
            m.add_column(c)
        for _, r in df.iterrows():
            cells = []
            for lv in levels:
                for kind in ("trusted", "weight_only", "uncalibrated"):
                    v = r.get(f"mismatch_{lv}_{kind}_fused_minus_joy")
                    cells.append(_fmt(v, "+.3f"))
            m.add_row(str(r["gaze_generator"]), str(r["seed"]), *cells)
        console.print(m)
    agg = Table(title="Across seeds: runs where each holds")
    agg.add_column("generator")
    keys = [k for k in ("H1_teleoperation_holds", "H2_teleoperation_holds", "H3_joystick+gaze_vs_goal-agnostic_holds",
                        "control_no_gain", *[f"mismatch_{lv}_trusted_no_harm" for lv in levels]) if k in df]
    for k in keys:
        agg.add_column(k.replace("_holds", "").replace("_teleoperation", ""))
    for gen, g in df.groupby("gaze_generator"):
        agg.add_row(str(gen), *[f"{int(g[k].fillna(False).astype(bool).sum())}/{len(g)}" for k in keys])
    console.print(agg)
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        df.to_csv(out, index=False)
        console.print(f"rows: {out}")
