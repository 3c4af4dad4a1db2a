"""The typer applications every command module registers on.

``app`` is ``gazeassist``; ``bench_app`` is ``gazeassist bench``. Command modules live
beside this file, one per area (``detect.py``, ``label.py`` ...), and hold no algorithm:
they parse arguments, call the library and print or write the results.
"""

from __future__ import annotations

import os
from pathlib import Path

import typer
from rich.console import Console

from gazeassist.base.errors import GazeassistError

app = typer.Typer(
    name="gazeassist",
    help=(
        "Gaze-enhanced shared control of assistive robot arms.\n\n"
        "Reads eye-tracker recordings, finds fixations, labels what each fixation looks at, "
        "infers the user's goal and runs shared autonomy; everything also runs against a "
        "simulated eating task. Times are seconds, image positions world-camera pixels."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
bench_app = typer.Typer(
    help="Benchmarks: speed (side by side with an in-run baseline) and accuracy on real and synthetic data.",
    no_args_is_help=True,
)
app.add_typer(bench_app, name="bench")

#: Output for people (progress, tables); errors go to ``err_console``.
console = Console()
err_console = Console(stderr=True, soft_wrap=True)


def output_file(path: str | Path, flag: str) -> Path:
    """An output file path, checked before any work is done.

    A path that is an existing folder, or is typed with a trailing slash (``-o out/``), is
    a :class:`GazeassistError` saying it "is a directory"; so is an existing file in place
    of its parent folder.
    """
    text = str(path)
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.is_dir():
        raise GazeassistError(f"{flag} is a directory; give a file name inside it, e.g. {p / 'fixations.csv'}", file=p)
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise GazeassistError(f"{flag}: {parent} is a file, so no folder can be made there", file=p)
            break
    return p


def output_dir(path: str | Path, flag: str) -> Path:
    """An output folder path, checked before any work: an existing file there is an error."""
    p = Path(str(path))
    if p.exists() and not p.is_dir():
        raise GazeassistError(f"{flag} is a file, not a folder; give a folder to write the files into", file=p)
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise GazeassistError(f"{flag}: {parent} is a file, so no folder can be made there", file=p)
            break
    return p


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    left = "" if lo is None else f"{lo:g} {'<' if lo_open else '<='} "
    right = "" if hi is None else f" {'<' if hi_open else '<='} {hi:g}"
    return f"{left}x{right}"


def ranged_option(default, *decls: str, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False, help: str = "", **kwargs):
    """A float ``typer.Option`` that rejects values outside [lo, hi] (open ends as given).

    Checked while the command line is parsed, before any work: a value outside the range
    (NaN and infinities included) is a :class:`GazeassistError` naming the flag and the
    allowed range, e.g. ``error: --gap-s -1: not in the allowed range 0 < x <= 3600``
    (exit 2). The range is appended to the help text.
    """
    import math

    rng = _range_text(lo, hi, lo_open, hi_open)

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        ok = math.isfinite(value)
        if ok and lo is not None:
            ok = value > lo if lo_open else value >= lo
        if ok and hi is not None:
            ok = value < hi if hi_open else value <= hi
        if not ok:
            flag = max(param.opts, key=len) if param.opts else str(param.name)
            raise GazeassistError(f"{flag} {value:g}: not in the allowed range {rng}")
        return value

    return typer.Option(default, *decls, callback=check, help=f"{help} [{rng}]".strip(), **kwargs)
