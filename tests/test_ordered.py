"""estimation.ordered: the fixed-order products, sums and inverses of the numpy reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from orchardnav.estimation.ordered import inv_det, matmul, osum, solve, weighted


def _loop_matmul(A, B):
    """A @ B of two 2-D arrays by plain Python loops: ((a0 b0 + a1 b1) + a2 b2) ..."""
    n, k = A.shape
    m = B.shape[1]
    C = np.empty((n, m))
    for i in range(n):
        for j in range(m):
            s = A[i, 0] * B[0, j]
            for q in range(1, k):
                s = s + A[i, q] * B[q, j]
            C[i, j] = s
    return C


def test_matmul_is_the_left_to_right_loop_and_numpys_product():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(5, 2, 3, 4))
    B = rng.normal(size=(5, 2, 4, 3))
    C = matmul(A, B)
    np.testing.assert_allclose(C, A @ B, rtol=1e-13, atol=1e-14)
    for i in range(5):
        for j in range(2):
            assert np.array_equal(C[i, j], _loop_matmul(A[i, j], B[i, j]))  # bit for bit
    # broadcasting over leading axes, as @ does
    assert matmul(A, B[0, 0]).shape == (5, 2, 3, 3)


def test_osum_runs_in_order_from_plus_zero():
    a = np.array([1e16, 1.0, -1e16, 1.0])
    assert osum(a) == ((((0.0 + 1e16) + 1.0) - 1e16) + 1.0) == 1.0
    assert math.copysign(1.0, float(osum(np.array([-0.0, -0.0])))) == 1.0  # +0.0
    x = np.random.default_rng(4).normal(size=(3, 4, 5))
    np.testing.assert_allclose(osum(x, axis=1), x.sum(axis=1), rtol=1e-13, atol=1e-15)


def test_weighted_is_einsums_weighted_sum():
    rng = np.random.default_rng(5)
    w = rng.uniform(size=(6, 3))
    a = rng.normal(size=(6, 3, 2, 2))
    np.testing.assert_allclose(
        weighted(w, a), np.einsum("nj,njkl->nkl", w, a), rtol=1e-13, atol=1e-15
    )


@pytest.mark.parametrize("m", [1, 2, 3, 4])
def test_inverse_and_determinant_of_spd_matrices(m):
    rng = np.random.default_rng(6 + m)
    L = rng.normal(size=(50, m, m))
    S = L @ np.swapaxes(L, -1, -2) + 0.1 * np.eye(m)
    Si, det = inv_det(S)
    np.testing.assert_allclose(Si @ S, np.broadcast_to(np.eye(m), S.shape), atol=1e-9)
    np.testing.assert_allclose(det, np.linalg.det(S), rtol=1e-10)
    b = rng.normal(size=(50, m))
    np.testing.assert_allclose(solve(S, b), np.linalg.solve(S, b[..., None])[..., 0], rtol=1e-8)
