"""Small dense matrix arithmetic in a fixed order of operations (batched numpy).

The estimators' matrices are 3 x 3 (a few 5 x 5): numpy's ``@``, ``einsum`` and ``sum``
would hand them to BLAS or to SIMD loops whose order of additions (and fused
multiply-adds) is the library's choice, and LAPACK's ``inv`` and ``det`` factorise. Each
of those rounds in the last bits differently from a plain loop, and the closed loop
amplifies a last-bit difference into a different gating decision a few minutes later.
The functions here fix the order: every sum runs over its index from the first term to
the last, products are formed left to right, 3 x 3 inverses are the adjugate over the
first-row cofactor expansion. The compiled kernels (``orchardnav.kernels.imm_nb``) do the
same operations in the same order, so the numpy reference and the kernels give the same
bits (tests/test_bit_identity.py), given a libm-equal ``exp``/``log`` in numpy.

Shapes broadcast over leading axes, as numpy's ``@`` does.
"""

from __future__ import annotations

import numpy as np

from orchardnav._types import Array


def osum(a: Array, axis: int = -1) -> Array:
    """Sum of ``a`` along ``axis``: ((0.0 + a_0) + a_1) + ..., as the loop ``s = 0.0;
    s += a_j`` (so terms of -0.0 sum to +0.0)."""
    a = np.moveaxis(np.asarray(a, dtype=float), axis, 0)
    s = 0.0 + a[0]
    for t in a[1:]:
        s = s + t
    return s


def weighted(w: Array, a: Array) -> Array:
    """sum_j w[..., j] a[..., j, ...] for w (..., r) and a (..., r, *tail), in order of j
    (``einsum("nj,nj...->n...")``)."""
    a = np.asarray(a, dtype=float)
    tail = a.ndim - w.ndim
    wj = w.reshape(w.shape + (1,) * tail)
    return osum(wj * a, axis=w.ndim - 1)


def matmul(A: Array, B: Array) -> Array:
    """A @ B over the last two axes: C[i, j] = ((A[i, 0] B[0, j] + A[i, 1] B[1, j]) + ...)."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    C = A[..., :, 0, None] * B[..., None, 0, :]
    for k in range(1, A.shape[-1]):
        C = C + A[..., :, k, None] * B[..., None, k, :]
    return C


def inv_det(S: Array) -> tuple[Array, Array]:
    """Inverse and determinant of S (..., m, m): for 3 x 3 (the kernels' case) the adjugate,
    det by the first row's cofactors, the inverse as cofactor x (1 / det); LAPACK for
    other sizes."""
    S = np.asarray(S, dtype=float)
    if S.shape[-1] != 3:
        return np.linalg.inv(S), np.linalg.det(S)

    def s(a: int, b: int) -> Array:
        return S[..., a, b]

    c00 = s(1, 1) * s(2, 2) - s(1, 2) * s(2, 1)
    c01 = s(1, 2) * s(2, 0) - s(1, 0) * s(2, 2)
    c02 = s(1, 0) * s(2, 1) - s(1, 1) * s(2, 0)
    det = s(0, 0) * c00 + s(0, 1) * c01 + s(0, 2) * c02
    inv = 1.0 / det
    Si = np.empty(S.shape)
    Si[..., 0, 0] = c00 * inv
    Si[..., 1, 0] = c01 * inv
    Si[..., 2, 0] = c02 * inv
    Si[..., 0, 1] = (s(0, 2) * s(2, 1) - s(0, 1) * s(2, 2)) * inv
    Si[..., 1, 1] = (s(0, 0) * s(2, 2) - s(0, 2) * s(2, 0)) * inv
    Si[..., 2, 1] = (s(0, 1) * s(2, 0) - s(0, 0) * s(2, 1)) * inv
    Si[..., 0, 2] = (s(0, 1) * s(1, 2) - s(0, 2) * s(1, 1)) * inv
    Si[..., 1, 2] = (s(0, 2) * s(1, 0) - s(0, 0) * s(1, 2)) * inv
    Si[..., 2, 2] = (s(0, 0) * s(1, 1) - s(0, 1) * s(1, 0)) * inv
    return Si, det


def solve(S: Array, b: Array) -> Array:
    """S^-1 b for S (..., m, m), b (..., m): closed forms for m <= 2 (2 x 2: Cramer's rule,
    each component divided by det), LAPACK above."""
    S = np.asarray(S, dtype=float)
    b = np.asarray(b, dtype=float)
    m = S.shape[-1]
    if m == 1:
        return b / S[..., 0, :]
    if m == 2:
        s00, s01, s10, s11 = S[..., 0, 0], S[..., 0, 1], S[..., 1, 0], S[..., 1, 1]
        det = s00 * s11 - s01 * s10
        w0 = (s11 * b[..., 0] - s01 * b[..., 1]) / det
        w1 = (s00 * b[..., 1] - s10 * b[..., 0]) / det
        return np.stack([w0, w1], axis=-1)
    return np.linalg.solve(S, b[..., None])[..., 0]


__all__ = ["inv_det", "matmul", "osum", "solve", "weighted"]
