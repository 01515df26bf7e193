"""A primal-dual interior-point method for the allocation's second-order cone programs,
compiled with numba and written for their structure (stages 2 and 3 of :mod:`.min_power`).

    minimise  c^T x   subject to   E x = b,   G x + s = h,   s in K

after the algorithm of CVXOPT's ``coneqp`` (Vandenberghe, "The CVXOPT linear and quadratic cone
program solvers", 2010): an infeasible start, Nesterov-Todd scaling recomputed from (s, z) each
iteration, and Mehrotra's predictor-corrector with the second-order correction ds_a o dz_a.

The structure: rotor i owns x_i = (t_i, U_i) (4 entries) and eight rows of s,

    s_i = (1 - t_i;  t_i, U_ix, U_iy, U_iz;  c U_iz, U_ix, U_iy)   in  R+ x Q^4 x Q^3

(thrust limit t_i <= 1, power epigraph ||U_i|| <= t_i, tilt cone ||U_ixy|| <= c U_iz), cost
t_i; then ``ne`` extra variables v >= 0 (each one R+ row, s = v) with costs ``extra_cost``.
E = [0 A_1 ... 0 A_n  E_v]: the exact form has ne = 0 (A U = B); the exact-penalty form of
stage 3 has v = (v+, v-) (12), E_v = [-I I], A U - v+ + v- = B, cost w^T (v+ + v-), i.e.
sum ||U_i|| + sum_j w_j |(A U - B)_j| at the optimum.  Every G_i (8 x 4) is the same, and no
row of G couples two rotors: the Newton system's H = G^T W^-2 G is block diagonal (4 x 4 per
rotor, 1 x 1 per extra), so each iteration is n small factorisations plus the 6 x 6 Schur
complement S = E H^-1 E^T.  The caller runs the loop (:func:`start`, :func:`residuals`, :func:`newton_step`).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .small_linalg import all_finite, axpy, copy_into, dot, lu_factor, lu_solve, max_abs

STEP = 0.99             # fraction of the step to the cone boundary
ROWS = 8                # slack rows per rotor: R+ (1), Q^4 (4), Q^3 (3)


# ---------------------------------------------------------------- the operators of the program
@numba.njit(cache=True, error_model="numpy")
def g_mul(x, n, ne, c, out) -> None:
    """out = G x."""
    for i in range(n):
        t, ux, uy, uz = x[4 * i], x[4 * i + 1], x[4 * i + 2], x[4 * i + 3]
        o = ROWS * i
        out[o], out[o + 1], out[o + 2], out[o + 3], out[o + 4] = t, -t, -ux, -uy, -uz
        out[o + 5], out[o + 6], out[o + 7] = -c * uz, -ux, -uy
    for j in range(ne):
        out[ROWS * n + j] = -x[4 * n + j]


@numba.njit(cache=True, error_model="numpy")
def gt_mul(z, n, ne, c, out) -> None:
    """out = G^T z."""
    for i in range(n):
        o = ROWS * i
        out[4 * i] = z[o] - z[o + 1]
        out[4 * i + 1] = -z[o + 2] - z[o + 6]
        out[4 * i + 2] = -z[o + 3] - z[o + 7]
        out[4 * i + 3] = -z[o + 4] - c * z[o + 5]
    for j in range(ne):
        out[4 * n + j] = -z[ROWS * n + j]


@numba.njit(cache=True, error_model="numpy")
def e_mul(As, x, n, ne, out) -> None:
    """out (6) = E x."""
    for r in range(6):
        acc = 0.0
        for i in range(n):
            acc += As[r, 3 * i] * x[4 * i + 1] + As[r, 3 * i + 1] * x[4 * i + 2] + As[r, 3 * i + 2] * x[4 * i + 3]
        if ne:
            acc += x[4 * n + 6 + r] - x[4 * n + r]
        out[r] = acc


@numba.njit(cache=True, error_model="numpy")
def et_mul(As, y, n, ne, out) -> None:
    """out = E^T y."""
    for i in range(n):
        out[4 * i] = 0.0
        for k in range(3):
            acc = 0.0
            for r in range(6):
                acc += As[r, 3 * i + k] * y[r]
            out[4 * i + 1 + k] = acc
    if ne:
        for r in range(6):
            out[4 * n + r], out[4 * n + 6 + r] = -y[r], y[r]


@numba.njit(cache=True, error_model="numpy")
def _h(n, ne):
    h = np.zeros(ROWS * n + ne)
    for i in range(n):
        h[ROWS * i] = 1.0
    return h


# ---------------------------------------------------------------- cone algebra on the layout
@numba.njit(cache=True, error_model="numpy")
def _cones(n, ne):
    """(offset, dimension) of every cone in s: R+ rows as dimension 1."""
    out = np.empty((3 * n + ne, 2), np.int64)
    for i in range(n):
        out[3 * i, 0], out[3 * i, 1] = ROWS * i, 1
        out[3 * i + 1, 0], out[3 * i + 1, 1] = ROWS * i + 1, 4
        out[3 * i + 2, 0], out[3 * i + 2, 1] = ROWS * i + 5, 3
    for j in range(ne):
        out[3 * n + j, 0], out[3 * n + j, 1] = ROWS * n + j, 1
    return out


@numba.njit(cache=True, error_model="numpy")
def identity(cones, size):
    e = np.zeros(size)
    for q in range(cones.shape[0]):
        e[cones[q, 0]] = 1.0
    return e


@numba.njit(cache=True, error_model="numpy")
def product(cones, u, v, out) -> None:
    """out = u o v: elementwise on R+, (u^T v, u0 v1 + v0 u1) on each Q^k."""
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        acc = 0.0
        for j in range(k):
            acc += u[o + j] * v[o + j]
        for j in range(1, k):
            out[o + j] = u[o] * v[o + j] + v[o] * u[o + j]
        out[o] = acc


@numba.njit(cache=True, error_model="numpy")
def divide(cones, lam, v, out) -> None:
    """out = u with lam o u = v."""
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        if k == 1:
            out[o] = v[o] / lam[o]
            continue
        det, dot = lam[o] * lam[o], lam[o] * v[o]
        for j in range(1, k):
            det -= lam[o + j] * lam[o + j]
            dot -= lam[o + j] * v[o + j]
        u0 = dot / det
        for j in range(1, k):
            out[o + j] = (v[o + j] - u0 * lam[o + j]) / lam[o]
        out[o] = u0


@numba.njit(cache=True, error_model="numpy")
def interior_shift(cones, v) -> float:
    """The largest 'negative eigenvalue' of v: max over cones of -v (R+) or ||v1|| - v0."""
    worst = -math.inf
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        tail = 0.0
        for j in range(1, k):
            tail += v[o + j] * v[o + j]
        worst = max(worst, math.sqrt(tail) - v[o])
    return worst


@numba.njit(cache=True, error_model="numpy")
def max_step(cones, lam, d) -> float:
    """The largest t with lam + t d in K (inf if unbounded), lam in the interior.  On Q^k, with
    lam scaled to J-norm 1, t = 1 / max(0, ||rho1|| - rho0) where rho = P(lam^-1/2) d."""
    worst = 0.0
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        if k == 1:
            worst = max(worst, -d[o] / lam[o])
            continue
        nrm = lam[o] * lam[o]
        for j in range(1, k):
            nrm -= lam[o + j] * lam[o + j]
        if not nrm > 0.0:                  # lam on the cone's boundary by rounding: no step (a breakdown)
            return 0.0
        nrm = math.sqrt(nrm)
        a0, b0 = lam[o] / nrm, d[o] / nrm
        r0 = a0 * b0
        for j in range(1, k):
            r0 -= lam[o + j] * d[o + j] / (nrm * nrm)
        f = (r0 + b0) / (a0 + 1.0)
        r1 = 0.0
        for j in range(1, k):
            x = d[o + j] / nrm - f * lam[o + j] / nrm
            r1 += x * x
        worst = max(worst, math.sqrt(r1) - r0)
    return math.inf if worst <= 0.0 else 1.0 / worst


@numba.njit(cache=True, error_model="numpy")
def scaling(cones, s, z, W, Winv) -> bool:
    """Nesterov-Todd scaling of (s, z) as explicit blocks: W[q] (k x k, top-left) for cone q,
    W z = W^-1 s = lambda.  R+: sqrt(s/z).  Q^k: W = beta (2 w w^T - J), W^-1 = (2 Jw (Jw)^T -
    J) / beta, beta = (s^T J s / z^T J z)^(1/4), w the scaling point: v = (s_ + J z_) / (2 gamma)
    (s_, z_ of J-norm 1, gamma^2 = (1 + s_^T z_) / 2) maps z_ to s_, w = v^(1/2) (the Jordan
    square root), so W^2 z = s.  False if (s, z) left the interior (not finite)."""
    w = np.empty(4)
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        if k == 1:
            W[q, 0, 0] = math.sqrt(s[o] / z[o])
            Winv[q, 0, 0] = 1.0 / W[q, 0, 0]
            continue
        ns, nz = s[o] * s[o], z[o] * z[o]
        for j in range(1, k):
            ns -= s[o + j] * s[o + j]
            nz -= z[o + j] * z[o + j]
        ns, nz = math.sqrt(ns), math.sqrt(nz)
        dot = 0.0
        for j in range(k):
            dot += s[o + j] * z[o + j] / (ns * nz)
        gamma = math.sqrt(0.5 * (1.0 + dot))
        w[0] = (s[o] / ns + z[o] / nz) / (2.0 * gamma)
        for j in range(1, k):
            w[j] = (s[o + j] / ns - z[o + j] / nz) / (2.0 * gamma)
        root = math.sqrt(2.0 * (w[0] + 1.0))
        w[0] += 1.0
        for j in range(k):
            w[j] /= root
        beta = math.sqrt(ns / nz)
        for r in range(k):
            for j in range(k):
                jr, jj = (1.0 if r == 0 else -1.0), (1.0 if j == 0 else -1.0)
                J = (1.0 if r == 0 else -1.0) if r == j else 0.0
                W[q, r, j] = beta * (2.0 * w[r] * w[j] - J)
                Winv[q, r, j] = (2.0 * jr * w[r] * jj * w[j] - J) / beta
        if not math.isfinite(beta + w[0]):
            return False
    return True


@numba.njit(cache=True, error_model="numpy")
def apply(cones, W, v, out) -> None:
    """out = W v for the block-diagonal W of :func:`scaling` (W or W^-1)."""
    for q in range(cones.shape[0]):
        o, k = cones[q, 0], cones[q, 1]
        for r in range(k):
            acc = 0.0
            for j in range(k):
                acc += W[q, r, j] * v[o + j]
            out[o + r] = acc


# ---------------------------------------------------------------- the interior-point method
@numba.njit(cache=True, error_model="numpy")
def factor(As, c, n, ne, cones, W, Winv):
    """The Newton matrix for the scaling (W, W^-1): M = W^-1 G per rotor (8 x 4), H = M^T M
    per rotor, LU-factored (the extras' H^-1 is d2 = W^2 of their R+ rows), HE = H^-1 E^T and
    the Schur complement S = E H^-1 E^T, LU-factored.  ok is False if a block is singular."""
    nx = 4 * n + ne
    G = np.zeros((ROWS, 4))
    G[0, 0], G[1, 0], G[2, 1], G[3, 2], G[4, 3] = 1.0, -1.0, -1.0, -1.0, -1.0
    G[5, 3], G[6, 1], G[7, 2] = -c, -1.0, -1.0
    M = np.zeros((n, ROWS, 4))
    H = np.empty((n, 4, 4))
    piv = np.empty((n, 4), np.int64)
    HE = np.zeros((nx, 6))
    S = np.zeros((6, 6))
    spiv = np.empty(6, np.int64)
    d2 = np.empty(ne)
    ok = True
    for i in range(n):
        for q, off in ((3 * i, 0), (3 * i + 1, 1), (3 * i + 2, 5)):
            k = cones[q, 1]
            for a in range(k):
                for col in range(4):
                    acc = 0.0
                    for j in range(k):
                        acc += Winv[q, a, j] * G[off + j, col]
                    M[i, off + a, col] = acc
        for a in range(4):
            for col in range(4):
                acc = 0.0
                for r in range(ROWS):
                    acc += M[i, r, a] * M[i, r, col]
                H[i, a, col] = acc
        ok = ok and lu_factor(H[i], piv[i], 4)
    if not ok:
        return False, M, H, piv, HE, S, spiv, d2
    col = np.empty(4)
    for i in range(n):
        for r in range(6):
            col[0], col[1], col[2], col[3] = 0.0, As[r, 3 * i], As[r, 3 * i + 1], As[r, 3 * i + 2]
            lu_solve(H[i], piv[i], col, 4)
            for k in range(4):
                HE[4 * i + k, r] = col[k]
    for j in range(ne):
        d2[j] = W[3 * n + j, 0, 0] ** 2
        HE[4 * n + j, j % 6] = -d2[j] if j < 6 else d2[j]
    for r in range(6):
        for k in range(6):
            acc = 0.0
            for i in range(n):
                acc += As[r, 3 * i] * HE[4 * i + 1, k] + As[r, 3 * i + 1] * HE[4 * i + 2, k] \
                    + As[r, 3 * i + 2] * HE[4 * i + 3, k]
            S[r, k] = acc
    for j in range(ne):
        S[j % 6, j % 6] += d2[j]
    ok = lu_factor(S, spiv, 6)
    return ok, M, H, piv, HE, S, spiv, d2


@numba.njit(cache=True, error_model="numpy")
def kkt_solve(As, n, ne, W, fac, bx, by, bzw, x, y, zw) -> None:
    """The solution of [0 E^T G^T; E 0 0; G 0 -W^T W][x; y; z] = [bx; by; bz] with bzw = W^-1 bz
    and the factorisation ``fac`` of :func:`factor`: H x + E^T y = rhs = bx + M^T bzw,
    E x = by, so S y = E H^-1 rhs - by, x = H^-1 rhs - HE y, and zw = W z = M x - bzw."""
    _, M, H, piv, HE, S, spiv, d2 = fac
    nx = 4 * n + ne
    hr = np.empty(nx)
    for i in range(n):
        for col in range(4):
            acc = bx[4 * i + col]
            for r in range(ROWS):
                acc += M[i, r, col] * bzw[ROWS * i + r]
            hr[4 * i + col] = acc
        lu_solve(H[i], piv[i], hr[4 * i:4 * i + 4], 4)
    for j in range(ne):
        hr[4 * n + j] = (bx[4 * n + j] - bzw[ROWS * n + j] / W[3 * n + j, 0, 0]) * d2[j]
    e_mul(As, hr, n, ne, y)
    for r in range(6):
        y[r] -= by[r]
    lu_solve(S, spiv, y, 6)
    for j in range(nx):
        acc = 0.0
        for r in range(6):
            acc += HE[j, r] * y[r]
        x[j] = hr[j] - acc
    for i in range(n):
        for r in range(ROWS):
            acc = 0.0
            for col in range(4):
                acc += M[i, r, col] * x[4 * i + col]
            zw[ROWS * i + r] = acc - bzw[ROWS * i + r]
    for j in range(ne):
        zw[ROWS * n + j] = -x[4 * n + j] / W[3 * n + j, 0, 0] - bzw[ROWS * n + j]


@numba.njit(cache=True, error_model="numpy")
def start(As, c, b, n, ne, cost, cones, x, y, s, z) -> bool:
    """The starting point: the KKT system with W = I, [0 E^T G^T; E 0 0; G 0 -I][x; y; z] =
    [-c; b; h] (z = G x - h), then s = -z, and each of s and z shifted into the interior
    along the identity where it is not inside."""
    nq, size = cones.shape[0], ROWS * n + ne
    W = np.zeros((nq, 4, 4))
    for q in range(nq):
        for j in range(cones[q, 1]):
            W[q, j, j] = 1.0
    fac = factor(As, c, n, ne, cones, W, W)
    if not fac[0]:
        return False
    mcost = np.empty(4 * n + ne)
    for k in range(mcost.size):
        mcost[k] = -cost[k]
    kkt_solve(As, n, ne, W, fac, mcost, b, _h(n, ne), x, y, z)
    e = identity(cones, size)
    for k in range(size):
        s[k] = -z[k]
    for v in (s, z):
        t = interior_shift(cones, v)
        if t >= -1e-8 * max(1.0, math.sqrt(dot(v, v, size))):
            axpy(1.0 + t, e, v)
    return all_finite(x) and all_finite(z)


@numba.njit(cache=True, error_model="numpy")
def residuals(As, c, b, n, ne, cost, x, y, s, z, rx, ry, rz, tol):
    """rx = c + G^T z + E^T y, ry = E x - b, rz = G x + s - h; returns (converged, gap, score):
    score the largest of the relative primal and dual residuals and the relative gap, converged
    when it is below tol."""
    nx, size = 4 * n + ne, ROWS * n + ne
    tmp = np.empty(nx)
    gt_mul(z, n, ne, c, rx)
    et_mul(As, y, n, ne, tmp)
    for k in range(nx):
        rx[k] += tmp[k] + cost[k]
    e_mul(As, x, n, ne, ry)
    for k in range(6):
        ry[k] -= b[k]
    g_mul(x, n, ne, c, rz)
    for k in range(size):
        rz[k] += s[k]
    for i in range(n):
        rz[ROWS * i] -= 1.0                                  # h
    gap = dot(s, z, size)
    pres = max(max_abs(rz, size), max_abs(ry, 6)) / (1.0 + max(1.0, max_abs(b, 6)))
    dres = max_abs(rx, nx) / (1.0 + max_abs(cost, nx))
    pcost = dot(cost, x, nx)
    score = max(pres, dres, gap / max(1.0, abs(pcost)))
    return score <= tol, gap, score


@numba.njit(cache=True, error_model="numpy")
def newton_step(As, c, n, ne, cones, x, y, s, z, rx, ry, rz, mu) -> bool:
    """One predictor-corrector step from (x, y, s, z) in place; False (nothing changed) on a
    breakdown (singular or non-finite)."""
    nq, size, nx = cones.shape[0], ROWS * n + ne, 4 * n + ne
    W, Winv = np.zeros((nq, 4, 4)), np.zeros((nq, 4, 4))
    if not scaling(cones, s, z, W, Winv):
        return False
    lam = np.empty(size)
    apply(cones, W, z, lam)
    fac = factor(As, c, n, ne, cones, W, Winv)
    if not fac[0]:
        return False
    e = identity(cones, size)
    bs, v, bzw, tmp = np.empty(size), np.empty(size), np.empty(size), np.empty(size)
    dx, dy, dzw, dsw = np.empty(nx), np.empty(6), np.empty(size), np.empty(size)
    ds_a, dz_a = np.empty(size), np.empty(size)
    mrx, mry = np.empty(nx), np.empty(6)
    for k in range(nx):
        mrx[k] = -rx[k]
    for k in range(6):
        mry[k] = -ry[k]
    for k in range(size):
        v[k] = -rz[k]
    apply(cones, Winv, v, tmp)                       # W^-1 (-rz)
    sigma, step = 0.0, 0.0
    for corrector in range(2):
        product(cones, lam, lam, bs)
        if corrector:
            product(cones, ds_a, dz_a, v)
            for k in range(size):
                bs[k] = sigma * mu * e[k] - v[k] - bs[k]
        else:
            for k in range(size):
                bs[k] = -bs[k]
        divide(cones, lam, bs, v)                    # W^-1 ds + W dz = v
        for k in range(size):
            bzw[k] = tmp[k] - v[k]
        kkt_solve(As, n, ne, W, fac, mrx, mry, bzw, dx, dy, dzw)
        for k in range(size):
            dsw[k] = v[k] - dzw[k]
        step = min(max_step(cones, lam, dsw), max_step(cones, lam, dzw))
        if not corrector:
            sigma = (1.0 - min(1.0, step)) ** 3
            copy_into(ds_a, dsw)
            copy_into(dz_a, dzw)
    t = min(1.0, STEP * step)
    apply(cones, W, dsw, bs)                          # ds
    apply(cones, Winv, dzw, v)                        # dz
    if not (all_finite(dx) and all_finite(dy) and all_finite(bs) and all_finite(v) and math.isfinite(t) and t > 0.0):
        return False
    axpy(t, dx, x)
    axpy(t, dy, y)
    axpy(t, bs, s)
    axpy(t, v, z)
    return True
