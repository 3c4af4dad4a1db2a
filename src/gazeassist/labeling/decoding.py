"""Label decoders over a chain of fixations: greedy, oracle, Viterbi and forward-backward.

All decoders minimise (or, for marginals, weigh by ``exp(−cost / temperature)``) the cost

    C(l) = Σ_t  unary[t, l_t] + link[t] · pairwise[t, l_{t−1}, l_t]

with ``unary = gamma · position`` (+inf for keypoints not visible) and
``pairwise = (1 − gamma) · velocity``. ``link[t]`` False cuts the chain before t (first
fixation, gaps, segment boundaries), so independent recordings can be decoded in one call.

The single-step functions (:func:`viterbi_step`, :func:`log_forward_step` over
:func:`log_transfer`) are the only place the recursions are written; the batch loops
and the streaming labelers both call them. Sums of probabilities are taken in log space
(log-sum-exp), so the marginals are exact however large the cost spread is against the
temperature.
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


def log_transfer(unary: np.ndarray, pairwise: np.ndarray, link: np.ndarray, temperature: float) -> np.ndarray:
    """Log weights log M[t, i, j] = −(link[t]·pairwise[t, i, j] + unary[t, j]) / temperature.

    Impossible transitions (unary +inf: keypoint not visible) are −inf. Unlinked rows have
    identical rows, so the forward step restarts the chain from softmax(−unary / temperature).
    Nothing is exponentiated here: the recursions stay in log space, so no ratio of costs to
    temperature under- or overflows.

    Parameters
    ----------
    unary: (m, n); pairwise: (m, n, n); link: (m,) bool; temperature: cost units.

    Returns
    -------
    (m, n, n) float, −inf where impossible.
    """
    tau = float(temperature)
    lk = np.asarray(link, dtype=np.float64)
    possible = np.isfinite(unary)
    u = np.where(possible, unary, 0.0)
    logw = (pairwise * lk[:, None, None] + u[:, None, :]) * (-1.0 / tau)
    return np.where(possible[:, None, :], logw, -np.inf)


def _log_matvec(log_alpha: np.ndarray, log_m: np.ndarray) -> np.ndarray:
    """log Σ_i exp(log_alpha[..., i] + log_m[..., i, j]) for rows of chains (log-sum-exp).

    log_alpha (k, n), log_m (k, n, n) -> (k, n); −inf where no state leads (call inside
    ``np.errstate(divide="ignore", invalid="ignore")``).
    """
    s = log_alpha[:, :, None] + log_m
    top = s.max(axis=1)
    top = np.where(top > -np.inf, top, 0.0)
    return np.log(np.exp(s - top[:, None, :]).sum(axis=1)) + top


def _log_normalise(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of log weights (k, n) -> (log distributions, log normalisers (k,)).

    A row with no possible state becomes log-uniform with normaliser −inf.
    """
    top = a.max(axis=1)
    ok = top > -np.inf
    safe = np.where(ok, top, 0.0)
    c = np.log(np.exp(a - safe[:, None]).sum(axis=1)) + safe
    out = a - np.where(ok, c, 0.0)[:, None]
    if not ok.all():
        out[~ok] = -np.log(a.shape[1])
    return out, np.where(ok, c, -np.inf)


def log_forward_step(log_alpha: np.ndarray, log_transfer_t: np.ndarray) -> tuple[np.ndarray, float]:
    """One normalised forward (filtering) step in log space.

    Parameters
    ----------
    log_alpha: (n,) log filtered distribution at t−1 (log-uniform before a chain starts).
    log_transfer_t: (n, n) log weights [from i, to j] at t (transition and emission of j).

    Returns
    -------
    (log p(l_t | observations up to t) (n,), log normaliser c_t). The sum of the c_t over
    a chain is its log likelihood (up to the constants left out of the weights). A row
    with no possible state gives a log-uniform distribution and c_t = −inf. The batch
    recursion (:func:`forward_backward_log`) runs the same two functions on many chains
    at once.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        a, c = _log_normalise(_log_matvec(log_alpha[None, :], log_transfer_t[None]))
    return a[0], float(c[0])


def initial_log_alpha(n: int) -> np.ndarray:
    """The log distribution before the first fixation: uniform over n states."""
    return np.full(n, -np.log(n))


def _chains(link: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start index, length) of each chain (a chain starts where link is False, and at 0)."""
    m = len(link)
    starts = np.flatnonzero(~np.asarray(link, dtype=bool))
    if m and (len(starts) == 0 or starts[0] != 0):
        starts = np.r_[0, starts]
    lengths = np.diff(np.r_[starts, m])
    return starts, lengths


def _chain_forward_backward(L: np.ndarray, s0: int, ln: int, la: np.ndarray, lb: np.ndarray) -> float:
    """Log forward-backward over one chain (rows s0 .. s0+ln−1), written into la and lb.

    The tight loop of a long recording: per step one log-sum-exp over the (n, n) weights
    and a shift by the maximum (the shifts add up to the log likelihood), about ten numpy
    calls. la gets normalised log filtered distributions, lb backward messages (max 0).
    """
    a = L[s0, 0]
    top = a.max()
    if top == -np.inf:
        a = np.zeros_like(a)
        top = -np.inf
    else:
        a = a - top
    loglik = top
    la[s0] = a
    for t in range(s0 + 1, s0 + ln):
        x = a[:, None] + L[t]
        mx = x.max(axis=0)
        mx[mx == -np.inf] = 0.0
        a = np.log(np.exp(x - mx).sum(axis=0)) + mx
        top = a.max()
        if top == -np.inf:  # no possible state: restart from nothing (log-uniform)
            a = np.zeros_like(a)
            loglik = -np.inf
        else:
            a -= top
            loglik += top
        la[t] = a
    # Normalise the filtered rows in one vectorised pass.
    rows = la[s0 : s0 + ln]
    rows -= np.log(np.exp(rows).sum(axis=1))[:, None]
    # a is shifted to max 0: log Σ exp(a) is the last step's remaining normaliser.
    loglik += float(np.log(np.exp(a).sum())) if loglik > -np.inf else 0.0
    b = np.zeros(L.shape[-1])
    for t in range(s0 + ln - 1, s0, -1):
        x = L[t] + b[None, :]
        mx = x.max(axis=1)
        mx[mx == -np.inf] = 0.0
        b = np.log(np.exp(x - mx[:, None]).sum(axis=1)) + mx
        top = b.max()
        b = b - top if top > -np.inf else np.zeros_like(b)
        lb[t - 1] = b
    return float(loglik)


def _lockstep_forward_backward(L: np.ndarray, starts: np.ndarray, lengths: np.ndarray, la: np.ndarray, lb: np.ndarray) -> float:
    """Log forward-backward over many chains side by side (one step advances every chain)."""
    k, T = len(starts), int(lengths.max())
    n = L.shape[-1]
    loglik = 0.0
    a, c = _log_normalise(L[starts, 0, :])
    la[starts] = a
    loglik += float(c.sum())
    for tau in range(1, T):
        act = np.flatnonzero(lengths > tau)
        rows = starts[act] + tau
        a_new, c = _log_normalise(_log_matvec(a[act], L[rows]))
        a = a.copy()
        a[act] = a_new
        la[rows] = a_new
        loglik += float(c.sum())
    b = np.zeros((k, n))
    for tau in range(T - 1, 0, -1):
        act = np.flatnonzero(lengths > tau)
        rows = starts[act] + tau
        # beta_{t-1}(i) = log Σ_j M_t[i, j] beta_t(j): the forward product on M transposed.
        bb = _log_matvec(b[act], np.swapaxes(L[rows], 1, 2))
        top = bb.max(axis=1, keepdims=True)
        bb = bb - np.where(top > -np.inf, top, 0.0)
        b = b.copy()
        b[act] = bb
        lb[rows - 1] = bb
        # a chain's last fixation keeps beta = 0 (lb starts as zeros)
    return loglik


def forward_backward_log(log_transfer_all: np.ndarray, link: np.ndarray, *, pairwise: bool = False):
    """Forward-backward on log weights, entirely in log space.

    Independent chains are run side by side (one recursion step advances every chain),
    which is what makes many short recordings (the random-walk benchmark) fast.

    Parameters
    ----------
    log_transfer_all: (m, n, n) log weights [t, from i, to j]. At a chain start (link
        False, and t = 0) only row 0 is read, as the log initial weight of each state
        (prior plus emission).
    link: (m,) bool; False starts a new, independent chain.
    pairwise: also return the pairwise posteriors ξ[t, i, j] = p(l_{t−1} = i, l_t = j)
        at linked rows (zeros at chain starts), as EM needs.

    Returns
    -------
    (marginals (m, n), log likelihood (float)[, ξ (m, n, n)]). The log likelihood is the
    sum over chains of log Σ_paths Π weights; impossible states get probability exactly 0.
    """
    L = np.asarray(log_transfer_all, dtype=np.float64)
    m, n = L.shape[0], L.shape[-1]
    if m == 0:
        out = (np.zeros((0, n)), 0.0)
        return out + (np.zeros((0, n, n)),) if pairwise else out
    starts, lengths = _chains(link)
    la = np.empty((m, n))
    lb = np.zeros((m, n))
    with np.errstate(divide="ignore", invalid="ignore"):
        if len(starts) == 1 or lengths.max() > 8 * np.mean(lengths):
            loglik = 0.0
            for s0, ln in zip(starts, lengths):
                loglik += _chain_forward_backward(L, int(s0), int(ln), la, lb)
        else:
            loglik = _lockstep_forward_backward(L, starts, lengths, la, lb)
        post = _rows_softmax(la + lb)
        if not pairwise:
            return post, float(loglik)
        xi = np.zeros((m, n, n))
        t = np.flatnonzero(np.asarray(link, dtype=bool))
        t = t[t > 0]
        if t.size:
            s = la[t - 1][:, :, None] + L[t] + lb[t][:, None, :]
            top = s.max(axis=(1, 2), keepdims=True)
            e = np.exp(s - np.where(top > -np.inf, top, 0.0))
            tot = e.sum(axis=(1, 2), keepdims=True)
            xi[t] = np.where(tot > 0, e / np.where(tot > 0, tot, 1.0), 0.0)
    return post, float(loglik), xi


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
    return backtrack(back, int(np.argmin(delta)))


def backtrack(back, last_state: int) -> np.ndarray:
    """(m,) int states of the best path ending in ``last_state``, from back-pointers.

    ``back[t][j]`` is the best state at ``t - 1`` given state ``j`` at ``t`` (``back[0]``
    unused): a (m, n) array (batch) or a list of (n,) arrays (streaming).
    """
    m = len(back)
    path = np.zeros(m, dtype=np.int64)
    if m == 0:
        return path
    path[-1] = last_state
    for t in range(m - 1, 0, -1):
        path[t - 1] = back[t][path[t]]
    return path


def settled_state(back, t: int, state: int, lag: int) -> int:
    """The state at ``t - lag`` on the best path that is in ``state`` at ``t`` (fixed-lag decoding)."""
    for k in range(t, t - lag, -1):
        state = int(back[k][state])
    return state


def forward_backward(unary: np.ndarray, pairwise: np.ndarray, link: np.ndarray, temperature: float) -> np.ndarray:
    """Per-fixation marginals of p(l) ∝ exp(−C(l) / temperature).

    The recursions run in log space (:func:`forward_backward_log` over
    :func:`log_transfer`), so the marginals are exact for any ratio of cost spread to
    temperature (tested against brute force up to 10⁵), O(m n²).

    Returns
    -------
    (m, n) probabilities, rows summing to 1; impossible states exactly 0.
    """
    m, n = unary.shape
    if m == 0:
        return np.zeros((0, n))
    return forward_backward_log(log_transfer(unary, pairwise, link, temperature), link)[0]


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
