"""The human-labelled Lund 2013 eye-movement data (Larsson et al. 2013; Andersson et al. 2017).

The data is GPL-3.0: it is read in place from the shared data folder and never copied
into the project. Layout (one MATLAB file per recording and coder)::

    lund2013/img/UH21_img_Rome_labelled_MN.mat      static images
    lund2013/dots/UH21_trial1_labelled_RA.mat       moving dots (pursuit)
    lund2013/video/UL23_video_triple_jump_...       videos (absent in our copy)
    lund2013/fixed/UH29_img_Europe_labelled_FIX_MN.mat   Zemblys (2018) correction

Each file holds a struct ``ETdata``: ``sampFreq`` (Hz), ``viewDist`` (m), ``screenDim``
(m), ``screenRes`` (px) and ``pos`` with columns timestamp (µs), pupil width, pupil
height, x (px), y (px), label (1 fixation, 2 saccade, 3 PSO, 4 pursuit, 5 blink,
6 undefined).

Choices made here, and why:

- Sample times are ``index / sampFreq`` for every file: the ``dots`` files have NaN
  timestamps, and one clock for all files keeps velocities comparable.
- ``x = y = 0`` marks a lost sample; it becomes NaN position with confidence 0 (kept,
  never dropped, and counted in a :class:`DataWarning`). All other samples get
  confidence 1. Positions slightly off-screen are real gaze and are kept.
- The screen is a pinhole camera (:meth:`CameraModel.from_screen`), so the data runs
  through the same ray-based detectors as head-mounted recordings.
- Two recordings of the pair (``_MN``, ``_RA``) sometimes differ in length by a sample or
  two at the end (the gaze agrees sample for sample over the common part); the pair is
  cut to the common length, with a warning that counts the samples left out.
- The paper's numbers use the original MN file of UH29 Europe; the corrected one in
  ``fixed/`` is used only when asked for (``use_fixed=True``).
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gazeassist.base.camera import CameraModel
from gazeassist.base.data_dir import DATA_ENV, shared_data_dir  # noqa: F401  (re-exported: io.lund was their home)
from gazeassist.base.errors import DataWarning, GazeassistError
from gazeassist.base.types import GazeSamples

#: Human label codes in ``ETdata.pos[:, 5]`` -> our event names.
LUND_LABELS: dict[int, str] = {1: "fixation", 2: "saccade", 3: "pso", 4: "pursuit", 5: "blink", 6: "undefined"}
#: Stimulus types, in the order they are reported.
STIMULI = ("img", "dots", "video")
#: The two human coders (Marcus Nyström, Richard Andersson).
CODERS = ("MN", "RA")

_NAME = re.compile(r"^(?P<subject>[A-Za-z]+\d+)_(?P<trial>.+?)_labelled(?P<fixed>_FIX)?_(?P<coder>[A-Za-z]+)$")
_FOLDER_STIMULUS = {"img": "img", "images": "img", "image": "img", "dots": "dots", "video": "video", "videos": "video"}


def lund_data_dir() -> Path:
    """The Lund 2013 folder inside :func:`shared_data_dir` (may not exist)."""
    return shared_data_dir() / "lund2013"


@dataclass(frozen=True)
class LundFile:
    """One labelled file: one recording as one coder labelled it.

    Attributes
    ----------
    path: the ``.mat`` file.
    recording: recording key shared by both coders' files, e.g. ``UH21_img_Rome``.
    subject: participant code, e.g. ``UH21``.
    stimulus: ``img``, ``dots`` or ``video``.
    coder: ``MN`` or ``RA``.
    fixed: True for the Zemblys (2018) corrected file.
    gaze: the samples (times ``index / sampling_rate_hz``, s; positions, screen px).
    camera: the screen as a pinhole camera.
    labels: (n,) str, the coder's label per sample (:data:`LUND_LABELS` names).
    sampling_rate_hz: ``ETdata.sampFreq``.
    """

    path: Path
    recording: str
    subject: str
    stimulus: str
    coder: str
    fixed: bool
    gaze: GazeSamples
    camera: CameraModel
    labels: np.ndarray
    sampling_rate_hz: float

    def __len__(self) -> int:
        return len(self.gaze)


@dataclass(frozen=True)
class LundRecording:
    """One recording with the labels of every coder who labelled it, cut to a common length.

    Attributes
    ----------
    recording, subject, stimulus: as in :class:`LundFile`.
    gaze: the samples (shared by all coders).
    camera: the screen as a pinhole camera.
    labels: coder -> (n,) str labels, one per gaze sample.
    files: coder -> the file the labels came from.
    sampling_rate_hz: samples per second.
    """

    recording: str
    subject: str
    stimulus: str
    gaze: GazeSamples
    camera: CameraModel
    labels: dict[str, np.ndarray]
    files: dict[str, Path] = field(default_factory=dict)
    sampling_rate_hz: float = 500.0

    def __len__(self) -> int:
        return len(self.gaze)

    @property
    def coders(self) -> tuple[str, ...]:
        return tuple(self.labels)


# ---------------------------------------------------------------------------- one file
def _field(et, name: str, path: Path):
    try:
        return getattr(et, name)
    except AttributeError:
        raise GazeassistError(f"ETdata has no field '{name}'; fields: {list(getattr(et, '_fieldnames', []))}", file=path, column=name) from None


def _floats(value, name: str, path: Path) -> np.ndarray:
    """An ETdata field as a float array; text or a struct is a user error naming the field."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise GazeassistError(f"ETdata.{name} must be numeric, got {type(value).__name__} {str(value)[:40]!r}", file=path, column=name) from None


def _positive(value, name: str, path: Path, size: int) -> np.ndarray:
    arr = _floats(value, name, path).ravel()
    if arr.size != size or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise GazeassistError(f"ETdata.{name} must be {size} positive number(s), got {arr.tolist()}", file=path, column=name)
    return arr


def parse_lund_name(path: str | Path) -> dict[str, object]:
    """Split a Lund file name into ``subject, trial, recording, stimulus, coder, fixed``.

    ``UH21_img_Rome_labelled_MN.mat`` -> subject ``UH21``, recording ``UH21_img_Rome``,
    stimulus ``img``, coder ``MN``. The stimulus comes from the name (``img_``, ``trial``,
    ``video_``), else from the folder name.
    """
    path = Path(path)
    m = _NAME.match(path.stem)
    if not m:
        raise GazeassistError("not a Lund 2013 file name (expected <subject>_<trial>_labelled_<coder>.mat)", file=path)
    trial = m["trial"]
    if trial.startswith("img"):
        stimulus = "img"
    elif trial.startswith("trial"):
        stimulus = "dots"
    elif trial.startswith("video"):
        stimulus = "video"
    else:
        stimulus = _FOLDER_STIMULUS.get(path.parent.name.lower())
        if stimulus is None:
            raise GazeassistError(f"cannot tell the stimulus type of trial '{trial}'", file=path)
    return {
        "subject": m["subject"],
        "trial": trial,
        "recording": f"{m['subject']}_{trial}",
        "stimulus": stimulus,
        "coder": m["coder"].upper(),
        "fixed": m["fixed"] is not None,
    }


def read_lund_file(path: str | Path) -> LundFile:
    """Read one Lund 2013 ``.mat`` file.

    Parameters
    ----------
    path: a ``*_labelled_<coder>.mat`` file.

    Returns
    -------
    LundFile: gaze (lost samples ``x = y = 0`` -> NaN, confidence 0), screen camera and
    the coder's labels.

    Raises
    ------
    GazeassistError: unreadable file, missing ``ETdata`` fields, bad geometry, or a label
        code outside 1..6 (naming the row).
    """
    from scipy.io import loadmat  # scipy.io is slow to import; only the Lund tools need it

    path = Path(path)
    if not path.exists():
        raise GazeassistError("file not found", file=path)
    meta = parse_lund_name(path)
    try:
        mat = loadmat(path, squeeze_me=True, struct_as_record=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError ... for junk
        raise GazeassistError(f"cannot read as a MATLAB file: {exc}", file=path) from None
    if "ETdata" not in mat:
        raise GazeassistError(f"no 'ETdata' struct; variables: {[k for k in mat if not k.startswith('__')]}", file=path)
    et = mat["ETdata"]
    rate_hz = float(_positive(_field(et, "sampFreq", path), "sampFreq", path, 1)[0])
    view_m = float(_positive(_field(et, "viewDist", path), "viewDist", path, 1)[0])
    screen_m = _positive(_field(et, "screenDim", path), "screenDim", path, 2)
    screen_px = _positive(_field(et, "screenRes", path), "screenRes", path, 2)
    pos = _floats(_field(et, "pos", path), "pos", path)
    if pos.ndim != 2 or pos.shape[1] < 6 or pos.shape[0] == 0:
        raise GazeassistError(f"ETdata.pos must be an (n, 6) array with n > 0, got shape {pos.shape}", file=path, column="pos")
    camera = CameraModel.from_screen(int(screen_px[0]), int(screen_px[1]), float(screen_m[0]), float(screen_m[1]), view_m)

    codes = pos[:, 5]
    known = np.isin(codes, list(LUND_LABELS))
    if not known.all():
        i = int(np.flatnonzero(~known)[0])
        raise GazeassistError(
            f"label code {codes[i]:g} is not one of {sorted(LUND_LABELS)} ({int((~known).sum())} such rows)",
            file=path, row=i + 1, column="pos[:, 5] (label)",
        )
    lookup = np.array([""] + [LUND_LABELS[k] for k in range(1, 7)], dtype=object)
    labels = lookup[codes.astype(np.int64)].astype(str)

    x = pos[:, 3].copy()
    y = pos[:, 4].copy()
    lost = ((x == 0) & (y == 0)) | ~np.isfinite(x) | ~np.isfinite(y)
    x[lost] = np.nan
    y[lost] = np.nan
    if lost.any():
        warnings.warn(f"{path}: {int(lost.sum())} of {len(x)} samples lost (x = y = 0); kept as lost samples", DataWarning, stacklevel=2)
    t = np.arange(len(x), dtype=np.float64) / rate_hz
    confidence = np.where(lost, 0.0, 1.0)
    extra = {"pupil_w": pos[:, 1].copy(), "pupil_h": pos[:, 2].copy(), "timestamp_us": pos[:, 0].copy()}
    gaze = GazeSamples(t, x, y, confidence, extra)
    return LundFile(
        path=path,
        recording=str(meta["recording"]),
        subject=str(meta["subject"]),
        stimulus=str(meta["stimulus"]),
        coder=str(meta["coder"]),
        fixed=bool(meta["fixed"]),
        gaze=gaze,
        camera=camera,
        labels=labels,
        sampling_rate_hz=rate_hz,
    )


# ---------------------------------------------------------------------------- a folder
def find_lund_files(folder: str | Path, *, use_fixed: bool = False) -> list[Path]:
    """The labelled ``.mat`` files under ``folder`` (any depth), sorted.

    Files in ``fixed/`` (the Zemblys 2018 correction) replace their originals when
    ``use_fixed`` is True and are skipped otherwise.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise GazeassistError("Lund 2013 data folder not found (set GAZEASSIST_DATA or pass the folder)", file=folder)
    files = sorted(p for p in folder.rglob("*.mat") if _NAME.match(p.stem))
    originals = [p for p in files if not _NAME.match(p.stem)["fixed"]]
    fixed = [p for p in files if _NAME.match(p.stem)["fixed"]]
    if not use_fixed:
        return originals
    replaced = {(parse_lund_name(p)["recording"], parse_lund_name(p)["coder"]): p for p in fixed}
    out = []
    for p in originals:
        meta = parse_lund_name(p)
        out.append(replaced.get((meta["recording"], meta["coder"]), p))
    return out


def pair_recordings(files: list[LundFile]) -> list[LundRecording]:
    """Group coders' files of the same recording into :class:`LundRecording` objects.

    The pair is cut to the shortest file (a warning counts the samples left out); the
    gaze of the files must agree over the common part, else it is an error (the files
    would not be the same recording).
    """
    groups: dict[str, list[LundFile]] = {}
    for f in files:
        groups.setdefault(f.recording, []).append(f)
    out = []
    for key in sorted(groups, key=lambda k: (STIMULI.index(groups[k][0].stimulus), k)):
        group = sorted(groups[key], key=lambda f: (CODERS.index(f.coder) if f.coder in CODERS else len(CODERS), f.coder))
        coders = [f.coder for f in group]
        if len(set(coders)) != len(coders):
            raise GazeassistError(f"recording {key} has several files for one coder: {[str(f.path) for f in group]}", file=group[0].path)
        n = min(len(f) for f in group)
        first = group[0]
        for other in group[1:]:
            a, b = first.gaze.xy_px[:n], other.gaze.xy_px[:n]
            same = (a == b) | (np.isnan(a) & np.isnan(b))
            if not same.all():
                i = int(np.flatnonzero(~same.all(axis=1))[0])
                raise GazeassistError(
                    f"gaze differs from {first.path.name} at sample {i + 1}: not the same recording", file=other.path, row=i + 1, column="pos[:, 3:5] (x, y)"
                )
            if other.camera.to_dict() != first.camera.to_dict() or other.sampling_rate_hz != first.sampling_rate_hz:
                raise GazeassistError(f"screen geometry or sampling rate differs from {first.path.name}", file=other.path)
        cut = {f.coder: len(f) - n for f in group if len(f) > n}
        if cut:
            warnings.warn(
                f"recording {key}: coders' files differ in length ({', '.join(f'{f.coder} {len(f)}' for f in group)}); "
                f"using the common {n} samples, leaving out {sum(cut.values())} trailing sample(s) ({cut})",
                DataWarning, stacklevel=2,
            )
        out.append(
            LundRecording(
                recording=key,
                subject=first.subject,
                stimulus=first.stimulus,
                gaze=first.gaze.slice(slice(0, n)),
                camera=first.camera,
                labels={f.coder: f.labels[:n] for f in group},
                files={f.coder: f.path for f in group},
                sampling_rate_hz=first.sampling_rate_hz,
            )
        )
    return out


def read_lund(folder: str | Path | None = None, *, use_fixed: bool = False, require_coders: tuple[str, ...] = CODERS) -> list[LundRecording]:
    """Read every labelled recording under a Lund 2013 folder.

    Parameters
    ----------
    folder: the ``lund2013`` folder (default :func:`lund_data_dir`).
    use_fixed: use the Zemblys (2018) corrected files in place of their originals.
    require_coders: keep only recordings labelled by all these coders (the paper's
        comparison needs both MN and RA); recordings left out are counted in a warning.

    Returns
    -------
    list of LundRecording, ordered by stimulus type (img, dots, video) then name.
    """
    folder = lund_data_dir() if folder is None else Path(folder)
    paths = find_lund_files(folder, use_fixed=use_fixed)
    if not paths:
        raise GazeassistError("no Lund 2013 files (*_labelled_<coder>.mat) in this folder", file=folder)
    with warnings.catch_warnings():
        # Lost samples are counted once per recording below, not once per coder's file.
        warnings.simplefilter("ignore", DataWarning)
        files = [read_lund_file(p) for p in paths]
    recordings = pair_recordings(files)
    kept = [r for r in recordings if all(c in r.labels for c in require_coders)]
    if len(kept) < len(recordings):
        kept_names = {r.recording for r in kept}
        left = [r.recording for r in recordings if r.recording not in kept_names]
        warnings.warn(f"{folder}: {len(left)} recording(s) lack a coder of {list(require_coders)} and are left out: {left}", DataWarning, stacklevel=2)
    n_lost = sum(int(r.gaze.lost.sum()) for r in kept)
    if n_lost:
        n_all = sum(len(r) for r in kept)
        warnings.warn(f"{folder}: {n_lost} of {n_all} samples lost (x = y = 0); kept as lost samples (NaN, confidence 0)", DataWarning, stacklevel=2)
    return kept
