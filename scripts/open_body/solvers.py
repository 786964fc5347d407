"""Small numpy least-squares helpers used by the regressor fits."""

from __future__ import annotations

import numpy as np


def simplex_nnls(gram: np.ndarray, rhs: np.ndarray, penalty: float | None = None,
                 max_iter: int | None = None) -> np.ndarray:
    """min_w  w^T G w - 2 r^T w  subject to w >= 0 and sum(w) = 1.

    Lawson-Hanson active set on the normal equations; the sum-to-one constraint is enforced by
    a heavy quadratic penalty and an exact final renormalisation (which keeps w >= 0).
    """
    n = len(rhs)
    if penalty is None:
        penalty = 1e3 * max(np.trace(gram) / n, 1e-12)
    G = gram + penalty
    r = rhs + penalty
    w = np.zeros(n)
    passive = np.zeros(n, dtype=bool)
    tol = 1e-12 * max(1.0, np.abs(r).max())
    max_iter = max_iter or 3 * n
    for _ in range(max_iter):
        grad = r - G @ w
        cand = np.where(~passive, grad, -np.inf)
        j = int(np.argmax(cand))
        if cand[j] <= tol:
            break
        passive[j] = True
        while True:
            idx = np.flatnonzero(passive)
            s = np.zeros(n)
            s[idx] = np.linalg.solve(G[np.ix_(idx, idx)], r[idx])
            if s[idx].min() > 0:
                w = s
                break
            neg = idx[s[idx] <= 0]
            alpha = np.min(w[neg] / (w[neg] - s[neg]))
            w = w + alpha * (s - w)
            passive &= w > 1e-15
            w[~passive] = 0.0
            if not passive.any():
                break
    w = np.maximum(w, 0.0)
    return w / w.sum()


def constrained_ridge(gram: np.ndarray, rhs: np.ndarray, lam: float,
                      prior: np.ndarray) -> np.ndarray:
    """min_w  w^T G w - 2 r^T w + lam |w - prior|^2  subject to sum(w) = 1 (exact, KKT)."""
    n = len(rhs)
    kkt = np.zeros((n + 1, n + 1))
    kkt[:n, :n] = gram + lam * np.eye(n)
    kkt[:n, n] = 1.0
    kkt[n, :n] = 1.0
    b = np.concatenate([rhs + lam * prior, [1.0]])
    return np.linalg.solve(kkt, b)[:n]
