"""The H-quad allocation compiled (numba) around the boundary search and the yaw stage of
:mod:`.hquad_kernels`: the closed-form branches of (4.33), the optimum of (4.30) (solver.optimal)
and the degradation of an infeasible wrench (allocator.Allocator's stages 1-3), so that a saturated
300 Hz cycle is one compiled call instead of a Python bisection over compiled solves.  The same
arithmetic as the Python it replaced, in the same order (CPython's hypot, min and max from
:mod:`.cpython_float`).  The docstrings of solver.py and allocator.py give the mathematics.

A solution is out[0:6] = F1..F4, alpha, beta; the branch a code (BRANCHES' index, -1: none).
"""
from __future__ import annotations

import math

import numba
import numpy as np

from .cpython_float import py_hypot, py_max, py_min
from .hquad_kernels import boundary, yaw_stage
from .problem import _TOL_A, _TOL_F

BRANCHES = ("equal", "mirror", "boundary")
SCALE_TOL = 1e-3          # thrust fraction s_t: bisection stops when the bracket is this narrow

_jit = numba.njit(cache=True, error_model="numpy")


@_jit
def equal_branch(Fy, Fz, tx, ty, tz, l1, l2, k, out):
    """solver.equal_branch into out[0:5] (F1..F4, alpha); False where the branch does not exist."""
    if Fz > 1e-12 * py_max(1.0, abs(Fy)):   # below that, c = F_pz / T underflows (denormals)
        T = py_hypot(Fy, Fz)
        c, s = Fz / T, Fy / T
    elif Fz == 0.0 and Fy == 0.0:
        c, s = 1.0, 0.0              # no force: level arms, A = P and B = Q (both zero if feasible)
    else:
        return False
    A = 0.5 * (Fz + tx / l2) / c
    Bs = 0.5 * (Fz - tx / l2) / c
    along = ty * s + tz * c          # torque component along the common thrust axis: drag only
    if k > 0.0:
        diff = along / k
    elif abs(along) <= 1e-12 * (abs(ty) + abs(tz) + 1.0):
        diff = 0.0                   # k = 0: a - b is free; the even split is as good as any
    else:
        return False
    summ = (ty * c - tz * s) / l1
    a, b = 0.5 * (summ + diff), 0.5 * (summ - diff)
    out[0], out[1], out[2], out[3] = 0.5 * (A + a), 0.5 * (Bs + b), 0.5 * (Bs - b), 0.5 * (A - a)
    out[4] = math.atan2(s, c)
    return True


@_jit
def mirror_branch(Fy, Fz, tx, ty, tz, l1, l2, k, out):
    """solver.mirror_branch into out[0:6] (F1..F4, alpha, beta); False where singular."""
    X = tx / l2
    if abs(X) <= 1e-12 * py_max(py_max(1.0, abs(Fy)), abs(Fz)):   # singular; a denormal X would cost its precision
        return False
    T = py_hypot(Fy, X)
    c, s = X / T, Fy / T
    u, v = l1 * c + k * s, l1 * s - k * c
    if u == 0.0 or v == 0.0:
        return False
    A = 0.5 * (Fz + X) / c
    Bs = -0.5 * (Fz - X) / c
    dif, summ = ty / u, -tz / v
    a, b = 0.5 * (summ + dif), 0.5 * (summ - dif)
    alpha = math.atan2(Fy, X)
    out[0], out[1], out[2], out[3] = 0.5 * (A + a), 0.5 * (Bs + b), 0.5 * (Bs - b), 0.5 * (A - a)
    out[4], out[5] = alpha, (math.pi - alpha if alpha >= 0.0 else -math.pi - alpha)
    return True


@_jit
def _clamp(sol, at, prob, out):
    """solver's snap of sol[at:at + 6] onto the bounds that round-off put it just past, into out[0:6]."""
    lo, hi, amin, amax = prob[4], prob[5], prob[6], prob[7]
    F1, F2, F3, F4, alpha, beta = sol[at], sol[at + 1], sol[at + 2], sol[at + 3], sol[at + 4], sol[at + 5]
    out[0], out[1] = py_min(py_max(F1, lo), hi), py_min(py_max(F2, lo), hi)
    out[2], out[3] = py_min(py_max(F3, lo), hi), py_min(py_max(F4, lo), hi)
    out[4], out[5] = py_min(py_max(alpha, amin), amax), py_min(py_max(beta, amin), amax)


@_jit
def optimal(B, prob, need_optimum, hints, out):
    """solver.optimal: the exact optimum of (4.30) for B into out[0:6]; its branch code, -1 if B is
    infeasible.  With need_optimum False, some feasible solution (hints: y to try first)."""
    Fy, Fz, tx, ty, tz = B[0], B[1], B[2], B[3], B[4]
    l1, l2, k, tmin, tmax, amin, amax = prob[0], prob[1], prob[2], prob[4], prob[5], prob[6], prob[7]
    lo, hi = tmin - _TOL_F * tmax, tmax * (1.0 + _TOL_F)
    eq = np.empty(6)
    if equal_branch(Fy, Fz, tx, ty, tz, l1, l2, k, eq):
        if (lo <= eq[0] <= hi and lo <= eq[1] <= hi and lo <= eq[2] <= hi and lo <= eq[3] <= hi
                and amin - _TOL_A <= eq[4] <= amax + _TOL_A):
            eq[5] = eq[4]
            _clamp(eq, 0, prob, out)
            return 0
    mi = np.empty(6)
    mirror_ok = mirror_branch(Fy, Fz, tx, ty, tz, l1, l2, k, mi)
    if mirror_ok:
        for i in range(4):
            mirror_ok = mirror_ok and lo <= mi[i] <= hi
        for i in range(4, 6):
            mirror_ok = mirror_ok and amin - _TOL_A <= mi[i] <= amax + _TOL_A
    bd = np.empty(7)
    bd_ok = boundary(B, prob, need_optimum, hints, bd)
    if mirror_ok and (not bd_ok or 0.0 + mi[0] + mi[1] + mi[2] + mi[3] <= bd[0]):
        _clamp(mi, 0, prob, out)
        return 1
    if not bd_ok:
        return -1
    _clamp(bd, 1, prob, out)
    return 2


@_jit
def _arm_y(sol):
    """The sideways thrust y = (F1 + F4) sin(alpha) of arm alpha of a solution."""
    return (sol[0] + sol[3]) * math.sin(sol[4])


@_jit
def _thrust_bound(Fy, Fz, fz_anchor, tx, ty, prob):
    """allocator.Allocator's largest s in [0, 1] keeping the necessary conditions (its docstring)."""
    l2, rho, tmax = prob[1], prob[3], prob[5]
    dz, hi = Fz - fz_anchor, 1.0
    for c in (fz_anchor + abs(tx) / l2, fz_anchor - abs(tx) / l2):   # 2 P and 2 Q, in some order
        for bound in (4.0 * tmax, 0.0):
            if (c + dz - bound) * (c - bound) < 0.0:                      # crosses the bound on [0, 1]
                hi = py_min(hi, (bound - c) / dz)
    # (s Fy)^2 + (fz_anchor + s dz)^2 = r^2: where the quadratic turns positive on [0, 1]
    r = 4.0 * tmax - abs(ty) / rho
    a2, a1, a0 = Fy * Fy + dz * dz, 2.0 * fz_anchor * dz, fz_anchor * fz_anchor - r * abs(r)
    if a0 <= 0.0 < a2 + a1 + a0:
        hi = py_min(hi, (-a1 + math.sqrt(py_max(a1 * a1 - 4.0 * a2 * a0, 0.0))) / (2.0 * a2))
    return py_max(hi, 0.0)


@_jit
def _wrench_at(s, Fy, Fz, fz_anchor, tx, ty, w):
    w[0], w[1], w[2], w[3], w[4] = s * Fy, fz_anchor + s * (Fz - fz_anchor), tx, ty, 0.0


@_jit
def _thrust_scale(Fy, Fz, fz_anchor, tx, ty, known_infeasible, prob, state, solves, sol):
    """allocator.Allocator's stage 2: s_t, and the solution of the wrench at s_t with zero yaw into
    sol[0:6] (its branch code in sol[6]).  state = [kept, lo, hi, y]: the warm start, updated."""
    w, got = np.empty(5), np.empty(6)
    hint = np.empty(1)
    hints = hint[:1] if state[0] != 0.0 else hint[:0]
    hint[0] = state[3]
    if not known_infeasible:
        _wrench_at(1.0, Fy, Fz, fz_anchor, tx, ty, w)
        code = optimal(w, prob, False, hints, got)
        if code >= 0:
            for i in range(6):
                sol[i] = got[i]
            sol[6] = code
            state[0], state[1], state[2], state[3] = 1.0, 1.0, 1.0, _arm_y(sol)
            return 1.0
    lo, hi, found = 0.0, _thrust_bound(Fy, Fz, fz_anchor, tx, ty, prob), False
    # probes: the previous cycle's bracket first (two solves restore it for a steady command), then bisection
    n_warm = 2 if state[0] != 0.0 else 0
    warm = (state[1], state[2])
    used, budget = 0, solves
    while budget > 0 and hi - lo > SCALE_TOL:
        if used < n_warm:
            s = warm[used]
            used += 1
        else:
            s = 0.5 * (lo + hi)
        if not lo < s < hi:
            continue
        budget -= 1
        _wrench_at(s, Fy, Fz, fz_anchor, tx, ty, w)
        code = optimal(w, prob, False, hints, got)
        if code < 0:
            hi = s
        else:
            lo, found = s, True
            for i in range(6):
                sol[i] = got[i]
            sol[6] = code
            hint[0] = _arm_y(sol)
            hints = hint[:1]
    if not found:
        lo = 0.0
        _wrench_at(0.0, Fy, Fz, fz_anchor, tx, ty, w)
        code = optimal(w, prob, True, hint[:0], got)     # the anchor: level arms, closed form
        if code < 0:      # round-off made even the anchor fail: its level-arms closed form
            equal_branch(w[0], w[1], w[2], w[3], w[4], prob[0], prob[1], prob[2], got)
            got[5] = got[4]
            _clamp(got, 0, prob, got)
            code = 0
        for i in range(6):
            sol[i] = got[i]
        sol[6] = code
    state[0], state[1], state[2], state[3] = 1.0, lo, hi, _arm_y(sol)
    return lo


@_jit
def degrade(W, prob, state, solves, out):
    """allocator.Allocator's degradation of the infeasible W into out: out[0:6] the solution,
    out[6] its branch code, out[7] a bit mask of the reduced axes (tau_px and tau_py 4 + 8, F_py and
    F_pz 1 + 2, tau_pz 16: allocator.AXES' order); state: the warm start of stage 2, updated."""
    Fy, Fz, tx, ty, tz = W[0], W[1], W[2], W[3], W[4]
    l1, l2, tmin, tmax = prob[0], prob[1], prob[4], prob[5]
    span = 2.0 * (tmax - tmin)
    m = abs(tx) / l2 + abs(ty) / l1
    s_rp = 1.0 if m <= span else span / m
    m *= s_rp
    fz_anchor = py_min(py_max(Fz, 4.0 * tmin + m), 4.0 * tmax - m)
    tx, ty = s_rp * tx, s_rp * ty
    s_t = _thrust_scale(Fy, Fz, fz_anchor, tx, ty, s_rp == 1.0 and tz == 0.0, prob, state, solves, out)
    W_t = np.empty(5)
    W_t[0], W_t[1], W_t[2], W_t[3], W_t[4] = s_t * Fy, fz_anchor + s_t * (Fz - fz_anchor), tx, ty, 0.0
    s_z = 1.0
    if tz != 0.0:
        yaw = np.empty(7)
        if yaw_stage(W_t, tz, _arm_y(out), prob, yaw):
            s_z = yaw[0]
            _clamp(yaw, 1, prob, out)
            out[6] = 2
        else:
            s_z = 0.0                # none, or round-off at a singular M: keep the yaw-free solution
    if s_z >= 1.0 and tz != 0.0:
        # the full yaw fits (only after a reduction of roll/pitch or thrust: W itself is
        # infeasible): the exact optimum of the reduced wrench
        W_t[4] = tz
        got = np.empty(6)
        code = optimal(W_t, prob, True, np.empty(0), got)
        if code >= 0:
            for i in range(6):
                out[i] = got[i]
            out[6] = code
    mask = 0
    if s_rp < 1.0 and (tx != 0.0 or ty != 0.0):
        mask += 4 + 8
    if s_t < 1.0:
        mask += 1 + 2
    if s_z < 1.0 and tz != 0.0:
        mask += 16
    out[7] = mask


@_jit
def allocate(W, prob, state, solves, out):
    """allocator.Allocator.allocate for the finite wrench W: the optimum of (4.30) into out[0:7] (as
    :func:`degrade`), or, where W is infeasible, its degradation; True where degraded (saturated)."""
    code = optimal(W, prob, True, np.empty(0), out)
    if code >= 0:
        out[6], out[7] = code, 0.0
        return False
    degrade(W, prob, state, solves, out)
    return True


def compile_kernels(prob) -> None:
    """Compile the kernels (or load them from numba's cache) now, not in the first saturated cycle:
    call it before a loop starts (:class:`.allocator.Allocator` does)."""
    out = np.empty(8)
    allocate(np.zeros(5), prob, np.zeros(4), 3, out)
    optimal(np.zeros(5), prob, False, np.empty(0), out)
    equal_branch(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, out)
    mirror_branch(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, out)
