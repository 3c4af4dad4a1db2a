"""Label decoders over a chain of fixations: greedy, oracle, Viterbi and forward-backward.

All decoders minimise (or, for marginals, weigh by ``exp(−cost / temperature)``) the cost

    C(l) = Σ_t  unary[t, l_t] + link[t] · pairwise[t, l_{t−1}, l_t]

with ``unary = gamma · position`` (+inf for keypoints not visible) and
``pairwise = (1 − gamma) · velocity``. ``link[t]`` False cuts the chain before t (first
fixation, gaps, segment boundaries), so independent recordings can be decoded in one call.

The single-step functions (:func:`viterbi_step`, :func:`forward_step`) are the only place
the recursions are written; the batch loops and the streaming labeler both call them.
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


def _logsumexp0(x: np.ndarray) -> np.ndarray:
    """log Σ_i exp(x[i, j]) over axis 0, safe for all −inf columns."""
    mx = np.max(x, axis=0)
    safe = np.where(np.isfinite(mx), mx, 0.0)
    with np.errstate(divide="ignore"):
        return np.log(np.sum(np.exp(x - safe), axis=0)) + safe


def _normalise_log(la: np.ndarray) -> np.ndarray:
    mx = np.max(la)
    if not np.isfinite(mx):
        return la
    with np.errstate(divide="ignore"):
        return la - (np.log(np.sum(np.exp(la - mx))) + mx)


def forward_step(log_alpha: np.ndarray, unary_t: np.ndarray, pairwise_t: np.ndarray, temperature: float) -> np.ndarray:
    """One normalised log-space forward step: log p(l_t | observations up to t).

    ``log_alpha`` is the (n,) normalised log filtered distribution at t−1.
    """
    x = log_alpha[:, None] - pairwise_t / temperature
    return _normalise_log(_logsumexp0(x) - unary_t / temperature)


def initial_log_alpha(unary_0: np.ndarray, temperature: float) -> np.ndarray:
    """Normalised log distribution of a chain's first fixation: softmax(−unary / temperature)."""
    return _normalise_log(-unary_0 / temperature)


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
    """Per-fixation marginals of p(l) ∝ exp(−C(l) / temperature), in log space.

    Returns
    -------
    (m, n) probabilities, rows summing to 1 (all zeros where no state is possible).
    """
    m, n = unary.shape
    if m == 0:
        return np.zeros((0, n))
    tau = float(temperature)
    la = np.empty((m, n))
    lb = np.zeros((m, n))
    la[0] = initial_log_alpha(unary[0], tau)
    for t in range(1, m):
        la[t] = forward_step(la[t - 1], unary[t], pairwise[t], tau) if link[t] else initial_log_alpha(unary[t], tau)
    # Backward: lb[t][i] = log Σ_j exp(−(pw[t+1, i, j] + u[t+1, j]) / tau + lb[t+1, j]).
    for t in range(m - 2, -1, -1):
        if link[t + 1]:
            x = (lb[t + 1] - unary[t + 1] / tau)[None, :] - pairwise[t + 1] / tau
            mx = np.max(x, axis=1)
            safe = np.where(np.isfinite(mx), mx, 0.0)
            with np.errstate(divide="ignore"):
                lb[t] = np.log(np.sum(np.exp(x - safe[:, None]), axis=1)) + safe
            top = np.max(lb[t])
            if np.isfinite(top):
                lb[t] -= top
        # unlinked: the future does not depend on l_t; lb[t] stays 0.
    return _rows_softmax(la + lb)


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
