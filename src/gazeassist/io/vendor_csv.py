"""Row-level helpers every vendor reader shares (Pupil, Neon, Tobii, HARMONIC).

Bad rows are skipped, counted and reported in one :class:`DataWarning` naming the file,
first row and field, never dropped silently. Kept apart from the format registry
(:mod:`~gazeassist.io.formats`) so that the readers import these helpers and the registry
imports the readers, never the other way round.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.io.canonical import quote_cell, read_csv_strict, require_columns

__all__ = [
    "RowFilter",
    "first_column",
    "lost_if_infinite",
    "norm_to_pixels",
    "read_vendor_csv",
    "require_columns",
    "sort_dedupe",
    "to_float",
]


def read_vendor_csv(path: Path, *, dtype: dict[str, type] | None = None) -> pd.DataFrame:
    """Read a vendor CSV (Pupil, Neon, HARMONIC) with header names stripped.

    ``dtype`` pins columns that must stay text (nanosecond timestamps, Pupil's
    ``base_data``). A missing, empty or unparsable file is a :class:`GazeassistError`.
    A file that was cut off is checked at its end (:func:`_cut_off_tail`): a tail of NUL
    bytes is ignored, and a last row without a newline that looks cut (fewer fields than
    the header, or a last field shorter than the column's other values) is dropped;
    both are counted in a :class:`DataWarning`.
    """
    if not path.is_file():
        raise GazeassistError("file not found", file=path)
    try:
        df = read_csv_strict(path, dtype=dtype)
    except pd.errors.EmptyDataError:
        raise GazeassistError("file is empty (no header, no rows)", file=path) from None
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise GazeassistError(f"cannot read as CSV: {exc}", file=path) from None
    df.columns = [str(c).strip() for c in df.columns]
    n_drop = _cut_off_tail(path, df)
    if n_drop:
        df = df.iloc[: len(df) - n_drop].reset_index(drop=True)
    return df


def _cut_off_tail(path: Path, df: pd.DataFrame, look_back: int = 50) -> int:
    """Rows at the end of ``df`` to drop because the file was cut off there (0, 1 or 2).

    Reads only the file's last few kilobytes. A writer that stopped mid-row leaves a last
    line without a newline; when that line has fewer fields than the header, or its last
    field has fewer decimals than every one of the previous ``look_back`` rows' last
    fields, the number was cut inside (``0.9707`` for ``0.970780...``) and pandas would
    read it as a plausible wrong value. A tail of NUL bytes (space reserved by a recorder
    that never wrote it) reads as one bogus row; it is dropped too. Each is warned.
    """
    if len(df) == 0:
        return 0
    size = path.stat().st_size
    with open(path, "rb") as fh:
        fh.seek(max(0, size - 65536))
        tail = fh.read()
    n_drop = 0
    stripped = tail.rstrip(b"\x00")
    n_nul = len(tail) - len(stripped)
    if n_nul:
        last_cell = str(df.iloc[-1, 0]) if len(df.columns) else ""
        if last_cell.strip("\x00 \r\n") == "" or last_cell.startswith("\x00"):
            n_drop += 1
        warnings.warn(
            f"{path}: file ends in {n_nul} NUL bytes (space reserved by a recorder that stopped?); ignored",
            DataWarning,
            stacklevel=4,
        )
    body = stripped.rstrip(b" \t")
    if not body or body.endswith(b"\n") or body.endswith(b"\r"):
        return n_drop
    lines = body.decode("utf-8", errors="replace").splitlines()
    if len(lines) < 2:
        return n_drop
    last = lines[-1]
    fields = last.split(",")
    previous = [ln.split(",") for ln in lines[-1 - look_back : -1] if ln.strip()]
    reason = None
    if len(fields) < len(df.columns):
        reason = f"it has {len(fields)} of the header's {len(df.columns)} fields"
    elif previous and fields[-1].strip():
        def decimals(v: str) -> int | None:
            v = v.strip()
            try:
                float(v)
            except ValueError:
                return None
            if "e" in v.lower():
                return None
            return len(v.split(".", 1)[1]) if "." in v else 0

        mine = decimals(fields[-1])
        others = [decimals(f[-1]) for f in previous if len(f) == len(fields) and f[-1].strip()]
        others = [d for d in others if d is not None]
        if mine is not None and len(others) >= 3 and mine < min(others):
            reason = f"its last field {quote_cell(fields[-1].strip())} has {mine} decimals where the rows before have at least {min(others)}"
    if reason is None:
        return n_drop
    row = len(df) - n_drop
    warnings.warn(
        f"{path}: the file ends inside row {row} (no newline after it, and {reason}): a file that was cut off; "
        "dropped 1 row",
        DataWarning,
        stacklevel=4,
    )
    return n_drop + 1


def first_column(df: pd.DataFrame, names, path: Path, what: str) -> str:
    """The first of ``names`` that is a column of ``df``; error naming them all if none is."""
    for name in names:
        if name in df.columns:
            return name
    raise GazeassistError(
        f"no {what} column: expected one of {list(names)}; columns present: {list(df.columns)}", file=path, column=names[0]
    )


def to_float(df: pd.DataFrame, column: str) -> tuple[np.ndarray, np.ndarray]:
    """A column as float64 and a mask of cells that held text which is not a number.

    Empty cells become NaN and are *not* flagged (vendors write empty cells for missing
    values, e.g. the second eye of a monocular Pupil gaze datum).
    """
    raw = df[column]
    values = pd.to_numeric(raw, errors="coerce").to_numpy(dtype=np.float64)
    bad_text = np.isnan(values) & raw.notna().to_numpy()
    if raw.dtype == object:
        bad_text &= raw.astype(str).str.strip().ne("").to_numpy()
    return values, bad_text


class RowFilter:
    """Collects rows to skip, with the reason for the first one, and warns once.

    Readers call :meth:`flag` for each check; :meth:`finish` returns the keep mask and
    issues a single :class:`DataWarning` such as ``"file: skipped 3 of 2054 rows (first:
    row 17, column 'confidence': not a number 'abc')"``. Row numbers are 1-based data rows
    (header excluded), matching :class:`GazeassistError`.
    """

    def __init__(self, n_rows: int, path: Path, row_numbers: np.ndarray | None = None) -> None:
        self.n = int(n_rows)
        self.path = Path(path)
        self.rows = np.arange(1, self.n + 1) if row_numbers is None else np.asarray(row_numbers)
        self.skip = np.zeros(self.n, dtype=bool)
        self.reasons: list[tuple[int, str, str]] = []  # (row index, column, reason)

    def flag(self, mask: np.ndarray, column: str, reason: str) -> None:
        mask = np.asarray(mask, dtype=bool) & ~self.skip
        if mask.any():
            i = int(np.flatnonzero(mask)[0])
            self.reasons.append((i, column, reason))
            self.skip |= mask

    def flag_text(self, df: pd.DataFrame, column: str, bad_text: np.ndarray) -> None:
        """Flag cells of ``column`` that held text which is not a number (quoted in the reason)."""
        fresh = np.asarray(bad_text, dtype=bool) & ~self.skip
        if fresh.any():
            i = int(np.flatnonzero(fresh)[0])
            self.flag(fresh, column, f"not a number {quote_cell(df[column].iloc[i])}")

    def number(self, df: pd.DataFrame, column: str, missing: str | None = "missing value") -> np.ndarray:
        """``column`` as float64, flagging cells of text that is not a number and, unless
        ``missing`` is ``None``, empty or non-finite cells (with ``missing`` as the reason)."""
        values, bad_text = to_float(df, column)
        self.flag_text(df, column, bad_text)
        if missing is not None:
            self.flag(~np.isfinite(values), column, missing)
        return values

    def finish(self, what: str = "rows") -> np.ndarray:
        """The mask of rows kept; warns with the count and the first skipped row's reason."""
        if self.skip.all() and self.n > 0:
            i, column, reason = min(self.reasons)
            raise GazeassistError(f"no usable {what}: all {self.n} rows skipped ({reason})", file=self.path, row=int(self.rows[i]), column=column)
        if self.skip.any():
            i, column, reason = min(self.reasons)
            warnings.warn(
                f"{self.path}: skipped {int(self.skip.sum())} of {self.n} {what} "
                f"(first: row {int(self.rows[i])}, column '{column}': {reason})",
                DataWarning,
                stacklevel=3,
            )
        return ~self.skip


def sort_dedupe(t: np.ndarray, confidence: np.ndarray, path: Path, what: str = "gaze samples", *, warn_unsorted: bool = True) -> np.ndarray:
    """Index that sorts by time and resolves duplicate timestamps (keeping the most confident).

    Vendor streams occasionally hold two data for one instant (e.g. a monocular and a
    binocular Pupil gaze datum); canonical gaze needs strictly increasing times. Every
    dropped duplicate and any reordering is counted in a :class:`DataWarning`;
    ``warn_unsorted=False`` sorts without a warning where the format is unordered by design
    (Pupil Player's offline gaze mappings emit binocular matches late).
    """
    t = np.asarray(t, dtype=np.float64)
    n = len(t)
    unsorted = int(np.sum(np.diff(t) < 0)) if n > 1 else 0
    # Sort by time, and among equal times by descending confidence so the first is kept.
    order = np.lexsort((-np.nan_to_num(confidence, nan=-1.0), t))
    ts = t[order]
    keep = np.ones(n, dtype=bool)
    if n > 1:
        keep[1:] = ts[1:] != ts[:-1]
    n_dup = int((~keep).sum())
    if unsorted and warn_unsorted:
        warnings.warn(f"{path}: {unsorted} {what} were out of time order; sorted by timestamp", DataWarning, stacklevel=3)
    if n_dup:
        warnings.warn(
            f"{path}: {n_dup} {what} repeat an earlier timestamp; kept the most confident one of each",
            DataWarning,
            stacklevel=3,
        )
    return order[keep]


def lost_if_infinite(x: np.ndarray, y: np.ndarray, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Positions (pixels) with infinite ones turned into NaN (lost samples), counted in a :class:`DataWarning`.

    An infinite coordinate is no measurement; canonical gaze marks a lost sample with NaN
    (and its reader rejects infinities), so a converted recording must not carry them.
    """
    bad = np.isinf(x) | np.isinf(y)
    if bad.any():
        x, y = np.where(bad, np.nan, x), np.where(bad, np.nan, y)
        warnings.warn(f"{path}: {int(bad.sum())} gaze samples have an infinite position; kept as lost samples (NaN)", DataWarning, stacklevel=3)
    return x, y


def norm_to_pixels(norm_x: np.ndarray, norm_y: np.ndarray, width: int, height: int, *, origin: str) -> tuple[np.ndarray, np.ndarray]:
    """Normalised image coordinates to pixels (origin top-left, y down).

    ``origin="bottom-left"`` is Pupil's ``norm_pos`` (pixels = (x W, (1 - y) H));
    ``origin="top-left"`` is Tobii's ``gp``/``gaze2d`` (pixels = (x W, y H)).
    """
    x = np.asarray(norm_x, dtype=np.float64) * width
    if origin == "bottom-left":
        y = (1.0 - np.asarray(norm_y, dtype=np.float64)) * height
    elif origin == "top-left":
        y = np.asarray(norm_y, dtype=np.float64) * height
    else:
        raise ValueError(f"origin must be 'bottom-left' or 'top-left', got {origin!r}")
    return x, y
