"""The typer applications every command module registers on.

``app`` is ``gazeassist``; ``bench_app`` is ``gazeassist bench``. Command modules live
beside this file, one per area (``detect.py``, ``label.py`` ...), and hold no algorithm:
they parse arguments, call the library and print or write the results.
"""

from __future__ import annotations

import typer
from rich.console import Console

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
