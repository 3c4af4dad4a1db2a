"""Post-processing shared by every detector: from raw sample labels to fixations.

A detector labels each sample ``fixation``, ``saccade`` or ``noise`` (lost, low
confidence, or no velocity). These rules then turn runs of labels into fixations:

1. **Noise.** Lost samples and samples below ``min_confidence`` are noise; they never
   contribute a position, and no velocity or dispersion is computed across them.
2. **Saccade holes (ABA).** A fixation run no longer than ``max_hole_s`` that directly
   follows a saccade is part of that saccade (a velocity dip inside a saccade).
3. **Blink edges.** A saccade run that touches lost data is noise: the tracker's last and
   first samples around a blink or loss are wild, not saccades (human coders label them
   blink). "Lost data" is a noise run or a time step longer than one sample period plus
   ``max_hole_s`` right before, inside or right after the run; single dropped rows (as in
   Pupil's interleaved binocular gaze) are not a loss.
4. **Merging fragments.** Two consecutive fixation runs become one fixation when what lies
   between them is only noise and at most ``max_hole_s`` of saccade samples (a noise
   spike), the time from the end of the first to the start of the second is at most
   ``max_gap_s``, and the mean gaze direction over the last ``merge_window_s`` of the first
   and the first ``merge_window_s`` of the second differ by at most ``merge_angle_deg``.
   Absorbed saccade samples become fixation samples; noise samples stay noise (they carry
   no position) but lie inside the fixation's interval. So a fixation never spans a gap
   (blink, tracking loss, dropped frames) longer than ``max_gap_s``.
5. **Maximum duration.** A fixation is cut as soon as it would last longer than
   ``max_duration_s`` (greedy, as ibmmpy): the first sample beyond starts a new fixation.
   Cutting greedily keeps the streaming delay bounded.
6. **Minimum duration.** A fixation (or piece) shorter than ``min_duration_s`` is dropped;
   its samples become noise (neither fixation nor saccade: typically post-saccadic
   oscillation or an unstable stretch).

Durations of runs (rules 2, 4) count samples times the nominal sample period; durations of
fixations (5, 6) are ``end_s - start_s`` (timestamps of the first and last sample).

Smooth pursuit and VOR are fixations here: their velocity is low compared with saccades
and they keep one object on the fovea, which is what the labeling layer needs (the seed's
choice). Rule 5 keeps a long pursuit from smearing into one huge fixation.

Optionally (velocity detectors, batch per-sample events only), **post-saccadic
oscillations** are split off saccades: a saccade ends at the first velocity minimum after
its peak that is below ``pso_velocity_fraction`` of the peak; the rest of the saccade run
is labelled ``pso`` (:func:`label_pso`). This changes no fixation (PSO samples are
treated as saccade samples by every rule above), so streaming, which emits fixations only,
is unaffected.

Two drivers apply the same rules: :func:`postprocess` (vectorised over whole arrays, for
batch) and :class:`PostProcessStream` (one sample at a time, plain Python floats, emits a
fixation once it is closed). The rule predicates (:func:`hole_ok`, :func:`merge_ok`,
:func:`long_enough`, :func:`is_saccade_dip`) are single functions that both drivers call
on arrays and on floats respectively; tests feed the same data both ways and compare.
"""

from __future__ import annotations

import math
from bisect import bisect_left, bisect_right
from dataclasses import asdict, dataclass

import numpy as np

from gazeassist.base.errors import GazeassistError

#: Integer codes of the raw and final sample labels (PSO and PURSUIT only ever in final
#: labels: pursuit is a fixation for every rule here, see :mod:`gazeassist.events.mainseq`).
FIX, SAC, NOISE, PSO, PURSUIT = 0, 1, 2, 3, 4
EVENT_NAMES = np.array(["fixation", "saccade", "noise", "pso", "pursuit"])


@dataclass(frozen=True)
class PostProcessParams:
    """Parameters of the post-processing rules (see module doc). Units in names.

    Attributes
    ----------
    min_confidence : float
        Samples with confidence below this (0-1) are noise.
    max_gap_s : float
        Longest gap (noise, blink, missing rows) a fixation may span, seconds.
    max_hole_s : float
        Longest saccade blip inside a fixation, and longest fixation blip inside a saccade,
        that is treated as a hole and filled, seconds.
    merge_angle_deg : float
        Largest direction change between two fragments that are merged, degrees.
    merge_window_s : float
        Stretch at each fragment's end/start whose mean direction is compared, seconds.
    min_duration_s : float
        Shortest fixation kept, seconds.
    max_duration_s : float
        Longest fixation; longer ones are cut, seconds.
    """

    min_confidence: float = 0.6
    max_gap_s: float = 0.075
    max_hole_s: float = 0.012
    merge_angle_deg: float = 0.75
    merge_window_s: float = 0.05
    min_duration_s: float = 0.1
    max_duration_s: float = 1.0

    def __post_init__(self) -> None:
        checks = {
            "min_confidence": 0.0 <= self.min_confidence <= 1.0,
            "max_gap_s": self.max_gap_s >= 0,
            "max_hole_s": self.max_hole_s >= 0,
            "merge_angle_deg": self.merge_angle_deg >= 0,
            "merge_window_s": self.merge_window_s > 0,
            "min_duration_s": self.min_duration_s >= 0,
            "max_duration_s": self.max_duration_s > 0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (ok and math.isfinite(value)):
                raise GazeassistError(f"invalid post-processing parameter {name}={value!r}", column=name)
        if self.max_duration_s < self.min_duration_s:
            raise GazeassistError(
                f"max_duration_s ({self.max_duration_s}) must be >= min_duration_s ({self.min_duration_s})",
                column="max_duration_s",
            )

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------- shared rules
def is_saccade_dip(n_samples, after_saccade, p: PostProcessParams, sample_period_s: float):
    """Rule 2: a fixation run of ``n_samples`` right after a saccade is part of it."""
    return after_saccade & (n_samples * sample_period_s <= p.max_hole_s)


def touches_loss(is_saccade, noise_or_jump_before, noise_or_jump_after):
    """Rule 3: a saccade run next to lost data is a blink edge (noise)."""
    return is_saccade & (noise_or_jump_before | noise_or_jump_after)


def hole_ok(n_saccade, gap_s, p: PostProcessParams, sample_period_s: float):
    """Rule 4, first half: what separates two fixation runs may be filled."""
    return (n_saccade * sample_period_s <= p.max_hole_s) & (gap_s <= p.max_gap_s)


def angle_deg(ax, ay, az, bx, by, bz, atan2=np.arctan2, sqrt=np.sqrt):
    """Angle between two (not necessarily unit) direction vectors, degrees."""
    cx = ay * bz - az * by
    cy = az * bx - ax * bz
    cz = ax * by - ay * bx
    return atan2(sqrt(cx * cx + cy * cy + cz * cz), ax * bx + ay * by + az * bz) * (180.0 / math.pi)


def merge_ok(angle_between_deg, p: PostProcessParams):
    """Rule 4, second half: the two fragments look at the same place."""
    return angle_between_deg <= p.merge_angle_deg


def long_enough(duration_s, p: PostProcessParams):
    """Rule 6: a fixation is kept."""
    return duration_s >= p.min_duration_s


# ---------------------------------------------------------------------------- batch
@dataclass(frozen=True)
class BatchFixations:
    """Fixations as row ranges of the input: ``[start_index, end_index)``, plus means."""

    start_index: np.ndarray
    end_index: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    x_px: np.ndarray
    y_px: np.ndarray


def postprocess(
    labels: np.ndarray,
    timestamp_s: np.ndarray,
    x_px: np.ndarray,
    y_px: np.ndarray,
    rays: np.ndarray,
    p: PostProcessParams,
    sample_period_s: float,
) -> tuple[np.ndarray, BatchFixations]:
    """Apply the rules to whole arrays (vectorised; loops only over over-long fixations).

    Parameters
    ----------
    labels : (n,) int
        Raw labels (``FIX``, ``SAC``, ``NOISE``); noise samples carry no position.
    timestamp_s : (n,) float
        Seconds, strictly increasing.
    x_px, y_px : (n,) float
        Gaze position used for the fixation means, pixels.
    rays : (n, 3) float
        Gaze rays used to compare fragment directions.
    p : PostProcessParams
    sample_period_s : float
        Nominal sample period, seconds (run durations count samples times this).

    Returns
    -------
    events : (n,) int8
        Final per-sample labels.
    fixations : BatchFixations
    """
    lab = np.asarray(labels, dtype=np.int8)
    t = np.asarray(timestamp_s, dtype=np.float64)
    n = len(lab)
    ints = np.zeros(0, dtype=np.int64)
    floats = np.zeros(0)
    empty = BatchFixations(ints, ints, floats, floats, floats, floats)
    if n == 0:
        return lab.copy(), empty

    # Runs of equal labels, also broken where the recording jumps in time.
    change = np.empty(n, dtype=bool)
    change[0] = True
    jump = np.zeros(n, dtype=bool)
    if n > 1:
        dt = np.diff(t)
        jump[1:] = dt > p.max_gap_s
        change[1:] = (lab[1:] != lab[:-1]) | jump[1:]
    start = np.flatnonzero(change)
    end = np.empty_like(start)
    end[:-1] = start[1:]
    end[-1] = n
    rl = lab[start].copy()
    cnt = end - start

    # Rule 2: short fixation runs right after a saccade join it.
    after_sac = np.zeros(len(start), dtype=bool)
    after_sac[1:] = (rl[:-1] == SAC) & ~jump[start[1:]]
    dip = (rl == FIX) & is_saccade_dip(cnt, after_sac, p, sample_period_s)
    rl[dip] = SAC

    # Rule 3: saccade runs touching lost data are blink edges. ``loss[i]``: a time step
    # longer than a sample plus max_hole_s ends at sample i (includes every jump).
    loss = np.zeros(n, dtype=bool)
    if n > 1:
        loss[1:] = (dt > sample_period_s + p.max_hole_s) | jump[1:]
    inside = np.add.reduceat(loss, start, dtype=np.int64) > 0  # at the run's first sample or within
    before = np.zeros(len(start), dtype=bool)
    before[1:] = rl[:-1] == NOISE
    before |= inside
    after = np.zeros(len(start), dtype=bool)
    after[:-1] = (rl[1:] == NOISE) | loss[start[1:]]
    rl[touches_loss(rl == SAC, before, after)] = NOISE

    events = np.repeat(rl, cnt)
    events[lab == NOISE] = NOISE
    # Positions and directions of a fixation come from the samples the classifier called
    # fixation (not from filled holes or blink edges inside it).
    pos_ok = lab == FIX
    fi = np.flatnonzero(rl == FIX)
    if len(fi) == 0:
        return events, empty

    # Rule 4: merge consecutive fixation runs. (Every sample of a fixation run is a raw
    # fixation sample, so its ray is finite.)
    fs, fe = start[fi], end[fi]
    if len(fi) > 1:
        sac_cnt = np.where(rl == SAC, cnt, 0)
        cs = np.concatenate([[0], np.cumsum(sac_cnt)])
        a, b = fi[:-1], fi[1:]
        n_sac = cs[b] - cs[a + 1]
        a_last = fe[:-1] - 1
        gap = t[fs[1:]] - t[a_last]
        k = np.maximum(np.searchsorted(t, t[a_last] - p.merge_window_s, side="left"), fs[:-1])
        j = np.minimum(np.searchsorted(t, t[fs[1:]] + p.merge_window_s, side="right"), fe[1:])
        tail = _segment_sums(rays, k, fe[:-1])
        head = _segment_sums(rays, fs[1:], j)
        ang = angle_deg(tail[:, 0], tail[:, 1], tail[:, 2], head[:, 0], head[:, 1], head[:, 2])
        merge = hole_ok(n_sac, gap, p, sample_period_s) & merge_ok(ang, p)
    else:
        merge = np.zeros(0, dtype=bool)
    first = np.concatenate([[True], ~merge])
    last = np.concatenate([~merge, [True]])
    gs, ge = fs[first], fe[last]

    # Rule 5: cut over-long fixations greedily.
    # "Too long" is written as last > first + max, the same expression the cut position
    # is searched with, so a cut always falls strictly inside the fixation.
    long = t[ge - 1] > t[gs] + p.max_duration_s
    if long.any():
        # Loop over the long fixations only; their pieces are merged back in time order.
        ps, pe = [], []
        for g in np.flatnonzero(long):
            s, e = int(gs[g]), int(ge[g])
            while t[e - 1] > t[s] + p.max_duration_s:
                cut = int(np.searchsorted(t, t[s] + p.max_duration_s, side="right"))
                ps.append(s)
                pe.append(cut)
                s = cut
            ps.append(s)
            pe.append(e)
        gs = np.concatenate([gs[~long], np.asarray(ps, dtype=np.int64)])
        ge = np.concatenate([ge[~long], np.asarray(pe, dtype=np.int64)])
        order = np.argsort(gs, kind="stable")
        gs, ge = gs[order], ge[order]

    # Rule 6: drop short fixations.
    dur = t[ge - 1] - t[gs]
    m = _segment_sums(pos_ok, gs, ge)
    # A piece made only of noise samples (possible when max_gap_s > max_duration_s) has
    # no position and is dropped like a short one.
    keep = long_enough(dur, p) & (m > 0)
    events[_covered(n, gs[keep], ge[keep]) & (events != NOISE)] = FIX
    if (~keep).any():
        events[_covered(n, gs[~keep], ge[~keep])] = NOISE

    gs, ge, m = gs[keep], ge[keep], m[keep]
    sx = _segment_sums(np.where(pos_ok, x_px, 0.0), gs, ge)
    sy = _segment_sums(np.where(pos_ok, y_px, 0.0), gs, ge)
    fix = BatchFixations(gs, ge, t[gs], t[ge - 1], sx / m, sy / m)
    return events, fix


def label_pso(events: np.ndarray, velocity_deg_s: np.ndarray, fraction: float) -> np.ndarray:
    """Split post-saccadic oscillations off saccade runs (see module doc); vectorised.

    Parameters
    ----------
    events : (n,) int final labels; saccade runs are examined.
    velocity_deg_s : (n,) velocity the saccades were found with (NaN allowed).
    fraction : a saccade's tail starts at the first sample after its peak where velocity
        has fallen below ``fraction * peak`` and starts rising again.

    Returns
    -------
    (n,) int labels with ``PSO`` for those tails.
    """
    out = events.copy()
    sac = np.flatnonzero(events == SAC)
    if len(sac) < 3:
        return out
    v = velocity_deg_s[sac]
    v = np.where(np.isfinite(v), v, 0.0)
    new = np.empty(len(sac), dtype=bool)
    new[0] = True
    new[1:] = np.diff(sac) != 1  # a new saccade run starts
    off = np.flatnonzero(new)
    length = np.diff(np.append(off, len(sac)))
    peak = np.maximum.reduceat(v, off)
    k = np.arange(len(sac))
    peak_rep = np.repeat(peak, length)
    run_end = np.repeat(off + length, length)
    big = len(sac) + 1
    ppos = np.repeat(np.minimum.reduceat(np.where(v == peak_rep, k, big), off), length)
    cand = np.zeros(len(sac), dtype=bool)
    cand[:-1] = (k[:-1] + 1 < run_end[:-1]) & (v[1:] > v[:-1]) & (k[:-1] > ppos[:-1]) & (v[:-1] < fraction * peak_rep[:-1])
    cut = np.minimum.reduceat(np.where(cand, k + 1, big), off)
    has = cut < big
    if has.any():
        tail = _covered(len(sac), cut[has], (off + length)[has])
        out[sac[tail]] = PSO
    return out


def _segment_sums(values: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Sums of ``values`` over ordered, non-overlapping, non-empty ``[start, end)`` rows.

    One ``np.add.reduceat`` pass (instead of cumulative sums over every sample).
    """
    m = len(starts)
    if m == 0:
        return np.zeros((0,) + values.shape[1:])
    idx = np.empty(2 * m, dtype=np.int64)
    idx[0::2] = starts
    idx[1::2] = ends
    if ends[-1] >= len(values):
        idx = idx[:-1]  # the last segment runs to the end
    dtype = np.int64 if values.dtype == bool else np.float64
    return np.add.reduceat(values, idx, axis=0, dtype=dtype)[0::2]


def _covered(n: int, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(n,) bool: inside one of the non-overlapping ``[start, end)`` intervals."""
    mark = np.zeros(n + 1, dtype=np.int8)
    mark[starts] += 1
    np.subtract.at(mark, ends, 1)
    return np.cumsum(mark[:-1], dtype=np.int8) > 0


# ---------------------------------------------------------------------------- streaming
class PostProcessStream:
    """The rules applied one labelled sample at a time (see module doc).

    :meth:`push` takes the samples in order, ``index`` counting from 0 with no holes, and
    returns the fixations closed by that sample as tuples ``(start_index, end_index,
    start_s, end_s, x_px, y_px)``; :meth:`flush` closes the last one. A fixation is
    returned at most about ``max(max_gap_s, max_hole_s) + merge_window_s`` after its last
    sample (``max_duration_s`` for one still running).
    """

    def __init__(self, p: PostProcessParams, sample_period_s: float) -> None:
        self.p = p
        self.period = float(sample_period_s)
        #: A time step longer than this is lost data for rule 3.
        self.loss_dt = self.period + p.max_hole_s
        # Cumulative sums C[i] over samples before i, kept from index ``base`` on.
        self.base = 0
        self.T: list[float] = []
        self.R: list[int] = []  # caller's row of each sample
        self.CX = [0.0]
        self.CY = [0.0]
        self.CN = [0.0]
        self.CRX = [0.0]
        self.CRY = [0.0]
        self.CRZ = [0.0]
        self.sx = self.sy = self.sn = self.srx = self.sry = self.srz = 0.0
        self.n = 0
        self.last_t = -math.inf
        self.last_label = None  # effective label of the last closed run
        # The open run.
        self.run_label = None
        self.run_start = 0
        self.run_n = 0
        self.run_after_sac = False
        self.run_after_loss = False
        self.r2 = "kept"  # fixation run: "pending" (may be a saccade dip), "kept", "dip"
        self.role = None  # kept fixation run: "pending" (merge undecided) or "C"
        # Fixation candidate C = [c0, c1) and what follows it (B).
        self.has_c = False
        self.c0 = self.c1 = 0
        self.tail = (0.0, 0.0, 0.0)  # direction sums over the tail window of C's last run
        self.b_nsac = 0

    # -- lookups by global sample index
    def _t(self, i: int) -> float:
        return self.T[i - self.base]

    def _c(self, arr: list, i: int) -> float:
        return arr[i - self.base]

    def push(self, index: int, t: float, label: int, x: float, y: float, rx: float, ry: float, rz: float, row: int | None = None) -> list:
        """Add sample ``index``; ``row`` is its row in the caller's data (default: ``index``),
        used for the returned ``start_index``/``end_index``."""
        out: list = []
        self.R.append(index if row is None else row)
        if label == FIX:
            self.sx += x
            self.sy += y
            self.sn += 1.0
            self.srx += rx
            self.sry += ry
            self.srz += rz
        self.T.append(t)
        self.CX.append(self.sx)
        self.CY.append(self.sy)
        self.CN.append(self.sn)
        self.CRX.append(self.srx)
        self.CRY.append(self.sry)
        self.CRZ.append(self.srz)
        self.n = index + 1
        dt = t - self.last_t
        jump = dt > self.p.max_gap_s
        loss = dt > self.loss_dt or jump
        self.last_t = t
        if self.run_label is None:
            self._open(label, index, jump, out)
            self.run_after_loss = self.run_after_loss or loss
        elif label != self.run_label or jump:
            self._close(index, out, label == NOISE or loss)
            self._open(label, index, jump, out)
            self.run_after_loss = self.run_after_loss or loss
        else:
            self.run_n += 1
            if loss:
                self.run_after_loss = True  # a loss inside the run
        self._advance(index, t, out)
        if index - self.base > 8192:
            self._trim()
        return out

    def gap(self, t: float) -> list:
        """No sample until at least ``t``: once that is a gap longer than ``max_gap_s``, the
        open run and C are closed now (a later sample could not join them anyway), so a
        fixation before a long loss comes out during the loss, not after it."""
        out: list = []
        if t - self.last_t > self.p.max_gap_s:
            if self.run_label is not None:
                self._close(self.n, out, True)
                self.run_label = None
            if self.has_c:
                self._finalize(out)
        return out

    def flush(self) -> list:
        out: list = []
        if self.run_label is not None:
            self._close(self.n, out, False)
            self.run_label = None
        if self.has_c:
            self._finalize(out)
        return out

    # -- run handling
    def _open(self, label: int, i: int, jump: bool, out: list) -> None:
        self.run_label = label
        self.run_start = i
        self.run_n = 1
        self.run_after_sac = self.last_label == SAC and not jump
        self.run_after_loss = self.last_label == NOISE or jump
        self.role = None
        if label == FIX:
            self.r2 = "pending" if self.run_after_sac else "kept"
            if self.r2 == "kept":
                self._start_fix_run(out)

    def _start_fix_run(self, out: list) -> None:
        """A fixation run is known to be a fixation run: start C or wait for the merge test."""
        if not self.has_c:
            self.has_c = True
            self.c0 = self.run_start
            self.c1 = self.run_start + 1
            self.b_nsac = 0
            self.role = "C"
        else:
            self.role = "pending"

    def _advance(self, i: int, t: float, out: list) -> None:
        p = self.p
        lab = self.run_label
        if lab == FIX and self.r2 == "pending":
            if not is_saccade_dip(self.run_n, True, p, self.period):
                self.r2 = "kept"
                self._start_fix_run(out)
            else:
                return
        if lab == FIX and self.r2 == "kept":
            if self.role == "C":
                self.c1 = i + 1
                self._cut(out)
            elif self.role == "pending":
                t0 = self._t(self.run_start)
                if t > t0 + p.merge_window_s:
                    j = bisect_right(self.T, t0 + p.merge_window_s, self.run_start - self.base) + self.base
                    self._decide(j, i + 1, out)
            return
        if self.has_c:
            # Saccade or noise after C: once no later fixation run could merge, close C.
            # (An open saccade run is not counted yet: it may still turn out a blink edge.)
            n_sac = self.b_nsac
            if n_sac * self.period > p.max_hole_s or t - self._t(self.c1 - 1) >= p.max_gap_s:
                self._finalize(out)

    def _close(self, end: int, out: list, loss_after: bool) -> None:
        """The open run ends just before sample ``end``; ``loss_after``: noise or a jump follows."""
        lab = self.run_label
        eff = lab
        if lab == FIX and self.r2 == "pending":
            eff = SAC  # rule 2: a dip inside a saccade
        self.last_label = eff
        if eff == SAC and touches_loss(True, self.run_after_loss, loss_after):
            eff = NOISE  # rule 3: a blink edge
        if eff == FIX:
            if self.role == "pending":
                self._decide(end, end, out)
            # Tail window of this run for the next merge test.
            tl = self._t(end - 1) - self.p.merge_window_s
            k = max(bisect_left(self.T, tl, max(self.run_start - self.base, 0)) + self.base, self.run_start)
            self.tail = (
                self._c(self.CRX, end) - self._c(self.CRX, k),
                self._c(self.CRY, end) - self._c(self.CRY, k),
                self._c(self.CRZ, end) - self._c(self.CRZ, k),
            )
        elif eff == SAC and self.has_c:
            self.b_nsac += self.run_n
            if self.b_nsac * self.period > self.p.max_hole_s:
                self._finalize(out)

    def _decide(self, j: int, c1: int, out: list) -> None:
        """Merge test for the open fixation run against C (head window ``[run_start, j)``)."""
        p = self.p
        s = self.run_start
        gap = self._t(s) - self._t(self.c1 - 1)
        ok = bool(hole_ok(self.b_nsac, gap, p, self.period))
        if ok:
            hx = self._c(self.CRX, j) - self._c(self.CRX, s)
            hy = self._c(self.CRY, j) - self._c(self.CRY, s)
            hz = self._c(self.CRZ, j) - self._c(self.CRZ, s)
            tx, ty, tz = self.tail
            ok = bool(merge_ok(angle_deg(tx, ty, tz, hx, hy, hz, math.atan2, math.sqrt), p))
        if not ok:
            self._finalize(out)
            self.has_c = True
            self.c0 = s
        self.c1 = c1
        self.b_nsac = 0
        self.role = "C"
        self._cut(out)

    def _cut(self, out: list) -> None:
        """Rule 4: emit pieces while C lasts longer than ``max_duration_s``."""
        p = self.p
        while self._t(self.c1 - 1) > self._t(self.c0) + p.max_duration_s:
            cut = bisect_right(self.T, self._t(self.c0) + p.max_duration_s, self.c0 - self.base) + self.base
            self._emit(self.c0, cut, out)
            self.c0 = cut

    def _finalize(self, out: list) -> None:
        if self.has_c:
            self._emit(self.c0, self.c1, out)
            self.has_c = False
        self.b_nsac = 0

    def _emit(self, s: int, e: int, out: list) -> None:
        ts, te = self._t(s), self._t(e - 1)
        if not long_enough(te - ts, self.p):
            return
        m = self._c(self.CN, e) - self._c(self.CN, s)
        if m == 0:
            return
        out.append((self.R[s - self.base], self.R[e - 1 - self.base] + 1, ts, te,
                    (self._c(self.CX, e) - self._c(self.CX, s)) / m,
                    (self._c(self.CY, e) - self._c(self.CY, s)) / m))

    def _trim(self) -> None:
        """Forget samples no rule can look at any more (keeps memory bounded)."""
        # Still needed: C from c0 on (cuts, means), an undecided fixation run from its start
        # (head window), and the last merge_window_s (the tail window of the open run).
        recent = bisect_left(self.T, self.last_t - self.p.merge_window_s - 1e-9) + self.base
        keep = min(recent, self.n - 1)
        if self.run_label == FIX and self.role != "C":
            keep = min(keep, self.run_start)
        if self.has_c:
            keep = min(keep, self.c0)
        drop = keep - self.base - 1
        if drop > 4096:
            del self.T[:drop]
            del self.R[:drop]
            for arr in (self.CX, self.CY, self.CN, self.CRX, self.CRY, self.CRZ):
                del arr[:drop]
            self.base += drop
