"""``gazeassist info`` and ``gazeassist convert``: real recordings (io/)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer
from rich.table import Table

from gazeassist.cli._app import app, console
from gazeassist.io.camera_files import load_camera
from gazeassist.io.formats import FORMATS, convert, read_recording, summarize

_FORMAT_HELP = "Recording format (detected when omitted): " + ", ".join(FORMATS)


def _read(src: Path, fmt: Optional[str], camera: Optional[Path]):
    cam = load_camera(camera) if camera is not None else None
    return read_recording(src, format=fmt, camera=cam)


def _fmt_value(v) -> str:
    if isinstance(v, float):
        return f"{v:.3f}" if abs(v) >= 1e5 else f"{v:.6g}"
    return str(v)


@app.command("info")
def info_command(
    src: Path = typer.Argument(..., help="Recording file or folder (Pupil, Neon, Tobii, HARMONIC, canonical gaze)."),
    format: Optional[str] = typer.Option(None, "--format", "-f", help=_FORMAT_HELP),
    camera: Optional[Path] = typer.Option(None, "--camera", help="Camera file to use instead of the recording's (JSON, world.intrinsics, scene_camera.json)."),
    gap_s: float = typer.Option(0.1, "--gap-s", help="A pause between gaze samples longer than this counts as a gap, seconds."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Summarise a recording: duration, sampling rate, confidence, gaps, what else it holds."""
    rec = _read(src, format, camera)
    summary = summarize(rec, gap_s=gap_s)
    if as_json:
        console.print_json(json.dumps(summary))
        return
    table = Table(title=f"{src} ({rec.format})", show_header=False)
    table.add_column("field")
    table.add_column("value")
    for k, v in summary.items():
        table.add_row(k, _fmt_value(v))
    console.print(table)


@app.command("convert")
def convert_command(
    src: Path = typer.Argument(..., help="Recording file or folder."),
    out: Path = typer.Option(..., "--out", "-o", help="Output folder for the canonical files."),
    format: Optional[str] = typer.Option(None, "--format", "-f", help=_FORMAT_HELP),
    camera: Optional[Path] = typer.Option(None, "--camera", help="Camera file to use instead of the recording's."),
    table_format: str = typer.Option("csv", "--as", help="Table files as 'csv' or 'parquet'."),
) -> None:
    """Convert a recording to canonical files (gaze, fixations, camera.json, joystick, robot ...)."""
    rec = _read(src, format, camera)
    written = convert(rec, out, table_format=table_format)
    console.print(f"{rec.format}: wrote {len(written)} files to {out}")
    for name, path in written.items():
        console.print(f"  {name}: {path.name}")
