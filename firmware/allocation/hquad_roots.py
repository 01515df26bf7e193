"""Compiled real roots for the H-quad allocation's boundary search (solver.py): where a rotor's
thrust equals c on the window of sideways thrusts y that the servo stops and the arm reach allow.

* c = 0: the quadratics Delta +- N = 0 (:func:`quadratic_roots`, the stable form).
* c > 0: the sextics H^2 (Delta +- N)^2 = 4 c^2 Delta^2 (:func:`sextic_roots`).  Their real roots
  on the window come from a bracketed search (:func:`real_roots_on`: the derivatives' roots split
  the window into monotone pieces, each sign change is a root, found by Newton steps safeguarded
  by bisection), not from companion-matrix eigenvalues over the whole line (numpy's eigvals of the
  four 6 x 6 matrices cost ~45 us of the ~50 us such a solve took).  Where a sextic only touches
  zero (an extremum on the near side of zero, the pair of complex roots there within the solver's
  old eigenvalue tolerance of the real axis) the extremum counts, as eigvals' almost-real pair did.
  Each root is then polished by Newton on the unsquared equation, as before; the results agree
  with the eigenvalue route to ~1e-12 (the polish ends in the round-off of that equation).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .cpython_float import py_hypot
from .problem import _TOL_A

MAX_ROOTS = 24            # four sextics of degree 6
_PAIR_IMAG = 1e-7         # a complex pair within _PAIR_IMAG (1 + |y|) of the real axis counts as a root

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def inside(fam, y):
    """y within the servo stops and the arm reach fam[18], fam[19] (to the angle tolerance)."""
    return fam[18] - _TOL_A * (1.0 + abs(y)) <= y <= fam[19] + _TOL_A * (1.0 + abs(y))


@_jit
def quadratic_roots(c2, c1, c0, out, k):
    """Real roots of c2 y^2 + c1 y + c0 (numerically stable form) into out[k:]; returns the new k."""
    if c2 == 0.0:
        if c1 != 0.0:
            out[k] = -c0 / c1
            k += 1
        return k
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0.0:
        return k
    q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
    if q != 0.0:
        out[k], out[k + 1] = q / c2, c0 / q
        return k + 2
    out[k] = 0.0
    return k + 1


@_jit
def _horner(p, n, x):
    """p(x) and p'(x), p[0..n] its coefficients, highest power first."""
    f, df = p[0], 0.0
    for i in range(1, n + 1):
        df = df * x + f
        f = f * x + p[i]
    return f, df


@_jit
def _bracketed(p, n, a, b, fa):
    """The root of p in (a, b), where p is monotone and p(a), p(b) differ in sign: Newton steps,
    bisection wherever a step leaves the bracket, until the step or the bracket is below round-off."""
    x = 0.5 * (a + b)
    for _ in range(200):
        f, df = _horner(p, n, x)
        if f == 0.0:
            return x
        if (f < 0.0) == (fa < 0.0):
            a = x
        else:
            b = x
        xn = x - f / df if df != 0.0 else 0.5 * (a + b)
        if not a < xn < b:
            xn = 0.5 * (a + b)
            if not a < xn < b:
                return x
        if xn == x:
            return x
        x = xn
    return x


@_jit
def real_roots_on(coef, lo, hi, out):
    """The real roots of the polynomial coef (highest power first, degree <= 6) in [lo, hi] into
    out; returns their count.  Exact leading zeros lower the degree; p = 0 has none.  A double root
    counts once; where p touches zero without a sign change (a pair of complex roots within
    _PAIR_IMAG (1 + |y|) of the real axis, estimated from the extremum's curvature), the extremum
    counts as the root."""
    start = 0
    while start < coef.size and coef[start] == 0.0:
        start += 1
    n = coef.size - 1 - start
    if n < 1:
        return 0
    # derivative chain: row j holds p^(j) (degree n - j), highest power first
    ders = np.zeros((n, n + 1))
    for i in range(n + 1):
        ders[0, i] = coef[start + i]
    for j in range(1, n):
        deg = n - j + 1
        for i in range(deg):
            ders[j, i] = ders[j - 1, i] * (deg - i)
    pts = np.empty(n + 2)
    roots = np.empty(n + 2)
    m = 0                                        # roots of the level below (p^(j+1)) in (lo, hi)
    for j in range(n - 1, -1, -1):
        deg = n - j
        p = ders[j]
        pts[0] = lo
        for i in range(m):
            pts[i + 1] = roots[i]
        pts[m + 1] = hi
        k = 0
        fa = _horner(p, deg, lo)[0]
        for i in range(m + 1):
            a, b = pts[i], pts[i + 1]
            fb = _horner(p, deg, b)[0]
            if fa == 0.0:
                if k == 0 or roots[k - 1] != a:
                    roots[k] = a
                    k += 1
            elif fb != 0.0 and (fa < 0.0) != (fb < 0.0):
                roots[k] = _bracketed(p, deg, a, b, fa)
                k += 1
            elif j == 0 and i > 0:
                # a touch at the critical point a: no sign change on either side of it
                f = _horner(p, deg, a)[0]
                d2 = _horner(ders[1], deg - 1, a)[1]        # p''(a)
                if f * d2 > 0.0 and math.sqrt(2.0 * f / d2) <= _PAIR_IMAG * (1.0 + abs(a)):
                    if k == 0 or roots[k - 1] != a:
                        roots[k] = a
                        k += 1
            fa = fb
        if fa == 0.0 and (k == 0 or roots[k - 1] != hi):
            roots[k] = hi
            k += 1
        m = k
    for i in range(m):
        out[i] = roots[i]
    return m


# ----------------------------------------------------------------------------- the boundary's sextics
@_jit
def _square(p2, p1, p0, out):
    """(p2 y^2 + p1 y + p0)^2 into out[0..4], highest power first."""
    out[0], out[1], out[2], out[3], out[4] = p2 * p2, 2.0 * p2 * p1, p1 * p1 + 2.0 * p2 * p0, 2.0 * p1 * p0, p0 * p0


@_jit
def _sextic(h1, h0, u2, u1, u0, e, out):
    """(y^2 + h1 y + h0) u(y)^2 - e(y) into out[0..6], with u quadratic and e quartic."""
    q = np.empty(5)
    _square(u2, u1, u0, q)
    q0, q1, q2, q3, q4 = q[0], q[1], q[2], q[3], q[4]
    out[0] = q0
    out[1] = q1 + h1 * q0
    out[2] = q2 + h1 * q1 + h0 * q0 - e[0]
    out[3] = q3 + h1 * q2 + h0 * q1 - e[1]
    out[4] = q4 + h1 * q3 + h0 * q2 - e[2]
    out[5] = h1 * q4 + h0 * q3 - e[3]
    out[6] = h0 * q4 - e[4]


@_jit
def sextic_roots(fam, c, out, k):
    """The y within the stops and the reach where some thrust equals c > 0, into out[k:]; returns
    the new k.

    fam: the family of hquad_kernels.family (P, Q, Fy, Delta, u_1..u_4, ylo, yhi first).  F_i = c  <=>
    g = H u_i - 2 c Delta = 0, squared: H^2 u_i^2 - 4 c^2 Delta^2 = 0 (a sextic, H = A or B).  The
    sextics' real roots within the stops and the reach (to the angle tolerance) are polished by two
    Newton steps on g; roots of the squaring with H u_i = -2 c Delta (thrust -c) are dropped.
    """
    P, Q, Fy = fam[0], fam[1], fam[2]
    d2, d1, d0 = fam[3], fam[4], fam[5]
    ylo, yhi = fam[18], fam[19]
    c4 = 4.0 * c * c
    e = np.empty(5)
    _square(d2, d1, d0, e)
    for i in range(5):
        e[i] = c4 * e[i]
    row = np.empty(7)
    ys = np.empty(8)
    # the window, widened beyond the tolerance of inside (each root is tested by it)
    lo = ylo - 2.0 * _TOL_A * (1.0 + abs(ylo)) - 1e-300
    hi = yhi + 2.0 * _TOL_A * (1.0 + abs(yhi)) + 1e-300
    for i in range(4):
        on_alpha = i == 0 or i == 3
        u2, u1, u0 = fam[6 + 3 * i], fam[7 + 3 * i], fam[8 + 3 * i]
        if on_alpha:
            _sextic(0.0, P * P, u2, u1, u0, e, row)
        else:
            _sextic(-2.0 * Fy, Fy * Fy + Q * Q, u2, u1, u0, e, row)
        for r in range(real_roots_on(row, lo, hi, ys)):
            y = ys[r]
            if not inside(fam, y):
                continue
            kept = True
            for _ in range(2):
                side = y if on_alpha else Fy - y
                H = py_hypot(P if on_alpha else Q, side)
                uv, du = (u2 * y + u1) * y + u0, 2.0 * u2 * y + u1
                dv, dd = (d2 * y + d1) * y + d0, 2.0 * d2 * y + d1
                if uv * dv <= 0.0 or H == 0.0:
                    kept = False         # spurious (thrust -c), or at an arm's zero thrust
                    break
                dH = side / H if on_alpha else -side / H
                slope = dH * uv + H * du - 2.0 * c * dd
                if slope == 0.0:
                    kept = False
                    break
                y -= (H * uv - 2.0 * c * dv) / slope
            if kept:
                out[k] = y
                k += 1
    return k
