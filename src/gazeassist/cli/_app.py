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

#: Width of the consoles when output goes to a file or pipe and COLUMNS is not set: rich
#: would assume 80 columns there and squeeze tables into ellipsised columns ("teleope…");
#: a file has no width, so tables keep their natural width up to this.
PIPE_WIDTH = 240


def _make_console(*, stderr: bool = False, **kwargs) -> Console:
    """A rich console; wide (``PIPE_WIDTH``) when its stream is not a terminal and COLUMNS is unset."""
    import sys

    stream = sys.stderr if stderr else sys.stdout
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty and not os.environ.get("COLUMNS"):
        kwargs.setdefault("width", PIPE_WIDTH)
    return Console(stderr=stderr, **kwargs)


#: Output for people (progress, tables); errors go to ``err_console``.
console = _make_console()
err_console = _make_console(stderr=True, soft_wrap=True)


def _check_parent_folders(p: Path, flag: str) -> None:
    """The nearest existing ancestor of ``p`` must be a folder we can write in (checked by writing a probe).

    Permission bits are not enough (root ignores them; a read-only mount or /sys does not),
    so a real temporary file is created and removed there.
    """
    import tempfile

    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise GazeassistError(f"{flag}: {parent} is a file, so no folder can be made there", file=p)
            try:
                fd, probe = tempfile.mkstemp(dir=parent, prefix=".gazeassist-probe-")
                os.close(fd)
                os.unlink(probe)
            except OSError as exc:
                raise GazeassistError(f"{flag}: cannot write in {parent} ({exc.strerror or type(exc).__name__})", file=p) from None
            return


def output_file(path: str | Path, flag: str, *, example: str = "NAME.csv") -> Path:
    """An output file path, checked before any work is done.

    A path that is an existing folder, or is typed with a trailing slash (``-o out/``), is
    a :class:`GazeassistError` saying it "is a directory"; so is an existing file in place
    of its parent folder.
    """
    text = str(path)
    p = Path(text)
    if text.endswith(("/", os.sep)) or p.is_dir():
        raise GazeassistError(f"{flag} is a directory; give a file name inside it, e.g. {p / example}", file=p)
    _check_parent_folders(p, flag)
    return p


def file_option(default, *decls: str, example: str = "NAME.csv", help: str = "", **kwargs):
    """A ``typer.Option`` for a file the command writes: ``-o dir/`` or an existing folder is an error.

    Checked while the command line is parsed (before any work), on the argument as typed:
    typer would turn ``out/`` into ``Path("out")`` and lose the trailing slash that says
    "I mean a folder", so the text is kept (``parser=str``) until this check has seen it.
    A trailing slash or an existing folder is a :class:`GazeassistError` "FLAG is a
    directory" (exit 2); so is an existing file where a parent folder should be.
    ``example`` is the file name the message suggests inside the folder.
    """

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        return output_file(str(value), typed_flag(param), example=example)

    return typer.Option(default, *decls, parser=str, callback=check, help=help, **kwargs)


def output_dir(path: str | Path, flag: str) -> Path:
    """An output folder path, checked before any work: an existing file there is an error."""
    p = Path(str(path))
    if p.exists() and not p.is_dir():
        raise GazeassistError(f"{flag} is a file, not a folder; give a folder to write the files into", file=p)
    _check_parent_folders(p / "probe", flag)  # the folder itself when it exists, else where it will be made
    return p


#: The command line being parsed (set by :func:`gazeassist.cli.main`; ``sys.argv`` otherwise),
#: so an error can name a flag the way the user typed it (``-n`` or ``--seed``).
ARGV: list[str] | None = None

#: Most trials one demo/study/obstacle run starts without ``--no-trial-limit``: at ~0.5-2 s a
#: trial this is already a day on this kind of machine; 10^10 is a typo, not a plan.
MAX_TRIALS = 100_000


def typed_flag(param) -> str:
    """The spelling of ``param``'s flag on the command line (``-n`` or ``--seed``), else its longest."""
    import sys

    argv = ARGV if ARGV is not None else sys.argv[1:]
    opts = list(getattr(param, "opts", ()) or ())
    for arg in reversed(argv):  # the last occurrence wins in click, so name that one
        for opt in opts:
            if arg == opt or (opt.startswith("--") and arg.startswith(opt + "=")) or (
                    not opt.startswith("--") and len(opt) == 2 and arg.startswith(opt) and not arg.startswith("--")):
                return opt
    return max(opts, key=len) if opts else f"--{str(param.name).replace('_', '-')}"


def check_trial_count(total: int, *, allow: bool, what: str = "trials") -> None:
    """Refuse a run of more than :data:`MAX_TRIALS` simulated trials unless ``allow`` (before any work)."""
    if total > MAX_TRIALS and not allow:
        raise GazeassistError(f"this run would simulate {total:,} {what}, more than {MAX_TRIALS:,}; "
                              "lower --users/--trials, or pass --no-trial-limit if you mean it")


def _num(v) -> str:
    return str(v) if isinstance(v, int) else f"{v:g}"


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    left = "" if lo is None else f"{_num(lo)} {'<' if lo_open else '<='} "
    right = "" if hi is None else f" {'<' if hi_open else '<='} {_num(hi)}"
    return f"{left}x{right}"


def ranged_option(default, *decls: str, lo=None, hi=None, lo_open: bool = False, hi_open: bool = False, help: str = "", **kwargs):
    """A number ``typer.Option`` (float or int) that rejects values outside [lo, hi] (open ends as given).

    Checked while the command line is parsed, before any work: a value outside the range
    (NaN and infinities included) is a :class:`GazeassistError` naming the flag and the
    allowed range as the user typed it, e.g. ``error: --gap-s -1: not in the allowed range
    0 < x <= 3600`` (exit 2). The range is appended to the help text.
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
            raise GazeassistError(f"{typed_flag(param)} {_num(value)}: not in the allowed range {rng}")
        return value

    return typer.Option(default, *decls, callback=check, help=f"{help} [{rng}]".strip(), **kwargs)


#: Labeling methods a command can apply to a recording (``oracle`` needs the true labels, so
#: only ``gazeassist bench labeling`` runs it). Same names as ``gazeassist.labeling.LABELERS``
#: (tests/cli check the two agree; importing the labeling here would slow every start-up).
LABEL_METHODS = ("hmm", "viterbi", "offset", "sequential", "position")
#: Event detectors (``gazeassist.events.METHODS``).
DETECT_METHODS = ("ibmm", "ivt", "idt")
#: Conditions of the goal study (``study.conditions.CONDITIONS`` ∪ ``study.goal_policies.GOAL_CONDITIONS``
#: ∪ the goal-agnostic baseline ``study.agnostic_policy.AGNOSTIC_CONDITION``, which only ``study`` runs)
#: and of the obstacle study (``study.obstacle_policies.OBSTACLE_CONDITIONS``); spelled out, tested.
GOAL_STUDY_CONDITIONS = ("teleoperation", "joystick", "gaze", "joystick+gaze", "policy-blend", "goal-agnostic")
OBSTACLE_STUDY_CONDITIONS = ("none", "fixed", "distance", "gaze", "learned", "gaze+distance")


def choice_option(default, *decls: str, choices: tuple[str, ...], help: str = "", **kwargs):
    """A string ``typer.Option`` that accepts only ``choices``, listed in its help.

    Checked while the command line is parsed (before any work): another value is a
    :class:`GazeassistError` naming the flag as typed and every accepted value. (The help
    says "One of: ..." in words: typer reads square brackets in help as rich markup.)
    """

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        for v in value if isinstance(value, (list, tuple)) else [value]:
            if v not in choices:
                raise GazeassistError(f"{typed_flag(param)} '{v}': not one of {', '.join(choices)}")
        return value

    return typer.Option(default, *decls, callback=check, help=f"{help} One of: {', '.join(choices)}.".strip(), **kwargs)


def confusion_table(cf, title: str, corner: str):
    """A rich table of a confusion frame (rows: reference, columns: detected), counts as integers."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column(corner, no_wrap=True)
    for c in cf.columns:
        table.add_column(str(c), justify="right")
    for r, counts in cf.iterrows():
        table.add_row(str(r), *[str(int(v)) for v in counts])
    return table


def vector_option(default, *decls: str, n: int = 3, positive: bool = False, help: str = "", **kwargs):
    """A ``typer.Option`` of ``n`` comma-separated numbers (``x,y,z``), checked while parsing.

    Returns the text as typed (the command parses it); a wrong count, a non-number, a
    non-finite value or (``positive``) a value <= 0 is a :class:`GazeassistError` naming
    the flag as typed.
    """
    import math

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        try:
            v = [float(x) for x in str(value).split(",")]
        except ValueError:
            v = []
        if len(v) != n or not all(math.isfinite(x) for x in v):
            raise GazeassistError(f"{typed_flag(param)} '{value}': give {n} comma-separated numbers")
        if positive and min(v) <= 0:
            raise GazeassistError(f"{typed_flag(param)} '{value}': every value must be > 0")
        return value

    return typer.Option(default, *decls, callback=check, help=help, **kwargs)


def list_choice_option(default, *decls: str, choices: tuple[str, ...], help: str = "", **kwargs):
    """A comma-separated list ``typer.Option`` (``a,b,c``) whose items must be in ``choices``, checked while parsing."""

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        items = [x.strip() for x in str(value).split(",") if x.strip()]
        if not items:
            raise GazeassistError(f"{typed_flag(param)} '{value}': give one or more of {', '.join(choices)}")
        for v in items:
            if v not in choices:
                raise GazeassistError(f"{typed_flag(param)} '{v}': not one of {', '.join(choices)}")
        return value

    return typer.Option(default, *decls, callback=check, help=f"{help} Comma-separated, from: {', '.join(choices)}.".strip(), **kwargs)


def number_list_option(default, *decls: str, lo: float, hi: float, help: str = "", **kwargs):
    """A comma-separated list of numbers in [lo, hi] (``0,0.5,1``), checked while parsing."""
    import math

    def check(param: typer.CallbackParam, value):
        if value is None:
            return value
        try:
            v = [float(x) for x in str(value).split(",") if x.strip()]
        except ValueError:
            raise GazeassistError(f"{typed_flag(param)} '{value}': give comma-separated numbers in [{_num(lo)}, {_num(hi)}]") from None
        if not v or not all(math.isfinite(x) and lo <= x <= hi for x in v):
            raise GazeassistError(f"{typed_flag(param)} '{value}': every level must be in [{_num(lo)}, {_num(hi)}]")
        return value

    return typer.Option(default, *decls, callback=check, help=help, **kwargs)


def _metavar(annotation) -> str:
    """A plain help placeholder for an option's type (typer 0.2x would show ``<bool>``, ``<list[Path]>``)."""
    import typing

    args = [a for a in typing.get_args(annotation) if a is not type(None)]
    origin = typing.get_origin(annotation)
    if origin is list or (args and typing.get_origin(args[0]) is list):
        inner = typing.get_args(args[0] if origin is not list else annotation)
        return _metavar(inner[0] if inner else str) + " (repeat)"
    base = args[0] if origin is typing.Union and args else annotation
    if base is bool:
        return ""
    if base is int:
        return "N"
    if base is float:
        return "NUM"
    if base is Path:
        return "PATH"
    return "TEXT"


def tidy_metavars(typer_app) -> None:
    """Give every option and argument without a ``metavar`` a plain one (``PATH``, ``N``, ``NUM``, ``TEXT``; none for flags).

    Done once on the registered commands' declarations (typer builds the click objects
    from them on every run), so no command has to spell it out and none is missed; the
    consistency test checks that no ``<type>`` or ``{name}`` placeholder is left.
    """
    import inspect
    import typing

    from typer.models import ArgumentInfo, OptionInfo

    groups = [typer_app]
    while groups:
        g = groups.pop()
        groups.extend(info.typer_instance for info in g.registered_groups if info.typer_instance is not None)
        for cmd in g.registered_commands:
            if cmd.callback is None:
                continue
            try:
                hints = typing.get_type_hints(cmd.callback)
            except Exception:  # noqa: BLE001 - a hint that does not resolve keeps typer's own placeholder
                hints = {}
            for name, p in inspect.signature(cmd.callback).parameters.items():
                info = p.default
                if isinstance(info, OptionInfo) and info.metavar is None:
                    info.metavar = _metavar(hints.get(name, str))
                elif isinstance(info, ArgumentInfo) and info.metavar is None:
                    info.metavar = name.upper() + ("..." if "list" in str(hints.get(name, "")) else "")
