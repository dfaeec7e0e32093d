"""Symbolic solution of one linear block ``A(q) w = b(q)`` for generated code.

CasADi's symbolic ``solve`` (QR) is unconditionally stable but costly: for the rigid plant's 9×9
block it made the whole right-hand side ~2.8× longer than Gaussian elimination. So a block is
eliminated with a *static* row order, chosen by numeric partial pivoting at a reference point
(the model's start), and kept only if it reproduces QR at further sample points; else QR stays.
"""
from __future__ import annotations

import numpy as np

#: Largest relative difference from QR accepted at the sample points.
AGREEMENT = 1e-9


def static_pivot_order(a: np.ndarray) -> list[int]:
    """Row order of Gaussian elimination with partial pivoting on the numeric matrix ``a``."""
    m = np.array(a, dtype=float)
    order = list(range(m.shape[0]))
    for k in range(m.shape[0]):
        p = k + int(np.argmax(np.abs(m[k:, k])))
        m[[k, p]] = m[[p, k]]
        order[k], order[p] = order[p], order[k]
        if m[k, k] != 0.0:
            m[k + 1:] -= np.outer(m[k + 1:, k] / m[k, k], m[k])
    return order


def eliminate(a, b, order: list[int]):
    """Solve ``a w = b`` symbolically by Gaussian elimination with rows taken in ``order``.

    Structural zeros are skipped, so sparse blocks stay short.
    """
    import casadi as ca

    n = a.shape[0]
    a, b = ca.SX(a[order, :]), ca.SX(b[order])
    for k in range(n):
        for i in range(k + 1, n):
            if a[i, k].is_zero():
                continue
            factor = a[i, k] / a[k, k]
            for j in range(k + 1, n):
                if not a[k, j].is_zero():
                    a[i, j] = a[i, j] - factor * a[k, j]
            b[i] = b[i] - factor * b[k]
    w = ca.SX.zeros(n)
    for i in reversed(range(n)):
        s = b[i]
        for j in range(i + 1, n):
            if not a[i, j].is_zero():
                s = s - a[i, j] * w[j]
        w[i] = s / a[i, i]
    return w


def solve_linear(a, b, samples=None):
    """``a⁻¹ b`` as SX: elimination with a static pivot order if ``samples`` confirm it, else QR.

    Parameters
    ----------
    a, b : casadi.SX
        The block matrix and right-hand side (expressions of the model's known symbols).
    samples : callable, optional
        ``samples(exprs)`` evaluates a list of SX expressions at the reference point and at further
        sample points, returning one list of numeric arrays per point (reference first).
    """
    import casadi as ca

    qr = ca.solve(a, b)
    if samples is None:
        return qr
    points = samples([ca.densify(a), qr])
    order = static_pivot_order(points[0][0])
    lu = eliminate(a, b, order)
    for (_, reference), value in zip(points, samples([lu])):
        scale = max(np.max(np.abs(reference)), 1e-300)
        if not np.all(np.isfinite(value[0])) or np.max(np.abs(value[0] - reference)) > AGREEMENT * scale:
            return qr
    return lu
