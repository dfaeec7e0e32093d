"""One set of math primitives for floats/NumPy arrays and CasADi symbols.

The kinematics and dynamics are written once, on 3-vectors stored as tuples of scalar components
(``(x, y, z)``) and 3×3 matrices as tuples of rows. A component is a float, a NumPy array of shape
(N,) (so N poses evaluate at once), or a CasADi ``SX``/``MX`` scalar. :func:`ops_for` picks the
module whose ``sin``, ``cos``, ``sqrt``, ``atan2``, ``acos`` and ``sign`` apply to the arguments.
"""
from __future__ import annotations

import sys

import numpy as np


def is_symbolic(*values) -> bool:
    """True if any value is a CasADi SX/MX/DM (casadi is not imported unless the caller did)."""
    casadi = sys.modules.get("casadi")
    return casadi is not None and any(isinstance(v, (casadi.SX, casadi.MX, casadi.DM)) for v in values)


def ops_for(*values):
    """Return ``numpy`` or ``casadi``, whichever evaluates the given values."""
    if is_symbolic(*values):
        import casadi

        return casadi
    return np


# ---- 3-vectors as component tuples -------------------------------------------------------------
def components(v):
    """The component tuple (v[0], v[1], v[2]) of a 3-vector, e.g. a CasADi 3×1 column."""
    return (v[0], v[1], v[2])


def add(a, b):
    """a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a, b):
    """a − b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s, a):
    """s·a for a scalar s."""
    return (s * a[0], s * a[1], s * a[2])


def dot(a, b):
    """a·b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a, b):
    """a × b."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# ---- 3×3 matrices as tuples of rows ------------------------------------------------------------
def transpose(m):
    """mᵀ."""
    return tuple(tuple(m[j][i] for j in range(3)) for i in range(3))


def matmul(a, b):
    """a·b for 3×3 matrices."""
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def matvec(a, v):
    """a·v for a 3×3 matrix and a 3-vector."""
    return tuple(dot(a[i], v) for i in range(3))


def det3(m):
    """det(m) of a 3×3 matrix."""
    return dot(m[0], cross(m[1], m[2]))


def adjugate3(m):
    """Adjugate (transposed cofactor matrix), so that ``inv(m) = adjugate3(m) / det3(m)``."""
    # Columns of the inverse are cross products of the rows (the classic 3×3 identity).
    c0, c1, c2 = cross(m[1], m[2]), cross(m[2], m[0]), cross(m[0], m[1])
    return transpose((c0, c1, c2))


def casadi_matrix(m):
    """A 3×3 matrix given as tuples of rows (of CasADi scalars) as one CasADi matrix."""
    import casadi

    return casadi.blockcat([list(row) for row in m])
