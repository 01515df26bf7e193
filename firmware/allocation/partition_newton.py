"""Stage 1 of the minimum-power allocation (:mod:`.min_power`): Newton's method on the rotor
partition, with the duality-gap certificate, compiled with numba.

The problem data (all in scaled units: thrust_max 1, torque rows divided by the arm scale),
built once by :class:`.min_power.MinPowerSolver`:

    Mr (n, 9)          the torque block M_i of A_i = [I; M_i], row-major
    Gm (n, 6, 6)       A_i A_i^T
    As (6, 3n)         A
    pinv_tab (2^n, 3n, 6)  for each set of rotors (bit i: rotor i), the pseudo-inverse of A's
                       columns of those rotors, embedded in 3n rows (zeros elsewhere): the
                       least-norm move of the rotors in between onto A U = B
    cone (3,)          c = tan(cone), sin(cone), cos(cone)

Dual pieces at y: g_i = A_i^T y, h_i = ||Pi_K(g_i)|| and d_i = Pi_K(g_i)/h_i (inside the tilt
cone K: g_i / ||g_i||; beyond it: on its surface), phi(y) = B^T y - sum max(0, h_i - 1), a lower
bound on the optimal power for every y.  Each rotor is OFF (h_i <= 1), BETWEEN (U_i = rho_i d_i,
h_i = 1) or FULL (U_i = d_i, h_i >= 1); for a partition, Newton on

    F(y, rho) = [sum_i w_i A_i d_i(y) - B;  h_i(y) - 1 - mu rho_i (i BETWEEN)] = 0

with w_i = rho_i (BETWEEN), 1 (FULL), 0 (OFF), whose Jacobian is
[[sum w_i A_i D_i A_i^T, Q], [Q^T, -mu I]], D_i = dd_i/dg_i: inside the cone (I - d d^T)/h,
on its surface (sin/a) t t^T (t the azimuth direction, a = ||g_ixy||).  A rotor whose rho or h
leaves its set switches (a primal-dual active-set method): all such rotors at once, until a
partition comes back (a cycle), then one per step; a start that stalls is given up
(CYCLE_WINDOW, STALL_STEPS).  A result is returned only when certified (:func:`certify`).
The starts without a warm one are in :mod:`.cold_starts`.
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .small_linalg import copy_into, dot, lu_factor, lu_solve, mat_vec, max_abs

OFF, BETWEEN, FULL = 0, 1, 2
RESIDUAL_TOL = 1e-13            # |Newton residual| (scaled): converged (certified or given up)
CERTIFY_FROM = 1e-6             # the certificate is tried from this residual on (power error ~ its square)
SWITCH_TOL = 1e-10              # rho or h this far beyond its set switches the rotor
LIMIT_TOL = 1e-12               # limits met to this (units of thrust_max) in a certified result
GAP_TOL = 1e-8                  # certified: power - phi(y) <= GAP_TOL max(1, power)
RHO_STEP_CAP = 0.5              # largest change of a rho in one Newton step
#: largest change of y in one Newton step, relative to max(1, ||y||): a trust region.  A rotor at
#: full thrust makes U_i = d_i, which depends on the direction of g_i = A_i^T y only, so with
#: several full the Newton matrix is near singular along y, and an uncapped step threw y to
#: 1e11 (the optimum's is about 1), where the line search's last trial was taken: of 1000
#: random feasible wrenches (seed 1) 131 (vt3) and 136 (vt6) cold starts failed so in 40 steps
#: uncapped, 9 and 72 capped (10 and 102 in NEWTON_STEPS_COLD)
Y_STEP_CAP = 0.5
LINE_SEARCH_HALVINGS = 8
#: partitions remembered per call: a switch back to one of them is a cycle, and from then on one
#: rotor switches per step (the one furthest beyond its set).  Switching every violating rotor at
#: once cycled with period 3-5 on vt6's degenerate faces (several rotors in between, others at
#: h_i = 1 with rho_i = 0) until the step bound: of 400 random feasible wrenches (seed 1) 12 left
#: both cold starts so and went to stage 2; switching one at a time settles all 12
CYCLE_WINDOW = 8
#: a start is given up after this many consecutive steps with neither a decrease of ||F|| nor a
#: switch: a rotor in between at rho_i = 0 takes its curvature out of the Newton matrix, which is
#: then near singular, its step no descent direction, and the start sat at one point for the rest
#: of its 24 steps (vt3: 2 of 400 random feasible wrenches, whose second start then took 7-9)
STALL_STEPS = 3


@numba.njit(cache=True, error_model="numpy")
def terms(Mr, cone, y, h, Q, inside, P, side) -> None:
    """Per rotor at g_i = A_i^T y: h_i, q_i = A_i d_i (6), and the curvature of d_i (inside the
    cone: inside_i = 1/h_i, D_i = (G_i - q_i q_i^T)/h_i in A-space; on its surface: side_i =
    sin/a and P_i = A_i t_i, D_i = side_i P_i P_i^T)."""
    c, sn, cs = cone[0], cone[1], cone[2]
    f0, f1, f2, t0, t1, t2 = y[0], y[1], y[2], y[3], y[4], y[5]
    for i in range(Mr.shape[0]):
        m = Mr[i]
        gx = f0 + m[0] * t0 + m[3] * t1 + m[6] * t2
        gy = f1 + m[1] * t0 + m[4] * t1 + m[7] * t2
        gz = f2 + m[2] * t0 + m[5] * t1 + m[8] * t2
        a = math.sqrt(gx * gx + gy * gy)                 # not hypot (g is O(1)): vt3 0.46 -> 0.21 us a residual
        h[i] = inside[i] = side[i] = 0.0
        for k in range(6):
            Q[i, k] = P[i, k] = 0.0
        if a <= c * gz:                                  # inside the cone (a = 0, gz >= 0 too)
            hh = math.sqrt(a * a + gz * gz)
            if hh == 0.0:
                continue
            dx, dy, dz = gx / hh, gy / hh, gz / hh
            inside[i] = 1.0 / hh
        elif c * a <= -gz:                               # in the polar cone: Pi_K g = 0
            continue
        else:                                            # beyond the tilt limit: its surface
            hh = sn * a + cs * gz
            dx, dy, dz = sn * gx / a, sn * gy / a, cs
            tx, ty = -gy / a, gx / a
            side[i] = sn / a
            P[i, 0], P[i, 1] = tx, ty
            P[i, 3], P[i, 4], P[i, 5] = m[0] * tx + m[1] * ty, m[3] * tx + m[4] * ty, m[6] * tx + m[7] * ty
        h[i] = hh
        Q[i, 0], Q[i, 1], Q[i, 2] = dx, dy, dz
        Q[i, 3] = m[0] * dx + m[1] * dy + m[2] * dz
        Q[i, 4] = m[3] * dx + m[4] * dy + m[5] * dz
        Q[i, 5] = m[6] * dx + m[7] * dy + m[8] * dz


@numba.njit(cache=True, error_model="numpy")
def phi(b, y, h) -> float:
    """The dual function phi(y) = B^T y - sum_i max(0, h_i - 1)."""
    out = 0.0
    for k in range(6):
        out += b[k] * y[k]
    for i in range(h.size):
        if h[i] > 1.0:
            out -= h[i] - 1.0
    return out


@numba.njit(cache=True, error_model="numpy")
def within_limits(U, c) -> float:
    """sum ||U_i|| if every U_i is finite and within both limits, else -1."""
    power = 0.0
    for i in range(U.shape[0]):
        a = math.sqrt(U[i, 0] * U[i, 0] + U[i, 1] * U[i, 1])
        nrm = math.sqrt(a * a + U[i, 2] * U[i, 2])
        if not (nrm <= 1.0 + LIMIT_TOL and a - c * U[i, 2] <= LIMIT_TOL):       # NaN fails too
            return -1.0
        power += nrm
    return power


@numba.njit(cache=True, error_model="numpy")
def certify(As, pinv_tab, c, b, y, U, part, h, r, move) -> float:
    """U moved onto A U = B by the rotors in between (least-norm), in place; its power if it
    then meets the limits and A U = B to LIMIT_TOL and its gap to phi(y) is within GAP_TOL,
    else -1.  r (6) and move (3n) are scratch."""
    n = U.shape[0]
    Uf = U.reshape(3 * n)
    mat_vec(As, Uf, r)
    for k in range(6):
        r[k] -= b[k]
    mask = 0
    for i in range(n):
        if part[i] == BETWEEN:
            mask |= 1 << i
    if mask:
        mat_vec(pinv_tab[mask], r, move)
        for k in range(3 * n):
            Uf[k] -= move[k]
    power = within_limits(U, c)
    if power < 0.0:
        return -1.0
    mat_vec(As, Uf, r)
    for k in range(6):
        r[k] -= b[k]
    if max_abs(r, 6) > LIMIT_TOL:
        return -1.0
    return power if power - phi(b, y, h) <= GAP_TOL * max(1.0, power) else -1.0


@numba.njit(cache=True, error_model="numpy")
def thrusts(Q, part, rho, U) -> None:
    """U_i = w_i d_i from the partition (d_i = the first three entries of q_i)."""
    for i in range(U.shape[0]):
        w = min(max(rho[i], 0.0), 1.0) if part[i] == BETWEEN else (1.0 if part[i] == FULL else 0.0)
        for k in range(3):
            U[i, k] = w * Q[i, k]


@numba.njit(cache=True, error_model="numpy")
def residual(Mr, cone, b, y, part, rho, mu, F, h, Q, inside, P, side, w, mid) -> int:
    """F(y, rho) into F[:6 + m] (and the terms at y); returns m, the rotors in between
    (their indices in mid[:m])."""
    terms(Mr, cone, y, h, Q, inside, P, side)
    n, m = Mr.shape[0], 0
    for i in range(n):
        w[i] = rho[i] if part[i] == BETWEEN else (1.0 if part[i] == FULL else 0.0)
        if part[i] == BETWEEN:
            mid[m] = i
            m += 1
    for k in range(6):
        acc = -b[k]
        for i in range(n):
            acc += Q[i, k] * w[i]
        F[k] = acc
    for j in range(m):
        F[6 + j] = h[mid[j]] - 1.0 - mu * rho[mid[j]]
    return m


@numba.njit(cache=True, error_model="numpy")
def newton_step(Gm, F, Q, inside, P, side, w, mid, m, mu, K, piv, step, y) -> bool:
    """The Newton step of the partition system into step[:6 + m] at y; False if it is singular
    or not finite.  rho moves by at most RHO_STEP_CAP, y by at most Y_STEP_CAP max(1, ||y||)."""
    n, size = Q.shape[0], 6 + m
    for r in range(size):
        for k in range(size):
            K[r, k] = 0.0
    for i in range(n):
        wi, ws = w[i] * inside[i], w[i] * side[i]
        if wi == 0.0 and ws == 0.0:
            continue
        for r in range(6):                                # the upper triangle (K is symmetric)
            if ws == 0.0:
                for k in range(r, 6):
                    K[r, k] += wi * (Gm[i, r, k] - Q[i, r] * Q[i, k])
            else:
                for k in range(r, 6):
                    K[r, k] += wi * (Gm[i, r, k] - Q[i, r] * Q[i, k]) + ws * P[i, r] * P[i, k]
    for r in range(6):
        for k in range(r + 1, 6):
            K[k, r] = K[r, k]
    for j in range(m):
        for k in range(6):
            K[k, 6 + j] = K[6 + j, k] = Q[mid[j], k]
        K[6 + j, 6 + j] = -mu
    for k in range(6):
        K[k, k] += 1e-12                                  # y may be undetermined (a lone rotor)
    for k in range(size):
        step[k] = -F[k]
    if not lu_factor(K, piv, size):
        return False
    lu_solve(K, piv, step, size)
    big, total = 0.0, 0.0
    for k in range(size):
        total += step[k] * step[k]
        if k >= 6:
            big = max(big, abs(step[k]))
    if not math.isfinite(total):
        return False
    scale = 1.0
    if big > RHO_STEP_CAP:
        scale = RHO_STEP_CAP / big
    ny = math.sqrt(dot(step, step, 6)) * scale
    cap = Y_STEP_CAP * max(1.0, math.sqrt(dot(y, y, 6)))
    if ny > cap:
        scale *= cap / ny
    if scale < 1.0:
        for k in range(size):
            step[k] *= scale
    return True


@numba.njit(cache=True, error_model="numpy")
def switch(part, rho, h, mu, single) -> bool:
    """Move every rotor whose rho or h left its set to the neighbouring set (only the one furthest
    beyond, if ``single``); True if any moved."""
    pick, worst = -1, 0.0
    for i in range(part.size):
        if part[i] == BETWEEN:
            beyond = max(-rho[i], rho[i] - 1.0) - SWITCH_TOL
        elif part[i] == OFF:
            beyond = h[i] - 1.0 - SWITCH_TOL
        else:
            beyond = 1.0 + mu - SWITCH_TOL - h[i]
        if beyond > worst:
            pick, worst = i, beyond
        if beyond > 0.0 and not single:
            _move(part, rho, i)
    if single and pick >= 0:
        _move(part, rho, pick)
    return pick >= 0


@numba.njit(cache=True, error_model="numpy")
def _move(part, rho, i) -> None:
    if part[i] == BETWEEN:
        part[i], rho[i] = (OFF, 0.0) if rho[i] < 0.0 else (FULL, 1.0)
    else:
        part[i], rho[i] = BETWEEN, (0.0 if part[i] == OFF else 1.0)


@numba.njit(cache=True, error_model="numpy")
def workspace_size(n) -> int:
    """The length of :func:`workspace`'s array for n rotors."""
    return 2 * (6 + n) + 4 * n + 6 + n + 2 * 6 * n + (6 + n) ** 2 + 6 + 3 * n + n + n + (6 + n) + CYCLE_WINDOW


@numba.njit(cache=True, error_model="numpy")
def workspace(work, n):
    """Stage 1's scratch arrays as views of ``work`` (float64, :func:`workspace_size` long, kept by the
    caller from call to call): (F, step, h, inside, side, w, yt, rt, Q, P, K, r, move, part, mid, piv,
    seen), the last four int64 (their float slots reinterpreted).  Numba allocates every np.empty on the
    heap: 16-20 allocations a call were 0.3 us of a warm call hot, and touched as many more cache lines
    where the caches are cold (a 300 Hz loop's, between its other work)."""
    o = 0
    F = work[o:o + 6 + n]
    o += 6 + n
    step = work[o:o + 6 + n]
    o += 6 + n
    h, inside, side, w = work[o:o + n], work[o + n:o + 2 * n], work[o + 2 * n:o + 3 * n], work[o + 3 * n:o + 4 * n]
    o += 4 * n
    yt, rt = work[o:o + 6], work[o + 6:o + 6 + n]
    o += 6 + n
    Q, P = work[o:o + 6 * n].reshape(n, 6), work[o + 6 * n:o + 12 * n].reshape(n, 6)
    o += 12 * n
    K = work[o:o + (6 + n) ** 2].reshape(6 + n, 6 + n)
    o += (6 + n) ** 2
    r, move = work[o:o + 6], work[o + 6:o + 6 + 3 * n]
    o += 6 + 3 * n
    ints = work[o:].view(np.int64)
    part, mid, piv, seen = ints[:n], ints[n:2 * n], ints[2 * n:3 * n + 6], ints[3 * n + 6:3 * n + 6 + CYCLE_WINDOW]
    return F, step, h, inside, side, w, yt, rt, Q, P, K, r, move, part, mid, piv, seen


@numba.njit(cache=True, error_model="numpy")
def partition_newton(Mr, Gm, As, pinv_tab, cone, b, y, part, rho, mus, max_steps, residual_max, U, ws):
    """Newton on the partition system for each mu of ``mus`` in turn, from (y, part, rho),
    switching rotors between OFF / BETWEEN / FULL; gives up at once if the start's residual
    exceeds ``residual_max`` (a warm start from an unrelated wrench).  Returns (certified,
    steps); when certified, U (n, 3) is the result and (y, part, rho) its state (the next warm
    start).  y, part, rho are changed in place either way; ``ws`` is :func:`workspace`'s scratch."""
    n = Mr.shape[0]
    F, step, h, inside, side, w, yt, rt, Q, P, K, r, move, _, mid, piv, seen = ws
    for j in range(CYCLE_WINDOW):
        seen[j] = -1                                     # the last partitions' codes (a ring)
    steps, single, stall, count = 0, False, 0, 0
    for kmu in range(mus.size):
        mu, last = mus[kmu], kmu == mus.size - 1
        m = residual(Mr, cone, b, y, part, rho, mu, F, h, Q, inside, P, side, w, mid)
        if max_abs(F, 6 + m) > residual_max:
            return False, steps
        while True:
            switched = switch(part, rho, h, mu, single)
            code = kmu
            for i in range(n):
                code = 3 * code + part[i]
            if switched:
                for j in range(CYCLE_WINDOW):
                    single = single or seen[j] == code
            seen[count % CYCLE_WINDOW] = code
            count += 1
            if switched:
                m = residual(Mr, cone, b, y, part, rho, mu, F, h, Q, inside, P, side, w, mid)
            size = max_abs(F, 6 + m)
            if not switched and last and size < CERTIFY_FROM:
                thrusts(Q, part, rho, U)
                if certify(As, pinv_tab, cone[0], b, y, U, part, h, r, move) >= 0.0:
                    return True, steps
            if not switched and size < (RESIDUAL_TOL if last else 1e-6):
                break
            if steps >= max_steps:
                return False, steps
            if not newton_step(Gm, F, Q, inside, P, side, w, mid, m, mu, K, piv, step, y):
                return False, steps
            # backtracking on ||F||^2 (the last trial is taken regardless)
            f0, s, decreased = dot(F, F, 6 + m), 1.0, False
            for _ in range(LINE_SEARCH_HALVINGS):
                for k in range(6):
                    yt[k] = y[k] + s * step[k]
                copy_into(rt, rho)
                for j in range(m):
                    rt[mid[j]] += s * step[6 + j]
                residual(Mr, cone, b, yt, part, rt, mu, F, h, Q, inside, P, side, w, mid)
                if dot(F, F, 6 + m) < f0:
                    decreased = True
                    break
                s *= 0.5
            copy_into(y, yt)
            copy_into(rho, rt)
            steps += 1
            stall = 0 if decreased or switched else stall + 1
            if stall >= STALL_STEPS:
                return False, steps
    return False, steps                                   # converged but not certified
