"""The project's one user-error type and its warning category.

A :class:`GazeassistError` is a problem with the user's input (a file, a parameter), not a
bug. Its message names where the problem is: file, row and column when known. The CLI
prints it without a traceback and exits with status 2.
"""

from __future__ import annotations

from pathlib import Path


class GazeassistError(ValueError):
    """Bad user input: a file, row, column or parameter that cannot be used.

    Parameters
    ----------
    message:
        What is wrong, in words a user can act on.
    file, row, column:
        Where it is. ``row`` is the 1-based data row (header excluded) as a user sees it
        in a spreadsheet; ``None`` when not applicable.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        row: int | None = None,
        column: str | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.row = row
        self.column = column
        self.reason = message
        where = []
        if self.file is not None:
            where.append(self.file)
        if row is not None:
            where.append(f"row {row}")
        if column is not None:
            where.append(f"column '{column}'")
        prefix = ", ".join(where)
        super().__init__(f"{prefix}: {message}" if prefix else message)


class DataWarning(UserWarning):
    """Input was usable but imperfect (lost samples, skipped rows); the message counts them."""
