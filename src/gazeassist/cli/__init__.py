"""Command line: ``gazeassist``. Composes the layers; no algorithm lives here."""

from __future__ import annotations

import sys
import warnings

from rich.markup import escape

from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.cli import _app
from gazeassist.cli._app import app, err_console

# Each module registers its commands on ``app`` / ``bench_app`` when imported.
from gazeassist.cli import analyze, assist, console, detect, infer, interop, intent, label, live, lund, obstacle, protocol, quality, recordings, ros, schema, score, sim, startup, study, track, version  # noqa: E402,F401

_app.tidy_metavars(app)  # plain help placeholders (PATH, N, TEXT) instead of <bool>, <list[Path]>, {gaze}


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    if issubclass(category, DataWarning):
        err_console.print(f"[yellow]warning:[/yellow] {escape(str(message))}", highlight=False)
    else:
        err_console.print(f"[yellow]{category.__name__}:[/yellow] {escape(str(message))}", highlight=False)


def user_message(exc: GazeassistError) -> str:
    """The error's text, with a command-line flag named as a flag, not as a "column".

    Commands pass the flag (``column="--method"``) or its parameter name
    (``column="sweep"``) as the error's place; ``column 'X'`` is for files, so with no
    file the place is spelled as the flag (``--sweep: ...``), once.
    """
    col = exc.column
    if exc.file is not None or exc.row is not None or not col:
        return str(exc)
    flag = col if col.startswith("-") else None
    if flag is None and col.replace("_", "").isalnum() and col in _param_names():
        flag = "--" + col.replace("_", "-")
    if flag is None:
        return str(exc)
    return exc.reason if flag in exc.reason else f"{flag}: {exc.reason}"


def _param_names() -> set[str]:
    import typer.main

    from gazeassist.cli.cli_params import all_params

    return {p.name for p in all_params(typer.main.get_command(app))}


def main(argv: list[str] | None = None) -> None:
    """Entry point: runs the app; a :class:`GazeassistError` prints one line and exits 2."""
    warnings.showwarning = _show_warning
    _app.ARGV = list(sys.argv[1:] if argv is None else argv)
    try:
        app(args=argv)
    except GazeassistError as exc:
        err_console.print(f"[red]error:[/red] {escape(user_message(exc))}", highlight=False)
        sys.exit(2)
    except OSError as exc:
        # a file that cannot be read or written (disk full, read-only, permission): the
        # user's environment, not a bug; one line naming the file
        where = exc.filename if exc.filename is not None else "writing or reading a file"
        err_console.print(f"[red]error:[/red] {escape(str(where))}: {escape(exc.strerror or str(exc))}", highlight=False)
        sys.exit(2)
