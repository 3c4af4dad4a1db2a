"""Fuzzing the vendor readers: arbitrary cells, lines and bytes in real files.

Each property writes a real file (a folder per example, since hypothesis reruns a test
body many times and pytest's ``tmp_path`` is one folder per test) and asserts that the
reader either returns gaze or raises :class:`GazeassistError`; any other exception is a
crash a user would see as a traceback. Warnings are expected (bad rows are counted).
"""

from __future__ import annotations

import gzip
import json
import tempfile
import warnings
from pathlib import Path

import msgpack
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gazeassist.base import GazeassistError
from gazeassist.base.camera import CameraModel
from gazeassist.io.neon import read_neon_gaze_csv
from gazeassist.io.pupil_export import read_pupil_gaze_csv
from gazeassist.io.pupil_recording import read_pupil_recording
from gazeassist.io.tobii import read_tobii_g2, read_tobii_g3

FUZZ = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Cell contents a hostile or broken exporter could write: numbers of every size, text,
#: NaN/inf spellings, quotes, separators and line breaks.
CELL = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.sampled_from(["", "nan", "inf", "-inf", "NaN", "1e400", "True", "abc", "\ufeff1", '"', ",", "\r", "0x10", " 1 "]),
    st.text(max_size=8),
)
#: JSON values for Tobii fields: anything JSON can hold, including huge integers.
JSON_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(min_value=-(10**400), max_value=10**400), st.floats(), st.text(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=8,
)


def _reads_or_raises_gazeassist_error(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            rec = fn(*args, **kwargs)
        except GazeassistError:
            return None
    return rec


def _csv(header: list[str], rows: list[list[str]], *, bom: bool, crlf: bool) -> bytes:
    nl = "\r\n" if crlf else "\n"
    text = nl.join([",".join(header)] + [",".join(r) for r in rows]) + nl
    return (("\ufeff" if bom else "") + text).encode("utf-8", errors="surrogatepass")


PUPIL_HEADER = ["gaze_timestamp", "world_index", "confidence", "norm_pos_x", "norm_pos_y", "base_data", "gaze_point_3d_x"]


@FUZZ
@given(rows=st.lists(st.lists(CELL, min_size=7, max_size=7), max_size=6), bom=st.booleans(), crlf=st.booleans())
def test_pupil_export_gaze_csv_never_crashes(rows, bom, crlf):
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "gaze_positions.csv"
        f.write_bytes(_csv(PUPIL_HEADER, rows, bom=bom, crlf=crlf))
        g = _reads_or_raises_gazeassist_error(read_pupil_gaze_csv, f, (1280, 720))
        if g is not None:
            assert np.all(np.diff(g.timestamp_s) > 0) and np.all(np.isfinite(g.timestamp_s))
            assert np.all((g.confidence >= 0) & (g.confidence <= 1))


NEON_HEADER = ["section id", "recording id", "timestamp [ns]", "gaze x [px]", "gaze y [px]", "worn", "fixation id", "azimuth [deg]"]


@FUZZ
@given(rows=st.lists(st.lists(CELL, min_size=8, max_size=8), max_size=6), bom=st.booleans(), crlf=st.booleans())
def test_neon_gaze_csv_never_crashes(rows, bom, crlf):
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "gaze.csv"
        f.write_bytes(_csv(NEON_HEADER, rows, bom=bom, crlf=crlf))
        out = _reads_or_raises_gazeassist_error(read_neon_gaze_csv, f)
        if out is not None:
            g, _ = out
            assert np.all(np.diff(g.timestamp_s) > 0) and np.all(np.isfinite(g.timestamp_s))


def _tobii_lines(objs, garbage: bytes) -> bytes:
    return ("\n".join(json.dumps(o) for o in objs) + "\n").encode() + garbage


G2_LINE = st.fixed_dictionaries(
    {"ts": JSON_VALUE, "s": st.one_of(st.just(0), JSON_VALUE), "gidx": st.one_of(st.integers(0, 5), JSON_VALUE)},
    optional={"gp": JSON_VALUE, "gp3": JSON_VALUE, "eye": st.sampled_from(["left", "right", 3]), "pd": JSON_VALUE, "pc": JSON_VALUE, "gd": JSON_VALUE, "pts": JSON_VALUE},
)


@FUZZ
@given(objs=st.lists(st.one_of(G2_LINE, JSON_VALUE), max_size=8), garbage=st.binary(max_size=16), gz=st.booleans(), cut=st.integers(0, 64))
def test_tobii_g2_livedata_never_crashes(objs, garbage, gz, cut):
    with tempfile.TemporaryDirectory() as d:
        raw = _tobii_lines(objs, garbage)
        f = Path(d) / ("livedata.json.gz" if gz else "livedata.json")
        data = gzip.compress(raw) if gz else raw
        f.write_bytes(data[: max(0, len(data) - cut)])  # cut off mid-stream (corrupt gzip tail)
        rec = _reads_or_raises_gazeassist_error(read_tobii_g2, f)
        if rec is not None:
            assert np.all(np.diff(rec.gaze.timestamp_s) > 0) and np.all(np.isfinite(rec.gaze.timestamp_s))


G3_LINE = st.fixed_dictionaries(
    {"type": st.one_of(st.just("gaze"), JSON_VALUE), "timestamp": JSON_VALUE},
    optional={
        "data": st.one_of(
            JSON_VALUE,
            st.fixed_dictionaries({}, optional={"gaze2d": JSON_VALUE, "gaze3d": JSON_VALUE, "eyeleft": JSON_VALUE, "eyeright": JSON_VALUE}),
        )
    },
)


@FUZZ
@given(objs=st.lists(st.one_of(G3_LINE, JSON_VALUE), max_size=8), garbage=st.binary(max_size=16), gz=st.booleans(), cut=st.integers(0, 64), bom=st.booleans())
def test_tobii_g3_gazedata_never_crashes(objs, garbage, gz, cut, bom):
    with tempfile.TemporaryDirectory() as d:
        raw = ("\ufeff".encode() if bom else b"") + _tobii_lines(objs, garbage)
        f = Path(d) / ("gazedata.gz" if gz else "gazedata")
        data = gzip.compress(raw) if gz else raw
        f.write_bytes(data[: max(0, len(data) - cut)])
        rec = _reads_or_raises_gazeassist_error(read_tobii_g3, f)
        if rec is not None:
            assert np.all(np.diff(rec.gaze.timestamp_s) > 0) and np.all(np.isfinite(rec.gaze.timestamp_s))


MSGPACK_VALUE = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-(2**63), 2**64 - 1), st.floats(), st.text(max_size=5), st.binary(max_size=5)),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)),
    max_leaves=8,
)
GAZE_DATUM = st.fixed_dictionaries(
    {},
    optional={
        "timestamp": st.one_of(st.floats(0, 1e4), MSGPACK_VALUE),
        "norm_pos": st.one_of(st.lists(st.floats(), min_size=2, max_size=2), MSGPACK_VALUE),
        "confidence": st.one_of(st.floats(0, 1), MSGPACK_VALUE),
        "gaze_point_3d": MSGPACK_VALUE,
        "eye_centers_3d": MSGPACK_VALUE,
        "eye_center_3d": MSGPACK_VALUE,
    },
)
PUPIL_DATUM = st.fixed_dictionaries(
    {}, optional={"timestamp": st.one_of(st.floats(0, 1e4), MSGPACK_VALUE), "norm_pos": MSGPACK_VALUE, "circle_3d": MSGPACK_VALUE, "id": MSGPACK_VALUE, "diameter": MSGPACK_VALUE}
)
FIX_DATUM = st.fixed_dictionaries(
    {}, optional={"timestamp": MSGPACK_VALUE, "duration": MSGPACK_VALUE, "norm_pos": MSGPACK_VALUE, "dispersion": MSGPACK_VALUE, "confidence": MSGPACK_VALUE, "id": MSGPACK_VALUE}
)


def _pldata(topic: str, datums, cut: int, garbage: bytes) -> bytes:
    raw = b"".join(msgpack.packb((topic, msgpack.packb(d, use_bin_type=True)), use_bin_type=True) for d in datums) + garbage
    return raw[: max(0, len(raw) - cut)]


@FUZZ
@given(
    gaze=st.lists(GAZE_DATUM, min_size=1, max_size=6),
    pupil=st.lists(PUPIL_DATUM, max_size=4),
    fixations=st.lists(FIX_DATUM, max_size=4),
    garbage=st.binary(max_size=24),
    cut=st.integers(0, 24),
    n_ts=st.integers(0, 7),
    world_ts=st.binary(max_size=24),
)
def test_pupil_recording_pldata_never_crashes(gaze, pupil, fixations, garbage, cut, n_ts, world_ts):
    with tempfile.TemporaryDirectory() as d:
        folder = Path(d)
        (folder / "info.player.json").write_text(json.dumps({"meta_version": "2.3"}))
        (folder / "gaze.pldata").write_bytes(_pldata("gaze.3d.01.", gaze, cut, garbage))
        np.save(folder / "gaze_timestamps.npy", np.arange(n_ts, dtype=float))
        (folder / "pupil.pldata").write_bytes(_pldata("pupil.0.3d", pupil, 0, b""))
        (folder / "offline_data").mkdir()
        (folder / "offline_data" / "fixations.pldata").write_bytes(_pldata("fixations", fixations, 0, b""))
        (folder / "world_timestamps.npy").write_bytes(world_ts)  # often not a .npy at all
        cam = CameraModel.pinhole(1280, 720, 800.0)
        rec = _reads_or_raises_gazeassist_error(read_pupil_recording, folder, camera=cam)
        if rec is not None:
            assert np.all(np.diff(rec.gaze.timestamp_s) > 0) and np.all(np.isfinite(rec.gaze.timestamp_s))
