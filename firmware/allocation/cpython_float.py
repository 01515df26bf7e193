"""CPython's float arithmetic where numba's differs, for the compiled H-quad allocation
(:mod:`.hquad_kernels`), so that it computes the same floats as the Python it replaced.

* :func:`py_hypot` is CPython's ``math.hypot`` (``vector_norm`` in Modules/mathmodule.c: the
  coordinates scaled by a power of two, squared and summed without loss, one differential
  correction of the square root).  numba's ``math.hypot`` is C's, which differs from CPython's in
  the last bit for about 0.2 % of random pairs; Dekker's product (Veltkamp's split) stands in for the
  fma of the C code: both are exact.  Equal to the last bit for normal numbers (tested over 10^6
  pairs); a subnormal pair may differ in its last bit (never met in an allocation).
* :func:`py_min` and :func:`py_max` are the builtins' ``min(a, b)`` and ``max(a, b)``: the first
  argument unless the second is strictly smaller (larger), whatever NaN or signed zeros they hold.

The other math functions the kernels use (sqrt, atan2, tan, cos, sin) are C's in both.
"""
from __future__ import annotations

import math

import numba

_SPLIT = 134217729.0      # 2^27 + 1: Veltkamp's split of a double into two 26-bit halves
_DBL_MIN = 2.2250738585072014e-308

_jit = numba.njit(cache=True, error_model="numpy")


# ----------------------------------------------------------------------------- CPython's hypot
@_jit
def _two_square(x):
    """(hi, lo) with hi + lo = x * x exactly (Dekker's mul12)."""
    hi = x * x
    c = _SPLIT * x
    xh = c - (c - x)
    xl = x - xh
    return hi, ((xh * xh - hi) + xh * xl + xl * xh) + xl * xl


@_jit
def _norm2(a, b, m):
    """CPython's vector_norm of (a, b) >= 0, max m > 0 normal."""
    _, e = math.frexp(m)
    scale = math.ldexp(1.0, -e)
    csum, frac1, frac2 = 1.0, 0.0, 0.0
    for v in (a, b):
        hi, lo = _two_square(v * scale)
        s = csum + hi
        frac2 += (csum - s) + hi
        csum = s
        frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _two_square(h)
    hi, lo = -hi, -lo
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


@_jit
def py_hypot(x, y):
    """math.hypot(x, y) of CPython, to the last bit."""
    a, b = abs(x), abs(y)
    m = 0.0
    if a > m:
        m = a
    if b > m:
        m = b
    if math.isinf(m):
        return m
    if a != a or b != b:
        return math.nan
    if m == 0.0:
        return m
    if math.frexp(m)[1] < -1023:          # subnormal: CPython scales by 1/DBL_MIN first
        return _DBL_MIN * _norm2(a / _DBL_MIN, b / _DBL_MIN, m / _DBL_MIN)
    return _norm2(a, b, m)


@_jit
def py_min(a, b):
    """Python's min(a, b)."""
    return b if b < a else a


@_jit
def py_max(a, b):
    """Python's max(a, b)."""
    return b if b > a else a
