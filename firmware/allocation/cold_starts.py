"""Stage 1's starts without a warm one (:mod:`.min_power`, in this order): the parallel-thrust closed
form (:func:`parallel`, certified or not taken), then Newton (:func:`.partition_newton.partition_newton`)
from the least-squares thrusts (:func:`cold_start`) and, if that fails, from the force direction
(:func:`force_start`).  Compiled with numba; the scratch is stage 1's (:func:`.partition_newton.workspace`).
"""
from __future__ import annotations

import math

import numba

from .partition_newton import BETWEEN, FULL, OFF, SWITCH_TOL, certify, terms
from .small_linalg import copy_into, lu_factor, lu_solve, mat_t_vec, mat_vec


@numba.njit(cache=True, error_model="numpy")
def parallel(Mr, As, pinv_tab, cone, b, y, part, rho, U, ws) -> bool:
    """Every thrust along F, if the torque allows it: then power = ||F||, the triangle
    inequality's lower bound, so it is optimal, certified by y = (F/||F||, 0) (h_i = 1 for
    all i).  Catches a wrench one rotor makes alone and a hexacopter's hover face at once.
    The split f (A's torque rows along F and sum f = ||F||, 4 equations) is the least-norm one
    over the rotors still in: those it gives a negative thrust are taken out and it is solved
    again (at most n rounds), since with more rotors than equations the least-norm split of a
    wrench one rotor makes alone has negative thrusts (vt6: 100 of the bench's 400 random
    wrenches are of that kind, and went to Newton, 14 steps at p50 and 32 at most).
    On success U, y, part, rho hold the result and its state."""
    n = Mr.shape[0]
    nf = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    if nf == 0.0:
        return False
    u0, u1, u2 = b[0] / nf, b[1] / nf, b[2] / nf
    if math.hypot(u0, u1) > cone[0] * u2:
        return False
    _, z, h, inside, side, fc, rhs, f, Q, P, K, res, move, _, active, piv, _ = ws
    rhs[0], rhs[1], rhs[2], rhs[3] = b[3], b[4], b[5], nf
    count = n
    for i in range(n):
        active[i] = i
    for _ in range(n):
        Mu = K.reshape(K.size)[:4 * count].reshape(4, count)
        for c in range(count):
            m = Mr[active[c]]
            for r in range(3):
                Mu[r, c] = m[3 * r] * u0 + m[3 * r + 1] * u1 + m[3 * r + 2] * u2
            Mu[3, c] = 1.0
        if not least_squares(Mu, rhs[:4], fc[:count], P.reshape(P.size), piv, z[:min(4, count)]):
            return False
        for i in range(n):
            f[i] = 0.0
        kept = 0
        for c in range(count):
            f[active[c]] = fc[c]
            if fc[c] >= -SWITCH_TOL:
                active[kept] = active[c]
                kept += 1
        if kept == count or kept == 0:
            break
        count = kept
    for i in range(n):
        if not -SWITCH_TOL <= f[i] <= 1.0 + SWITCH_TOL:          # NaN fails too
            return False
    y[0], y[1], y[2], y[3], y[4], y[5] = u0, u1, u2, 0.0, 0.0, 0.0
    for i in range(n):
        fi = min(max(f[i], 0.0), 1.0)
        part[i], rho[i] = (BETWEEN if fi > 0.0 else OFF), fi
        U[i, 0], U[i, 1], U[i, 2] = fi * u0, fi * u1, fi * u2
    terms(Mr, cone, y, h, Q, inside, P, side)
    return certify(As, pinv_tab, cone[0], b, y, U, part, h, res, move) >= 0.0


@numba.njit(cache=True, error_model="numpy")
def least_squares(M, rhs, f, scratch, piv, z) -> bool:
    """f = the least-squares (rows >= columns) or least-norm (rows < columns) solution of
    M f = rhs by its normal equations; False if they are singular.  Only a candidate: the
    caller certifies what it makes of it.  scratch (min(rows, cols)^2 at least), piv and z
    (min(rows, cols)) are the caller's."""
    rows, cols = M.shape
    size = min(rows, cols)
    K = scratch[:size * size].reshape(size, size)
    for a in range(size):
        for c in range(size):
            acc = 0.0
            if rows >= cols:
                for r in range(rows):
                    acc += M[r, a] * M[r, c]
            else:
                for k in range(cols):
                    acc += M[a, k] * M[c, k]
            K[a, c] = acc
    if rows >= cols:
        mat_t_vec(M, rhs, z)
    else:
        copy_into(z, rhs)
    if not lu_factor(K, piv, size):
        return False
    lu_solve(K, piv, z, size)
    if rows >= cols:
        copy_into(f, z)
    else:
        mat_t_vec(M, z, f)
    return True


@numba.njit(cache=True, error_model="numpy")
def cold_start(pinv_all, b, y, part, rho, ws) -> None:
    """The least-squares thrusts, their directions fitted by A^T y, every rotor in between
    (full where the least-squares thrust exceeds the limit); in :func:`workspace`'s ``ws``."""
    n = part.size
    U0, unit = ws[12], ws[8].reshape(6 * n)[:3 * n]          # move (3n), Q
    for k in range(3 * n):
        unit[k] = 0.0
    mat_vec(pinv_all, b, U0)
    for i in range(n):
        nrm = math.sqrt(U0[3 * i] ** 2 + U0[3 * i + 1] ** 2 + U0[3 * i + 2] ** 2)
        if nrm > 0.0:
            for k in range(3):
                unit[3 * i + k] = U0[3 * i + k] / nrm
        part[i] = FULL if nrm >= 1.0 else BETWEEN
        rho[i] = min(nrm, 1.0)
    mat_t_vec(pinv_all, unit, y)


@numba.njit(cache=True, error_model="numpy")
def force_start(b, y, part, rho) -> bool:
    """The second cold start: y = (F/||F||, 0) -- the parallel-thrust closed form's dual, h_i = 1
    for every rotor whose tilt cone holds F -- every rotor in between at rho 0.5; False for a
    pure torque (F = 0)."""
    nf = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2])
    if nf == 0.0:
        return False
    for k in range(3):
        y[k], y[3 + k] = b[k] / nf, 0.0
    for i in range(part.size):
        part[i], rho[i] = BETWEEN, 0.5
    return True
