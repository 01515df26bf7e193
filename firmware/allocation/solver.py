"""Closed-form optimal allocation of the H-configuration tilt-rotor, problem (4.30).

Forward model, (4.2) and (4.4).  With the geometry of ``params/vehicles/hquad.yaml``
(rotor 1 (-l1,+l2,0) D=+1, 2 (-l1,-l2,0) D=-1, 3 (+l1,-l2,0) D=+1, 4 (+l1,+l2,0) D=-1;
arm alpha carries 1 and 4, arm beta carries 2 and 3; an arm at angle a thrusts
along u = [0, sin a, cos a]) the sum of r_i x F_i + D_i k F_i reproduces (4.4)
term by term (:func:`firmware.allocation.problem.wrench`, with the problem's Geometry and Limits).

Reduction.  Write A = F1+F4, a = F1-F4 (arm alpha), B = F2+F3, b = F2-F3 (arm beta).
(4.2), (4.4) become

    A cos(alpha) = P := (F_pz + tau_px/l2)/2,      B cos(beta) = Q := (F_pz - tau_px/l2)/2,
    A sin(alpha) + B sin(beta) = F_py,
    M(alpha, beta) [a, b]^T = [tau_py, tau_pz]^T,
    M = [[l1 ca + k sa, l1 cb - k sb], [-(l1 sa - k ca), -(l1 sb + k cb)]],
    det M = (l1^2 - k^2) sin(alpha - beta) - 2 l1 k cos(alpha - beta),

and the objective F1+F2+F3+F4 = A + B does not contain a, b.  With the servo range
inside [-90, 90] deg, cos >= 0, so P >= 0 and Q >= 0 are necessary: F_pz >= |tau_px|/l2.
Call y = A sin(alpha) the sideways thrust of arm alpha.  Every solution of the five
equations is then a point of the one-parameter family

    A = hypot(P, y), B = hypot(Q, F_py - y), alpha = atan2(y, P), beta = atan2(F_py - y, Q),
    a = A N_a(y)/Delta(y), b = B N_b(y)/Delta(y),

with Delta = A B det M a quadratic and N_a, N_b affine polynomials in y (see
:func:`_polys`), so F1 = A (Delta + N_a)/(2 Delta), F4 = A (Delta - N_a)/(2 Delta),
F2 = B (Delta + N_b)/(2 Delta), F3 = B (Delta - N_b)/(2 Delta).  The objective
hypot(P, y) + hypot(Q, F_py - y) is convex in y.

* Its stationary point is sin(alpha) = sin(beta), (4.33).  For P, Q >= 0 that is
  alpha = beta, y* = F_py P/(P+Q) ("equal"): the closed form of :func:`equal_branch`,
  sum = hypot(F_py, F_pz), the lower bound |sum of thrust vectors|.  For P Q < 0 it
  is alpha + beta = pi ("mirror", :func:`mirror_branch`), which needs one arm beyond
  90 deg and so is never reachable with the servo range of the schema.
* Where y* needs a thrust outside [thrust_min, thrust_max] or an angle outside the
  servo range, the optimum is the feasible y nearest to y* on one side: a point where
  some F_i sits on a bound or an arm on its stop ("boundary").  F_i = 0 is the
  quadratic Delta +- N = 0, solved exactly; F_i = c > 0 is the sextic
  H^2 (Delta +- N)^2 = 4 c^2 Delta^2 (H = A or B), its real roots on the window of y
  found by a bracketed search (:mod:`.hquad_roots`) and polished by Newton on
  H (Delta +- N) = 2 c Delta; the servo stops and
  the arm reach A, B <= 2 thrust_max bound y directly.  The candidates are tried in the
  order of their sum and the first one within the limits that the forward model confirms
  is taken: the global optimum of (4.30) over the whole feasible set.  (Excluded: the
  non-generic wrenches whose torque lies in the range of a singular M, where the family
  branches.)  The sextics are solved only when the optimum without the upper bound
  violates it, and then candidates below that optimum's sum are skipped.

Cost.  optimal is one compiled call (:func:`.hquad_allocate.optimal`: the closed forms, then
:func:`.hquad_kernels.boundary`, the family, its candidates, the sextics and the ordered
feasibility checks; ~6 us for a boundary optimum, where the Python with numpy's eigenvalues for
the sextics took ~35-60 us and up to ~150 us).  Necessary conditions reject first (P, Q in [0, 2 thrust_max],
:func:`capacity_margin`).  A feasibility-only solve (need_optimum=False) tries caller hints for y
first.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from .hquad_allocate import BRANCHES, equal_branch as _equal_branch, mirror_branch as _mirror_branch, optimal as _optimal
from .problem import Geometry, Limits


# ----------------------------------------------------------------------------- stationary branches
def equal_branch(B, l1: float, l2: float, k: float):
    """Branch alpha = beta of (4.33) in closed form: (F1, F2, F3, F4, alpha) or None.

    alpha = atan2(F_py, F_pz); with c, s its cos and sin and T = hypot(F_py, F_pz):
    A = F1+F4 = (F_pz + tau_px/l2) T/(2 F_pz), B = F2+F3 = (F_pz - tau_px/l2) T/(2 F_pz),
    a + b = (tau_py c - tau_pz s)/l1, a - b = (tau_py s + tau_pz c)/k, and
    F1 = (A+a)/2, F4 = (A-a)/2, F2 = (B+b)/2, F3 = (B-b)/2: the same as (5.22).
    With no force at all the arms are level.  None where it does not exist (F_pz < 0,
    F_pz = 0 with a side force, or k = 0 with a yaw demand the equal
    arms cannot make).  The thrusts may be negative: feasibility is the caller's test.
    Compiled: :func:`.hquad_allocate.equal_branch`.
    """
    out = np.empty(5)
    Fy, Fz, tx, ty, tz = (float(x) for x in B)
    return tuple(out.tolist()) if _equal_branch(Fy, Fz, tx, ty, tz, float(l1), float(l2), float(k), out) else None


def mirror_branch(B, l1: float, l2: float, k: float):
    """Branch alpha + beta = pi of (4.33) in closed form: (F1, F2, F3, F4, alpha, beta) or None.

    cos(beta) = -cos(alpha), sin(beta) = sin(alpha): (A+B) cos(alpha) = tau_px/l2,
    (A+B) sin(alpha) = F_py, so alpha = atan2(F_py, tau_px/l2), A = P/cos(alpha),
    B = -Q/cos(alpha); with u = l1 ca + k sa, v = l1 sa - k ca: a - b = tau_py/u,
    a + b = -tau_pz/v.  beta = pi - alpha lies outside [-pi/2, pi/2] unless
    alpha = pi/2.  None where singular (tau_px ~ 0, u = 0 or v = 0).
    Compiled: :func:`.hquad_allocate.mirror_branch`.
    """
    out = np.empty(6)
    Fy, Fz, tx, ty, tz = (float(x) for x in B)
    return tuple(out.tolist()) if _mirror_branch(Fy, Fz, tx, ty, tz, float(l1), float(l2), float(k), out) else None


# ----------------------------------------------------------------------------- boundary search
def capacity_margin(B, g: Geometry, lim: Limits) -> float:
    """4 thrust_max - |(F_py, F_pz)| - |(tau_py, tau_pz)|/sqrt(l1^2 + k^2): negative means infeasible.

    Necessary for feasibility: F1, F4 <= thrust_max gives A + |a| <= 2 thrust_max (B + |b| likewise),
    A + B >= |(F_py, F_pz)| (the thrust vectors add up to it), and [tau_py, tau_pz] = M [a, b]
    with columns of norm sqrt(l1^2 + k^2) gives |(tau_py, tau_pz)| <= (|a| + |b|) sqrt(l1^2 + k^2).
    """
    Fy, Fz, _, ty, tz = B
    return 4.0 * lim.thrust_max - math.hypot(Fy, Fz) - math.hypot(ty, tz) / g.rho


@functools.lru_cache(maxsize=16)
def problem_array(g: Geometry, lim: Limits) -> np.ndarray:
    """The problem as the compiled kernels take it (:mod:`.hquad_kernels`): [l1, l2, k, rho, thrust_min,
    thrust_max, angle_min, angle_max] (read-only: one array a (geometry, limits), shared)."""
    a = np.array((g.l1, g.l2, g.k, g.rho, lim.thrust_min, lim.thrust_max, lim.angle_min, lim.angle_max))
    a.flags.writeable = False
    return a


def optimal(B, g: Geometry, lim: Limits, need_optimum: bool = True, hints=()):
    """Exact optimum of (4.30) for the wrench B, or None when B is outside the feasible set.

    Returns (F1, F2, F3, F4, alpha, beta, branch).  B must hold finite floats.  With
    need_optimum=False: some feasible solution, found faster (feasibility tests); hints are
    sideways thrusts y = A sin(alpha) of arm alpha to try first (e.g. a nearby wrench's).
    One compiled call (:func:`.hquad_allocate.optimal`): the branches' closed forms, then the
    boundary search; thrusts and angles that round-off put just past a bound are snapped onto it.
    """
    out = np.empty(6)
    code = _optimal(np.array(B, dtype=float), problem_array(g, lim), need_optimum, np.array(hints, dtype=float), out)
    return None if code < 0 else (*out.tolist(), BRANCHES[code])
