"""``gazeassist version``: the package version and the versions of the key libraries."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version as _dist_version
import typer

from gazeassist import __version__
from gazeassist.cli._app import app, console

_LIBRARIES = ("numpy", "scipy", "pandas", "scikit-learn", "mujoco", "opencv-python-headless", "pyzmq")


@app.command("version")
def version_command() -> None:
    """Print the gazeassist version and the versions of the libraries it runs on."""
    console.print(f"gazeassist {__version__}")
    for name in _LIBRARIES:
        try:
            console.print(f"  {name} {_dist_version(name)}")
        except PackageNotFoundError:
            console.print(f"  {name} (not installed)")


def _print_version(value: bool) -> None:
    if value:
        console.print(f"gazeassist {__version__}", highlight=False)
        raise typer.Exit()


@app.callback()
def _main_options(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True, help="Print the gazeassist version and exit (`gazeassist version` also lists the libraries)."),
) -> None:
    pass
