"""The allocator the 300 Hz loop calls: optimal allocation (4.30), actuator limits and
graceful degradation of an infeasible wrench, plus the servo slew limiter.

Degradation priority (when the commanded wrench is outside the feasible set):
roll/pitch torque is kept first, then thrust, then yaw torque.  Lexicographically:

1. roll/pitch: the scale s_rp = min(1, 2 (thrust_max - thrust_min)/(|tau_px|/l2 + |tau_py|/l1))
   is the largest for which the arms level (alpha = beta = 0), no side force and no yaw
   can make s_rp (tau_px, tau_py) at all; the thrust anchor F_pz,a is the commanded F_pz
   clipped into the range that allows it (the anchor wrench is then feasible by
   construction, (5.22) with alpha = 0);
2. thrust: (F_py, F_pz) moves from the anchor (0, F_pz,a) towards the command, by the
   largest fraction s_t, with yaw torque zero.  s_t is bisected to SCALE_TOL inside
   [0, s_hi], s_hi the closed-form largest fraction that keeps the necessary conditions
   P, Q in [0, 2 thrust_max] and solver.capacity_margin >= 0.  Each test is a feasibility
   solve (solver.optimal with need_optimum=False) that tries the y of the last feasible
   fraction first.  At most THRUST_SOLVES tests per call (the cycle budget, see State);
3. yaw: tau_pz is scaled by the largest s_z.  For a fixed sideways thrust y of arm alpha
   (the family of solver.py) the arm differences a, b are affine in s_z, so the largest
   feasible s_z at y, phi(y), is closed form (no root finding); s_z = max over y of phi,
   found on a grid of YAW_GRID points over the stops and the arm reach and refined around
   the two best grid maxima (one per tilt direction: secant or parabolic steps safeguarded
   by golden section) to YAW_TOL (relative to the window) in y.  The commands are the
   solution at that y, at s_z < 1 the only one (to the tolerance), hence the optimum of the
   reduced wrench; where the whole yaw fits after a reduction of 1 or 2, the reduced
   wrench's optimum comes from solver.optimal (hquad_kernels.yaw_stage holds YAW_GRID and
   YAW_TOL).

Compiled: allocate() is one call of hquad_allocate.allocate (numba), which holds stages 1-3
and solver.optimal's closed forms and boundary search (hquad_kernels): in Python, the
saturated path was most of the 300 Hz cycle's p99.

The result is always a feasible wrench (every stage returns a solution it has checked).
Accuracy: s_t is within SCALE_TOL of the largest fraction once the bisection finishes (one
call with a budget of about log2(1/SCALE_TOL) tests; a few calls of a steady command with
the default budget), when the feasible fractions form an interval.  s_z: phi is piecewise
smooth with one broad maximum per tilt direction for hquad-like geometry; over 150 random
yaw-saturated hquad wrenches the search came within 6e-4 of the best of a 20001-point scan
(the tests check 0.005 against the exact solver).  A peak narrower than the grid step
could be missed, giving a smaller, still feasible, s_z.

State (warm start): an Allocator keeps the bracket [lo, hi] and the y of its last stage-2
search.  The next search tests lo and hi first (two tests restore the bracket for a
steady command, leaving the rest of the budget to narrow it), so a steady command
converges over consecutive calls and never loses ground (lo is re-proven each call).
Any state gives a feasible result, but s_t depends on it (by less than SCALE_TOL once
converged): allocate() is deterministic given (state, wrench).  Use one Allocator per
control loop; Allocator(..., thrust_solves=100) finishes every bisection in one call.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .hquad_allocate import BRANCHES, SCALE_TOL, allocate, compile_kernels  # noqa: F401  (SCALE_TOL: named here)
from .problem import Geometry, Limits, _wrench
from .solver import problem_array

THRUST_SOLVES = 3         # at most this many feasibility solves for s_t per call (the cycle budget)

AXES = ("F_py", "F_pz", "tau_px", "tau_py", "tau_pz")


@dataclass(frozen=True, slots=True)
class Allocation:
    """Actuator commands for one wrench.

    F: rotor thrusts (4,) in N; alpha, beta: arm angles (rad); branch: "equal" (alpha = beta,
    interior optimum), "mirror" (alpha + beta = pi) or "boundary" (a thrust or servo on a
    limit); saturated: the commanded wrench was infeasible and was reduced; reduced: names
    of the reduced axes (from AXES); wrench: the wrench the commands achieve, (4.2)/(4.4).
    """
    F: np.ndarray
    alpha: float
    beta: float
    branch: str
    saturated: bool
    wrench: np.ndarray
    reduced: tuple[str, ...] = ()

    @property
    def total_thrust(self) -> float:
        """F1 + F2 + F3 + F4, the objective of (4.30)."""
        return float(self.F.sum())


def _finite_wrench(B) -> tuple[float, float, float, float, float]:
    """B as five floats; ValueError for a wrong length or a NaN/inf entry."""
    try:
        Fy, Fz, tx, ty, tz = (float(x) for x in B)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"wrench must be 5 numbers [F_py, F_pz, tau_px, tau_py, tau_pz]: {exc}") from None
    if not math.isfinite(Fy + Fz + tx + ty + tz):
        for name, x in zip(AXES, (Fy, Fz, tx, ty, tz)):
            if not math.isfinite(x):
                raise ValueError(f"wrench {name} = {x!r}: must be finite")
    return Fy, Fz, tx, ty, tz


def slew_limit(target: float, previous: float, rate: float, dt: float) -> float:
    """The angle command nearest to target reachable from previous at |rate| (rad/s) in dt (s)."""
    if not (math.isfinite(target) and math.isfinite(previous) and rate >= 0.0 and dt >= 0.0):
        raise ValueError(f"slew_limit(target={target!r}, previous={previous!r}, rate={rate!r}, dt={dt!r}): "
                         "need finite angles and rate, dt >= 0")
    step = rate * dt
    return previous + min(max(target - previous, -step), step)


class Allocator:
    """Optimal allocation of (4.30) for one vehicle, with limits and degradation.

    Keeps the warm-start state of the degradation (module docstring): one Allocator per
    control loop.
    """

    __slots__ = ("geometry", "limits", "thrust_solves", "_problem", "_thrust")

    def __init__(self, geometry: Geometry, limits: Limits, thrust_solves: int = THRUST_SOLVES):
        if thrust_solves < 1:
            raise ValueError(f"thrust_solves = {thrust_solves!r}: need at least one solve per call")
        self.geometry, self.limits, self.thrust_solves = geometry, limits, thrust_solves
        self._problem = problem_array(geometry, limits)
        self._thrust = np.zeros(4)   # [kept, lo, hi, y] of the last stage-2 bracket: the warm start
        compile_kernels(self._problem)     # before the loop, not in its first saturated cycle

    @classmethod
    def from_vehicle(cls, v) -> "Allocator":
        """From a vehicle tree of params.load_vehicle."""
        r, s = v.rotors, v.arms.servo
        return cls(Geometry(v.geometry.l1, v.geometry.l2, r.k),
                   Limits(r.thrust_min, r.thrust_max, s.angle_min, s.angle_max))

    def _result(self, sol, saturated: bool, reduced: tuple[str, ...]) -> Allocation:
        F1, F2, F3, F4, alpha, beta, branch = sol
        g = self.geometry
        achieved = _wrench(F1, F2, F3, F4, math.cos(alpha), math.sin(alpha), math.cos(beta), math.sin(beta),
                           g.l1, g.l2, g.k)
        return Allocation(np.array((F1, F2, F3, F4)), alpha, beta, branch, saturated,
                          np.array(achieved), reduced)

    def allocate(self, B) -> Allocation:
        """Actuator commands for the body wrench B = [F_py, F_pz, tau_px, tau_py, tau_pz] (N, N m).

        The exact optimum of (4.30) when B is feasible; otherwise B degraded in the order of
        the module docstring.  Raises ValueError for NaN/inf or a malformed B.  One compiled call
        (:func:`.hquad_allocate.allocate`).
        """
        out = np.empty(8)
        saturated = allocate(np.array(_finite_wrench(B)), self._problem, self._thrust, self.thrust_solves, out)
        F1, F2, F3, F4, alpha, beta, code, mask = out.tolist()
        reduced = ((("tau_px", "tau_py") if int(mask) & 4 else ()) + (("F_py", "F_pz") if int(mask) & 1 else ())
                   + (("tau_pz",) if int(mask) & 16 else ()))
        return self._result((F1, F2, F3, F4, alpha, beta, BRANCHES[int(code)]), saturated, reduced)
