"""Label decoders over a chain of fixations: greedy, oracle, Viterbi and forward-backward.

All decoders minimise (or, for marginals, weigh by ``exp(−cost / temperature)``) the cost

    C(l) = Σ_t  unary[t, l_t] + link[t] · pairwise[t, l_{t−1}, l_t]

with ``unary = gamma · position`` (+inf for keypoints not visible) and
``pairwise = (1 − gamma) · velocity``. ``link[t]`` False cuts the chain before t (first
fixation, gaps, segment boundaries), so independent recordings can be decoded in one call.

The single-step functions (:func:`viterbi_step`, :func:`forward_step` over
:func:`transfer_matrices`) are the only place the recursions are written; the batch loops
and the streaming labeler both call them.
"""

from __future__ import annotations

import numpy as np


def costs(position: np.ndarray, velocity: np.ndarray, link: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Unary (m, n) and pairwise (m, n, n) costs for a position weight ``gamma`` in [0, 1].

    Invisible keypoints (position +inf) stay +inf even at gamma = 0; unlinked rows get a
    zero pairwise cost.
    """
    unary = np.where(np.isfinite(position), gamma * np.where(np.isfinite(position), position, 0.0), np.inf)
    pairwise = (1.0 - gamma) * velocity * np.asarray(link, dtype=np.float64)[:, None, None]
    return unary, pairwise


# ---------------------------------------------------------------------------- steps
def viterbi_step(delta: np.ndarray, unary_t: np.ndarray, pairwise_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One min-sum step: best cost ending in each state at t, and the best predecessor.

    Parameters
    ----------
    delta: (n,) best path cost ending in each state at t−1.
    unary_t: (n,) unary cost at t. pairwise_t: (n, n) transition cost [from i, to j].

    Returns
    -------
    (delta_t (n,), backpointer (n,) int).
    """
    s = delta[:, None] + pairwise_t
    back = np.argmin(s, axis=0)
    return s[back, np.arange(len(back))] + unary_t, back


#: Smallest weight a possible (finite-cost) transition keeps in the exp-space recursions.
#: Weights below it (cost ratios beyond exp(−690)) are raised to it so that a state
#: reachable only through such a transition never leaves an all-zero distribution; the
#: distortion is on probabilities < 1e-300.
WEIGHT_FLOOR = 1e-300
#: Fixations per block in :func:`transfer_matrices`.
_BLOCK = 16384


def transfer_matrices(unary: np.ndarray, pairwise: np.ndarray, link: np.ndarray, temperature: float) -> np.ndarray:
    """Scaled weights M[t, i, j] ∝ exp(−(link[t]·pairwise[t, i, j] + unary[t, j]) / temperature).

    Each matrix is scaled so its largest entry is 1 (the scale cancels in normalised
    recursions); possible transitions keep at least :data:`WEIGHT_FLOOR`; impossible ones
    (unary +inf: keypoint not visible) are exactly 0. Unlinked rows have identical rows, so
    the forward step restarts the chain from softmax(−unary / temperature).

    Parameters
    ----------
    unary: (m, n); pairwise: (m, n, n); link: (m,) bool; temperature: cost units.

    Returns
    -------
    (m, n, n) float.
    """
    tau = float(temperature)
    lk = np.asarray(link, dtype=np.float64)
    possible = np.isfinite(unary)
    u = np.where(possible, unary, 0.0)
    if len(unary) <= _BLOCK:
        return _transfer_block(pairwise, lk, u, possible, tau)
    out = np.empty(pairwise.shape)
    # Blocks bound the temporaries (a few (block, n, n) arrays) for long recordings.
    for lo in range(0, len(unary), _BLOCK):
        hi = lo + _BLOCK
        out[lo:hi] = _transfer_block(pairwise[lo:hi], lk[lo:hi], u[lo:hi], possible[lo:hi], tau)
    return out


def _transfer_block(pairwise, lk, u, possible, tau):
    logw = (pairwise * lk[:, None, None] + u[:, None, :]) * (-1.0 / tau)
    # Scale by the largest *possible* weight: an impossible column (keypoint not visible,
    # cost 0 after masking) must not set the scale, or at a low temperature every possible
    # weight sinks to the floor and the backward pass underflows to 0/0.
    cols = possible[:, None, :]
    logw = np.where(cols, logw, -np.inf)
    top = logw.max(axis=(1, 2), keepdims=True)
    logw -= np.where(np.isfinite(top), top, 0.0)
    w = np.exp(logw, out=logw)
    np.maximum(w, WEIGHT_FLOOR, out=w)
    w *= cols
    return w


def forward_step(alpha: np.ndarray, transfer_t: np.ndarray) -> np.ndarray:
    """One normalised forward (filtering) step: p(l_t | observations up to t).

    ``alpha`` is the (n,) filtered distribution at t−1 (uniform before a chain's first
    fixation); ``transfer_t`` one matrix of :func:`transfer_matrices`.
    """
    a = alpha @ transfer_t
    return a / a.sum()


def initial_alpha(n: int) -> np.ndarray:
    """The distribution before the first fixation: uniform over n states."""
    return np.full(n, 1.0 / n)


# ---------------------------------------------------------------------------- chains
def viterbi(unary: np.ndarray, pairwise: np.ndarray, link: np.ndarray) -> np.ndarray:
    """Exact minimiser of the chain cost over whole label sequences, O(m n²).

    Parameters
    ----------
    unary: (m, n); pairwise: (m, n, n); link: (m,) bool.

    Returns
    -------
    (m,) int state indices. Rows whose unary is +inf everywhere get index 0 (callers label
    them ``none``).
    """
    m, n = unary.shape
    path = np.zeros(m, dtype=np.int64)
    if m == 0:
        return path
    back = np.zeros((m, n), dtype=np.int64)
    delta = unary[0].copy()
    zero = np.zeros((n, n))
    for t in range(1, m):
        if link[t]:
            delta, back[t] = viterbi_step(delta, unary[t], pairwise[t])
        else:
            # A new chain: the best previous end state is free to be anything.
            best = int(np.argmin(delta))
            delta, back[t] = viterbi_step(delta, unary[t], zero)
            back[t] = best
    path[-1] = int(np.argmin(delta))
    for t in range(m - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path


def forward_backward(unary: np.ndarray, pairwise: np.ndarray, link: np.ndarray, temperature: float) -> np.ndarray:
    """Per-fixation marginals of p(l) ∝ exp(−C(l) / temperature).

    Scaled exp-space recursions over :func:`transfer_matrices` (each step renormalised,
    so nothing under- or overflows), O(m n²).

    Returns
    -------
    (m, n) probabilities, rows summing to 1.
    """
    m, n = unary.shape
    if m == 0:
        return np.zeros((0, n))
    M = transfer_matrices(unary, pairwise, link, temperature)
    alpha = np.empty((m, n))
    beta = np.empty((m, n))
    a = initial_alpha(n)
    for t in range(m):
        a = forward_step(a, M[t])
        alpha[t] = a
    possible = np.isfinite(unary)
    b = np.ones(n)
    beta[m - 1] = b
    for t in range(m - 1, 0, -1):
        # States not visible at t-1 carry no mass there; leaving them in would let them set
        # the scale and push the visible ones below the float range (0/0 at low temperature).
        b = (M[t] @ b) * possible[t - 1]
        top = b.max()
        b = b / top if top > 0 else possible[t - 1].astype(np.float64)
        beta[t - 1] = b
    # alpha and beta are each >= ~1e-300 on possible states, but their product can still
    # underflow to an all-zero row when their modes disagree at a low temperature:
    # normalise in log space (impossible states stay exactly 0).
    with np.errstate(divide="ignore"):
        return _rows_softmax(np.log(alpha) + np.log(beta))


def _rows_softmax(logp: np.ndarray) -> np.ndarray:
    mx = np.max(logp, axis=1, keepdims=True)
    ok = np.isfinite(mx[:, 0])
    out = np.zeros_like(logp)
    e = np.exp(logp[ok] - mx[ok])
    out[ok] = e / e.sum(axis=1, keepdims=True)
    return out


def greedy(
    unary: np.ndarray,
    pairwise: np.ndarray,
    link: np.ndarray,
    temperature: float,
    previous: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Decode fixation by fixation given a previous label: sequential or oracle.

    Parameters
    ----------
    previous: (m,) int, the label of fixation t−1 to condition fixation t on (the oracle
        passes the true labels shifted by one; −1 means unknown, no velocity term). When
        None, the decoder's own previous choice is used (sequential; errors stack up).

    Returns
    -------
    (labels (m,) int, probabilities (m, n)): softmax(−cost / temperature) per fixation.
    """
    m, n = unary.shape
    labels = np.zeros(m, dtype=np.int64)
    cost = unary.copy()
    if previous is not None:
        prev = np.asarray(previous, dtype=np.int64)
        use = np.asarray(link, dtype=bool) & (prev >= 0)
        idx = np.flatnonzero(use)
        cost[idx] += pairwise[idx, prev[idx], :]
        labels = np.argmin(cost, axis=1)
    else:
        for t in range(m):
            if t > 0 and link[t] and np.isfinite(cost[t - 1, labels[t - 1]]):
                cost[t] += pairwise[t, labels[t - 1], :]
            labels[t] = int(np.argmin(cost[t]))
    with np.errstate(invalid="ignore"):
        proba = _rows_softmax(-cost / temperature)
    return labels, proba
