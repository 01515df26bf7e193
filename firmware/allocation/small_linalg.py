"""Dense LU with partial pivoting for the allocation's small systems (6 to 6 + n unknowns), and
the few vector operations around them, compiled with numba: the partition Newton systems of
:mod:`.partition_newton` and the per-rotor and Schur systems of :mod:`.cone_ipm`.

What LAPACK's dgetrf/dgetrs do, for the leading ``size`` x ``size`` block of a preallocated
matrix, without allocating: a system this small costs far less than a call into LAPACK.
As dgetrf, it fails only on an exactly zero pivot (the caller treats that as a breakdown);
near-singular systems are solved, and the callers check the result (finite, certified).
"""
from __future__ import annotations

import math

import numba


@numba.njit(cache=True, error_model="numpy")
def lu_factor(K, piv, size) -> bool:
    """K[:size, :size] = P L U in place (unit-lower L below the diagonal, U on and above it),
    piv[k] the row swapped with row k; False on an exactly zero pivot."""
    for k in range(size):
        p, big = k, abs(K[k, k])
        for r in range(k + 1, size):
            if abs(K[r, k]) > big:
                p, big = r, abs(K[r, k])
        piv[k] = p
        if big == 0.0:
            return False
        if p != k:
            for j in range(size):
                K[k, j], K[p, j] = K[p, j], K[k, j]
        inv = 1.0 / K[k, k]
        for r in range(k + 1, size):
            f = K[r, k] * inv
            K[r, k] = f
            if f != 0.0:
                for j in range(k + 1, size):
                    K[r, j] -= f * K[k, j]
    return True


@numba.njit(cache=True, error_model="numpy")
def lu_solve(K, piv, x, size) -> None:
    """x[:size] <- K^-1 x[:size] with K factored by :func:`lu_factor`."""
    for k in range(size):
        p = piv[k]
        if p != k:
            x[k], x[p] = x[p], x[k]
    for r in range(size):
        acc = x[r]
        for j in range(r):
            acc -= K[r, j] * x[j]
        x[r] = acc
    for r in range(size - 1, -1, -1):
        acc = x[r]
        for j in range(r + 1, size):
            acc -= K[r, j] * x[j]
        x[r] = acc / K[r, r]


# Vector pieces as plain loops: numba compiles an array expression or a slice assignment into a
# broadcasting kernel with a formatted shape error (seconds of compilation each); these are not.
@numba.njit(cache=True, error_model="numpy")
def mat_vec(M, x, out) -> None:
    """out = M x."""
    for r in range(M.shape[0]):
        acc = 0.0
        for k in range(M.shape[1]):
            acc += M[r, k] * x[k]
        out[r] = acc


@numba.njit(cache=True, error_model="numpy")
def mat_t_vec(M, x, out) -> None:
    """out = M^T x."""
    for k in range(M.shape[1]):
        acc = 0.0
        for r in range(M.shape[0]):
            acc += M[r, k] * x[r]
        out[k] = acc


@numba.njit(cache=True, error_model="numpy")
def max_abs(x, size) -> float:
    """max |x[:size]| (NaN if any is NaN)."""
    big = 0.0
    for k in range(size):
        a = abs(x[k])
        if a != a:
            return a
        big = max(big, a)
    return big


@numba.njit(cache=True, error_model="numpy")
def dot(x, y, size) -> float:
    """x[:size] . y[:size]."""
    acc = 0.0
    for k in range(size):
        acc += x[k] * y[k]
    return acc


@numba.njit(cache=True, error_model="numpy")
def all_finite(x) -> bool:
    for k in range(x.size):
        if not math.isfinite(x[k]):
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def axpy(a, x, y) -> None:
    """y += a x."""
    for k in range(y.size):
        y[k] += a * x[k]


@numba.njit(cache=True, error_model="numpy")
def copy_into(dst, src) -> None:
    for k in range(dst.size):
        dst[k] = src[k]
