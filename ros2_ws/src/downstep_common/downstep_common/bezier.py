"""Bezier curves: the Bernstein basis and its derivatives, evaluation, monomial form and fitting.

A Bezier curve of degree n over s in [0, 1] with control points P_0..P_n:
    b(s) = sum_i C(n, i) s^i (1 - s)^(n - i) P_i,
    b'(s) = n sum_i (P_{i+1} - P_i) B_{i,n-1}(s),
    b''(s) = n (n - 1) sum_i (P_{i+2} - 2 P_{i+1} + P_i) B_{i,n-2}(s).
The planner builds the swing foot's curves with them (downstep_planner.swing) and the
reference evaluates them (reference.py).
"""

from __future__ import annotations

from math import comb

import numpy as np


def bernstein_matrix(n: int, s: float, order: int = 0) -> np.ndarray:
    """Row vector (n+1,) with d^order/ds^order of the Bernstein basis B_{i,n} at s."""
    row = np.zeros(n + 1)
    if order > n:
        return row
    m = n - order
    # derivative of order r: n!/(n-r)! sum_j B_{j,m}(s) Delta^r P_j
    scale = 1.0
    for k in range(order):
        scale *= n - k
    for j in range(m + 1):
        bj = comb(m, j) * s**j * (1.0 - s) ** (m - j)
        # forward difference: Delta^order P_j = sum_r (-1)^(order-r) C(order, r) P_{j+r}
        for r in range(order + 1):
            row[j + r] += scale * bj * comb(order, r) * (-1.0) ** (order - r)
    return row


def bezier_eval(ctrl: np.ndarray, s: float, orders: int = 3) -> tuple:
    """(b(s), b'(s), b''(s), ...): the first `orders` derivatives in s (from the 0th) for
    control points of shape (n+1,) or (n+1, d)."""
    P = np.asarray(ctrl, dtype=float)
    n = P.shape[0] - 1
    return tuple(bernstein_matrix(n, s, k) @ P for k in range(orders))


def bezier_power_coefficients(ctrl: np.ndarray) -> np.ndarray:
    """Monomial coefficients c (n+1, ...) with b(s) = sum_k c_k s^k (for fast evaluation)."""
    P = np.asarray(ctrl, dtype=float)
    n = P.shape[0] - 1
    M = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        for k in range(i, n + 1):
            M[k, i] = comb(n, k) * comb(k, i) * (-1.0) ** (k - i)
    return M @ P


def bezier_fit(n: int, constraints: list[tuple[float, int, float]]) -> np.ndarray:
    """Control points of a degree-n Bezier meeting (s, derivative order, value) constraints.

    Requires exactly n + 1 independent constraints (derivatives with respect to s).
    """
    if len(constraints) != n + 1:
        raise ValueError(f'degree {n} needs {n + 1} constraints, got {len(constraints)}')
    M = np.array([bernstein_matrix(n, s, k) for s, k, _ in constraints])
    rhs = np.array([v for _, _, v in constraints])
    return np.linalg.solve(M, rhs)
