"""The H-quad allocation's saturated path compiled (numba): solver.py's boundary search and
allocator.py's yaw stage (called by :mod:`.hquad_allocate`; in Python, with tens of calls each,
they were most of the 300 Hz cycle's p99 when a command saturates).  The same arithmetic as the Python they
replaced, in the same order (CPython's hypot, min and max from :mod:`.cpython_float`), so the
results are the same floats but for the sextics' roots (:mod:`.hquad_roots`, ~1e-12).

The one-parameter family of solver.py's docstring is an array (:func:`family`):

    [P, Q, F_py, Delta (3), u_1..u_4 = Delta +- N (3 each, rotor order), ylo, yhi, N_a (2), N_b (2),
     singular]

(polynomials highest power first; [ylo, yhi] the window of y the servo stops and the arm reach
allow; |Delta| <= singular A B marks a singular M).  The problem is an array too, [l1, l2, k,
sqrt(l1^2 + k^2), thrust_min, thrust_max, angle_min, angle_max] (solver.problem_array).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .cpython_float import py_hypot, py_max, py_min
from .hquad_roots import MAX_ROOTS, inside, quadratic_roots, sextic_roots
from .problem import _TOL_A, _TOL_F, HALF_PI, _wrench

YAW_GRID = 13             # grid points of phi(y) over the y window of the yaw stage
YAW_TOL = 1e-3            # the refinement stops when the y bracket is this narrow, relative to the window
_GOLD = 0.5 * (math.sqrt(5.0) - 1.0)
FAMILY_SIZE = 25
_CANDIDATES = 3 + 2 * MAX_ROOTS

_jit = numba.njit(cache=True, error_model="numpy")
forward_wrench = _jit(_wrench)       # problem._wrench, (4.2) and (4.4), compiled as it is


# ----------------------------------------------------------------------------- the family
@_jit
def polys(Fy, P, Q, ty, tz, l1, k, out, at):
    """Delta(y) (quadratic) and N_a(y), N_b(y) (affine) into out[at:at + 7] (solver.py's docstring).

    M' = M scaled by (A, B) column-wise: m11 = l1 P + k y, m12 = l1 Q - k (Fy - y),
    m21 = -(l1 y - k P), m22 = -(l1 (Fy - y) + k Q); a/A = N_a/Delta, b/B = N_b/Delta.
    Delta = m11 m22 - m12 m21, N_a = tau_py m22 - tau_pz m12, N_b = -tau_py m21 + tau_pz m11.
    """
    m11_0, m11_1 = k, l1 * P
    m12_0, m12_1 = k, l1 * Q - k * Fy
    m21_0, m21_1 = -l1, k * P
    m22_0, m22_1 = l1, -(l1 * Fy + k * Q)
    out[at] = m11_0 * m22_0 - m12_0 * m21_0
    out[at + 1] = m11_0 * m22_1 + m11_1 * m22_0 - m12_0 * m21_1 - m12_1 * m21_0
    out[at + 2] = m11_1 * m22_1 - m12_1 * m21_1
    out[at + 3], out[at + 4] = ty * m22_0 - tz * m12_0, ty * m22_1 - tz * m12_1
    out[at + 5], out[at + 6] = -ty * m21_0 + tz * m11_0, -ty * m21_1 + tz * m11_1


@_jit
def arms(Fz, tx, prob):
    """(ok, P, Q): the vertical thrusts of arms alpha and beta, (4.2), clipped at zero; ok False where a
    necessary condition fails: P, Q >= 0 (F_pz >= |tau_px|/l2) and P, Q <= 2 thrust_max."""
    l2, tmax = prob[1], prob[5]
    P, Q = 0.5 * (Fz + tx / l2), 0.5 * (Fz - tx / l2)
    slack = _TOL_F * tmax
    if P < -slack or Q < -slack or py_max(P, Q) > 2.0 * tmax + slack:
        return False, 0.0, 0.0       # an arm would thrust downwards (beyond the stops) or beyond its reach
    return True, py_max(P, 0.0), py_max(Q, 0.0)


@_jit
def family(Fy, ty, tz, P, Q, prob, fam):
    """The family of the wrench (F_py, ., ., tau_py, tau_pz) with arm thrusts P, Q into fam."""
    l1, k, tmax, amin, amax = prob[0], prob[2], prob[5], prob[6], prob[7]
    pq = np.empty(7)
    polys(Fy, P, Q, ty, tz, l1, k, pq, 0)
    d0, d1, d2, na0, na1, nb0, nb1 = pq[0], pq[1], pq[2], pq[3], pq[4], pq[5], pq[6]
    fam[0], fam[1], fam[2], fam[3], fam[4], fam[5] = P, Q, Fy, d0, d1, d2
    # u_i = Delta +- N, in rotor order 1, 2, 3, 4
    fam[6], fam[7], fam[8] = d0, d1 + na0, d2 + na1
    fam[9], fam[10], fam[11] = d0, d1 + nb0, d2 + nb1
    fam[12], fam[13], fam[14] = d0, d1 - nb0, d2 - nb1
    fam[15], fam[16], fam[17] = d0, d1 - na0, d2 - na1
    # servo stops: alpha = atan2(y, P), beta = atan2(Fy - y, Q) within [angle_min, angle_max]
    ylo, yhi = -math.inf, math.inf
    if amin > -HALF_PI + _TOL_A:
        ylo = py_max(ylo, P * math.tan(amin))
        yhi = py_min(yhi, Fy - Q * math.tan(amin))
    if amax < HALF_PI - _TOL_A:
        yhi = py_min(yhi, P * math.tan(amax))
        ylo = py_max(ylo, Fy - Q * math.tan(amax))
    # an arm thrust A = hypot(P, y) (B = hypot(Q, Fy - y)) above 2 thrust_max puts a rotor above it
    reach2 = 4.0 * tmax * tmax
    ya, yb = math.sqrt(py_max(reach2 - P * P, 0.0)), math.sqrt(py_max(reach2 - Q * Q, 0.0))
    fam[18] = py_max(py_max(ylo, -ya), Fy - yb)
    fam[19] = py_min(py_min(yhi, ya), Fy + yb)
    fam[20], fam[21], fam[22], fam[23] = na0, na1, nb0, nb1
    # Delta = A B (l1^2 + k^2) sin(alpha - beta - 2 atan(k/l1)): M singular below this
    fam[24] = 1e-9 * (l1 * l1 + k * k)


@_jit
def total(fam, y):
    """The objective F1+F2+F3+F4 = A + B at y (convex in y)."""
    return py_hypot(fam[0], y) + py_hypot(fam[1], fam[2] - y)


@_jit
def point(fam, prob, y, use_max, out):
    """The exact solution at y if it satisfies the limits: out = [sum, F1..F4, alpha, beta]; False if not."""
    if not inside(fam, y):
        return False
    P, Q, Fy = fam[0], fam[1], fam[2]
    D = (fam[3] * y + fam[4]) * y + fam[5]
    A, Bs = py_hypot(P, y), py_hypot(Q, Fy - y)
    if abs(D) <= fam[24] * A * Bs:
        return False
    ap, bp = (fam[20] * y + fam[21]) / D, (fam[22] * y + fam[23]) / D
    F1, F2, F3, F4 = 0.5 * A * (1.0 + ap), 0.5 * Bs * (1.0 + bp), 0.5 * Bs * (1.0 - bp), 0.5 * A * (1.0 - ap)
    tmin, tmax = prob[4], prob[5]
    tol = _TOL_F * tmax
    lo, hi = tmin - tol, (tmax + tol if use_max else math.inf)
    if not (lo <= F1 <= hi and lo <= F2 <= hi and lo <= F3 <= hi and lo <= F4 <= hi):
        return False
    out[0], out[1], out[2], out[3], out[4] = A + Bs, F1, F2, F3, F4
    out[5], out[6] = math.atan2(y, P), math.atan2(Fy - y, Q)
    return True


@_jit
def roots(fam, c, out, k):
    """The y within the stops and the reach where some thrust equals c, into out[k:]; the new k."""
    if c != 0.0:
        return sextic_roots(fam, c, out, k)
    for i in range(4):
        j = k
        k = quadratic_roots(fam[6 + 3 * i], fam[7 + 3 * i], fam[8 + 3 * i], out, k)
        for r in range(j, k):        # keep those inside, in order
            if inside(fam, out[r]):
                out[j] = out[r]
                j += 1
        k = j
    return k


@_jit
def best(fam, prob, B, ys, n, use_max, floor, out):
    """The feasible candidate of ys[:n] with the smallest sum into out (as :func:`point`), or False.

    Candidates are tried in the order of (sum, y) (the objective), so the first one that satisfies
    the limits and the forward model is the answer; those with a sum below floor (a known lower
    bound of the feasible sums) are skipped.  The forward-model check drops points near a common
    root of Delta and N, where N/Delta is round-off.
    """
    cut = floor - 1e-9 * (1.0 + abs(floor)) if floor > -math.inf else -math.inf
    s, y = np.empty(n), np.empty(n)
    m = 0
    for i in range(n):
        if math.isfinite(ys[i]):
            t = total(fam, ys[i])
            if t >= cut:             # insertion into the (sum, y) order
                j = m
                while j > 0 and (s[j - 1] > t or (s[j - 1] == t and y[j - 1] > ys[i])):
                    s[j], y[j] = s[j - 1], y[j - 1]
                    j -= 1
                s[j], y[j] = t, ys[i]
                m += 1
    big = 0.0
    for x in B:
        big = py_max(big, abs(x))
    tol = 1e-10 * (1.0 + big)
    l1, l2, k = prob[0], prob[1], prob[2]
    for i in range(m):
        if not point(fam, prob, y[i], use_max, out):
            continue
        alpha, beta = out[5], out[6]
        w = forward_wrench(out[1], out[2], out[3], out[4], math.cos(alpha), math.sin(alpha), math.cos(beta),
                           math.sin(beta), l1, l2, k)
        if (abs(w[0] - B[0]) <= tol and abs(w[1] - B[1]) <= tol and abs(w[2] - B[2]) <= tol
                and abs(w[3] - B[3]) <= tol and abs(w[4] - B[4]) <= tol):
            return True
    return False


# ----------------------------------------------------------------------------- the boundary search
@_jit
def boundary(B, prob, need_optimum, hints, out):
    """solver._boundary: the optimum of (4.30) when the stationary point is infeasible into out
    (as :func:`point`); False if there is none.  With need_optimum False, any feasible point
    (cheaper: the y in hints, then the candidates of the relaxed problem are tried before the
    sextics are solved)."""
    Fy, Fz, tx, ty, tz = B[0], B[1], B[2], B[3], B[4]
    tmin, tmax = prob[4], prob[5]
    if py_hypot(Fy, Fz) + py_hypot(ty, tz) / prob[3] > 4.0 * tmax * (1.0 + _TOL_F):
        return False                 # the necessary condition of solver.capacity_margin
    ok, P, Q = arms(Fz, tx, prob)
    if not ok:
        return False
    fam = np.empty(FAMILY_SIZE)
    family(Fy, ty, tz, P, Q, prob, fam)
    if fam[18] > fam[19]:
        return False                 # the servo stops and the arm reach leave no y
    if not need_optimum and hints.size > 0:
        if best(fam, prob, B, hints, hints.size, True, -math.inf, out):
            return True
    ys = np.empty(_CANDIDATES)
    ys[0] = Fy * P / (P + Q) if P + Q > 0.0 else 0.5 * Fy
    n = 1
    for stop in (fam[18], fam[19]):
        if math.isfinite(stop):
            ys[n] = stop
            n += 1
    n = roots(fam, tmin, ys, n)
    if not best(fam, prob, B, ys, n, False, -math.inf, out) or out[0] > 4.0 * tmax * (1.0 + _TOL_F):
        return False                 # nothing within the lower bounds, or the least sum exceeds 4 thrust_max
    top = py_max(py_max(py_max(out[1], out[2]), out[3]), out[4])
    if top <= tmax * (1.0 + _TOL_F):
        return True                  # optimal without the upper bound and within it: optimal
    floor = out[0]                   # every feasible sum is at least the relaxed optimum's
    if not need_optimum and best(fam, prob, B, ys, n, True, floor, out):
        return True
    n = roots(fam, tmax, ys, n)
    return best(fam, prob, B, ys, n, True, floor, out)


# ----------------------------------------------------------------------------- the yaw stage
@_jit
def _yaw_parts(c, y):
    """(phi(y), h_a - h_b): the largest s in [0, 1] for which the family point at y is within the
    limits (-inf: none), and the difference of the two arms' own upper limits on s.  c: the family
    (yaw zero), then N_a and N_b per unit s_z (2 each), thrust_min, thrust_max and their slack.

    F = (H +- x)/2 within [tmin, tmax] for both rotors of an arm (H = A or B)  <=>
    |x| <= R = min(H - 2 tmin, 2 tmax - H), with x = x0 + s x1 the arm difference (a or b):
    an interval of s per arm, [l_a, h_a] and [l_b, h_b], intersected with [0, 1].
    """
    P, Q, Fy = c[0], c[1], c[2]
    if not inside(c, y):
        return -math.inf, 0.0
    D = (c[3] * y + c[4]) * y + c[5]
    A, Bs = py_hypot(P, y), py_hypot(Q, Fy - y)
    if abs(D) <= c[24] * A * Bs:
        return -math.inf, 0.0
    tmin, tmax, slack = c[29], c[30], c[31]
    Ra = py_min(A - 2.0 * tmin, 2.0 * tmax - A) + slack
    Rb = py_min(Bs - 2.0 * tmin, 2.0 * tmax - Bs) + slack
    if Ra < 0.0 or Rb < 0.0:
        return -math.inf, 0.0
    qa, qb = A / D, Bs / D
    lo = 0.0
    h = np.empty(2)
    for arm in range(2):
        if arm == 0:
            x0, x1, R = qa * (c[20] * y + c[21]), qa * (c[25] * y + c[26]), Ra
        else:
            x0, x1, R = qb * (c[22] * y + c[23]), qb * (c[27] * y + c[28]), Rb
        if x1 > 0.0:
            lo = py_max(lo, (-R - x0) / x1)
            h[arm] = (R - x0) / x1
        elif x1 < 0.0:
            lo = py_max(lo, (R - x0) / x1)
            h[arm] = (-R - x0) / x1
        elif abs(x0) > R:
            return -math.inf, 0.0
        else:
            h[arm] = math.inf
    ha, hb = h[0], h[1]
    top = py_min(py_min(1.0, ha), hb)
    return (top if lo <= top else -math.inf), (ha - hb if ha < math.inf and hb < math.inf else 0.0)


@_jit
def _better(f, y, bf, by):
    """(f, y) > (bf, by) as Python compares tuples."""
    return f > bf or (f == bf and y > by)


@_jit
def _refine(c, a, b, cc, fa, da, fb, db, fc, dc, tol):
    """Maximum of phi in the bracket a < b < cc (phi(b) >= phi(a), phi(cc)) down to tol in y: (phi, y).

    Model steps: where the active arm differs at a and cc (h_a - h_b changes sign), the secant root
    of h_a - h_b (phi's peak is that crossing); otherwise the vertex of the parabola through the
    bracket.  A golden-section step is taken where no model applies (an end outside phi's domain),
    a model step falls outside the bracket or within tol/4 of a bracket point, or the last step
    shrank the bracket by less than a third (phi also has kinks where neither model holds).
    """
    shrink = 1.0
    while cc - a > tol:
        width = cc - a
        have, u = False, 0.0
        if fa > -math.inf and fc > -math.inf and shrink > 1.0 / 3.0:
            if da * dc < 0.0:
                if da * db <= 0.0:
                    x0, d0, x1, d1 = a, da, b, db
                else:
                    x0, d0, x1, d1 = b, db, cc, dc
                if d1 != d0:
                    have, u = True, x0 - d0 * (x1 - x0) / (d1 - d0)
            else:
                r, q = (b - a) * (fb - fc), (b - cc) * (fb - fa)
                if r != q:
                    have, u = True, b - ((b - a) * r - (b - cc) * q) / (2.0 * (r - q))
            if have and not (a + 0.25 * tol < u < cc - 0.25 * tol and abs(u - b) >= 0.25 * tol):
                have = False
        if not have:                     # golden step into the larger part of the bracket
            u = b + (1.0 - _GOLD) * (cc - b) if cc - b >= b - a else b - (1.0 - _GOLD) * (b - a)
        fu, du = _yaw_parts(c, u)
        if fu >= fb:
            if u > b:
                a, fa, da, b, fb, db = b, fb, db, u, fu, du
            else:
                cc, fc, dc, b, fb, db = b, fb, db, u, fu, du
        elif u > b:
            cc, fc, dc = u, fu, du
        else:
            a, fa, da = u, fu, du
        shrink = 1.0 - (cc - a) / width
    return fb, b


@_jit
def _yaw_maximise(c, hint):
    """(s_z, y): the largest phi on the grid and at the hint, refined around the two best grid
    maxima (the two tilt directions) by :func:`_refine`."""
    ylo, yhi = c[18], c[19]
    step = (yhi - ylo) / (YAW_GRID - 1)
    grid, f, dv = np.empty(YAW_GRID), np.empty(YAW_GRID), np.empty(YAW_GRID)
    for i in range(YAW_GRID):
        grid[i] = ylo + i * step
        f[i], dv[i] = _yaw_parts(c, grid[i])
    bf, by = f[0], grid[0]
    for i in range(1, YAW_GRID):
        if _better(f[i], grid[i], bf, by):
            bf, by = f[i], grid[i]
    fh = _yaw_parts(c, hint)[0]
    if _better(fh, hint, bf, by):
        bf, by = fh, hint
    last = YAW_GRID - 1
    # the two largest local maxima of the grid, in the order of (phi, index), largest first
    first, second = -1, -1
    for i in range(YAW_GRID):
        if f[i] > -math.inf and (i == 0 or f[i] >= f[i - 1]) and (i == last or f[i] >= f[i + 1]):
            if first < 0 or _better(f[i], i, f[first], first):
                first, second = i, first
            elif second < 0 or _better(f[i], i, f[second], second):
                second = i
    tol = YAW_TOL * (yhi - ylo + 1.0)
    for i in (first, second):
        if 0 < i < last:
            rf, ry = _refine(c, grid[i - 1], grid[i], grid[i + 1], f[i - 1], dv[i - 1], f[i], dv[i],
                             f[i + 1], dv[i + 1], tol)
            if _better(rf, ry, bf, by):
                bf, by = rf, ry
    return bf, by


@_jit
def yaw_stage(W, tz, hint, prob, out):
    """allocator's stage 3 for W (yaw zero, feasible) and the yaw target tz: the largest s_z and the
    solution there into out = [s_z, F1..F4, alpha, beta], checked by the forward model; False where
    none (a necessary condition fails, no s_z >= 0, or round-off at a singular M)."""
    Fy, Fz, tx, ty = W[0], W[1], W[2], W[3]
    ok, P, Q = arms(Fz, tx, prob)
    if not ok:
        return False
    c = np.empty(FAMILY_SIZE + 7)
    family(Fy, ty, W[4], P, Q, prob, c)
    pq = np.empty(7)
    polys(Fy, P, Q, 0.0, tz, prob[0], prob[2], pq, 0)     # the part of N_a, N_b per unit s_z
    c[25], c[26], c[27], c[28] = pq[3], pq[4], pq[5], pq[6]
    c[29], c[30], c[31] = prob[4], prob[5], _TOL_F * prob[5]
    s, y = _yaw_maximise(c, hint)
    if not s >= 0.0:
        return False
    # the family point at y with yaw scale s
    D = (c[3] * y + c[4]) * y + c[5]
    A, Bs = py_hypot(P, y), py_hypot(Q, Fy - y)
    a = A * ((c[20] + s * c[25]) * y + c[21] + s * c[26]) / D
    b = Bs * ((c[22] + s * c[27]) * y + c[23] + s * c[28]) / D
    F1, F2, F3, F4 = 0.5 * (A + a), 0.5 * (Bs + b), 0.5 * (Bs - b), 0.5 * (A - a)
    alpha, beta = math.atan2(y, P), math.atan2(Fy - y, Q)
    w = forward_wrench(F1, F2, F3, F4, math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta),
                       prob[0], prob[1], prob[2])
    target = (W[0], W[1], W[2], W[3], s * tz)
    for i in range(5):
        if not abs(w[i] - target[i]) <= 1e-9 * (1.0 + abs(target[i])):
            return False
    out[0], out[1], out[2], out[3], out[4], out[5], out[6] = s, F1, F2, F3, F4, alpha, beta
    return True

