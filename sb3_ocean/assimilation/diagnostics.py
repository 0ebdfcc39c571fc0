"""Analysis diagnostics computed from the solved m x m system, never from a (n, n) matrix.

Notation (shapes): ``G`` (P, m) spatial covariance columns, ``ct`` (T, m) ``sigma_b**2 * C_t[:, f_j]``,
so that ``(B H^T)[(t, p), j] = ct[t, j] * G[p, j]``; ``S = H B H^T + R`` (m, m) with ``S^-1`` given.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def dense(a: np.ndarray | sp.spmatrix) -> np.ndarray:
    """A dense ndarray of a dense or sparse matrix."""
    if sp.issparse(a):
        return np.asarray(sp.csr_matrix(a).toarray())
    return np.asarray(a)


def gram(a: np.ndarray | sp.spmatrix, b: np.ndarray | sp.spmatrix) -> np.ndarray:
    """``a^T b`` as a dense array for dense or sparse column sets (P, ma), (P, mb) -> (ma, mb)."""
    return dense(a.T @ b)


def increment(G: np.ndarray | sp.spmatrix, ct: np.ndarray, coeff: np.ndarray) -> np.ndarray:
    """``B H^T coeff`` on the state: shape (T, P), in the units of ``coeff`` times K**2.

    :param G: spatial columns, shape (P, m)
    :param ct: temporal factors, K**2, shape (T, m)
    :param coeff: one coefficient per sample, shape (m,)
    """
    return np.asarray((G @ (ct * coeff[None, :]).T).T)


def covariance_gram(G: np.ndarray | sp.spmatrix, ct: np.ndarray) -> np.ndarray:
    """``Q = H B B H^T`` (m, m), K**4: the Gram matrix of the columns of ``B H^T`` over the state.

    Separability makes it the product of a (m, m) time Gram and a (m, m) space Gram.
    """
    return (ct.T @ ct) * gram(G, G)


def reduced_trace(S_inv: np.ndarray, Q: np.ndarray) -> float:
    """``tr(B H^T S^-1 H B) = tr(B) - tr(Pa)``, K**2, summed over every state value."""
    return float(np.sum(S_inv * Q))


def degrees_of_freedom_for_signal(S_inv: np.ndarray, obs_error_std: float) -> float:
    """``DFS = tr(H K) = tr(H B H^T S^-1) = m - sigma_o**2 tr(S^-1)``, dimensionless, in [0, m]."""
    return float(S_inv.shape[0] - obs_error_std**2 * np.trace(S_inv))


def posterior_variance(
    G: np.ndarray | sp.spmatrix, ct: np.ndarray, S_inv: np.ndarray, sigma_b: float
) -> np.ndarray:
    """Diagonal of ``Pa = B - B H^T S^-1 H B`` without forming ``Pa``: shape (T, P), K**2.

    Only cells some column touches differ from the prior ``sigma_b**2``, so with sparse columns the work
    is proportional to the cells within the cut-off of a sample.

    :param G: spatial columns, shape (P, m)
    :param ct: temporal factors, K**2, shape (T, m)
    :param S_inv: inverse of the innovation covariance, K**-2, shape (m, m)
    :param sigma_b: background error std, K
    """
    T, P = ct.shape[0], G.shape[0]
    var = np.full((T, P), sigma_b**2)
    if sp.issparse(G):
        active = np.unique(sp.csc_matrix(G).indices)
        g = np.asarray(sp.csr_matrix(G)[active].toarray())
    else:
        active = np.arange(P)
        g = np.asarray(G)
    for t in range(T):
        a = g * ct[t][None, :]  # rows of B H^T at frame t
        var[t, active] -= np.einsum("pi,pi->p", a @ S_inv, a)
    # Rounding can push a fully observed cell a hair below zero; the true value is >= 0.
    return np.maximum(var, 0.0)


def whitened_trace(L: np.ndarray, M: np.ndarray) -> np.ndarray:
    """``tr(L^-1 M L^-T)`` of stacks of lower-triangular factors and square matrices, (...,).

    :param L: lower-triangular factors, (..., k, k)
    :param M: square matrices, (..., k, k)
    """
    W = np.linalg.solve(L, np.broadcast_to(np.eye(L.shape[-1]), L.shape))  # L^-1 of each
    return np.einsum("...ij,...ij->...", W @ M, W)
