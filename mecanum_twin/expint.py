"""Exponential-integrator building blocks shared by the ideal plant and the high-gain observer.

Both integrate stiff linear parts exactly over a fixed step; the phi-functions come from one
``scipy.linalg.expm`` of an augmented block matrix (Al-Mohy & Higham), so no hand-written series.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import expm


def phi_functions(A: np.ndarray, h: float, order: int = 3) -> np.ndarray:
    """``[e^{hA}, phi_1(hA), ..., phi_order(hA)]`` for a square ``A``, shape (order+1, n, n).

    ``phi_k(z) = sum_j z^j / (j+k)!``; ``h phi_1(hA) b`` is the exact response to a constant input ``b``
    over a step ``h`` and ``h phi_2(hA) b`` the extra response to an input ramping by ``b`` over it.
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    big = np.zeros((n * (order + 1), n * (order + 1)))
    big[:n, :n] = h * A
    for k in range(order):
        big[n * k : n * (k + 1), n * (k + 1) : n * (k + 2)] = np.eye(n)
    top = expm(big)[:n]
    return np.stack([top[:, n * k : n * (k + 1)] for k in range(order + 1)])
