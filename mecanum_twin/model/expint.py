"""Exponential-integrator building blocks shared by the ideal plant and the high-gain observer.

Both integrate stiff linear parts exactly over a fixed step; the phi-functions come from one
``scipy.linalg.expm`` of an augmented block matrix (Al-Mohy & Higham), so no hand-written series.
"""
from __future__ import annotations

import math

import numpy as np


def phi_functions(A: np.ndarray, h: float, order: int = 3) -> np.ndarray:
    """``[e^{hA}, phi_1(hA), ..., phi_order(hA)]`` for a square ``A``, shape (order+1, n, n).

    ``phi_k(z) = sum_j z^j / (j+k)!``; ``h phi_1(hA) b`` is the exact response to a constant input ``b``
    over a step ``h`` and ``h phi_2(hA) b`` the extra response to an input ramping by ``b`` over it.
    """
    from scipy.linalg import expm   # noqa: PLC0415  (slow to import: only where a block needs it)

    A = np.asarray(A, float)
    n = A.shape[0]
    big = np.zeros((n * (order + 1), n * (order + 1)))
    big[:n, :n] = h * A
    for k in range(order):
        big[n * k : n * (k + 1), n * (k + 1) : n * (k + 2)] = np.eye(n)
    top = expm(big)[:n]
    return np.stack([top[:, n * k : n * (k + 1)] for k in range(order + 1)])


def phi_scalar(x: np.ndarray, kmax: int) -> list[np.ndarray]:
    """``[phi_0(x), ..., phi_kmax(x)]`` element-wise for real ``x <= 0`` (``phi_0 = e^x``,
    ``phi_{k+1}(x) = (phi_k(x) - 1/k!) / x``): the recurrence where ``|x| >= 1``, the Taylor series
    ``sum_j x^j / (j+k)!`` (30 terms, truncation below 1e-30) where it would cancel."""
    x = np.asarray(x, float)
    small = np.abs(x) < 1.0
    xs = np.where(small, x, 0.0)
    out, rec = [], np.exp(x)
    fact = 1.0
    for k in range(kmax + 1):
        if k:
            rec = (rec - 1.0 / fact) / np.where(small, 1.0, x)
            fact *= k
        series = np.zeros_like(x)
        for j in range(29, -1, -1):     # Horner: sum_j xs^j / (j+k)!
            series = series * xs + 1.0 / math.factorial(j + k)
        out.append(np.where(small, series, rec))
    return out
