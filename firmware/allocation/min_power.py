"""Minimum-power allocation of the vector-thrust family, problem (2.29)-(2.31) with limits:

    minimise  sum_i ||U_i||                  (2.30), the power factor of 2.5
    subject to A U = B                       (2.29), A of (2.12) with its missing row
               ||U_i|| <= thrust_max         thrust limit (a second-order cone)
               ||(U_ix, U_iy)|| <= c U_iz    tilt limit from the nominal axis Z^b, c = tan(cone)

a second-order cone program in 3n variables with 6 equality rows, solved in units of
thrust_max (U / T) with the torque rows divided by the arm scale (so every row is O(1)).

The dual.  With g_i = A_i^T y (A_i the 6 x 3 block of rotor i) and h_i(y) = ||Pi_K(g_i)||
(Pi_K the projection onto the tilt cone K), the Lagrangian dual of the problem is

    phi(y) = B^T y - sum_i max(0, h_i(y) - 1)          (thrust limit 1 in these units)

and phi(y) <= p* for EVERY y (weak duality), so power(U) - phi(y) bounds how far a feasible
U is from the optimum (the certificate used throughout), and phi(y) > n proves that B is
infeasible (no feasible U has power above n).  The optimality conditions say that with d_i =
Pi_K(g_i)/h_i each rotor is off (U_i = 0, h_i <= 1), in between (U_i = rho_i d_i, 0 <= rho_i
<= 1, h_i = 1) or at full thrust (U_i = d_i, h_i >= 1) -- whether d_i lies inside the cone or
on its surface (tilt limit active) follows from g_i.

Stage 1, Newton on the partition (:func:`.partition_newton.partition_newton`): for a guess of
which rotors are off / in between / full, Newton's method on the square system

    sum_between rho_i A_i d_i(y) + sum_full A_i d_i(y) = B,   h_i(y) - 1 - mu rho_i = 0 (between)

in (y, rho) (6 + #between unknowns; the Jacobian is [[sum w_i A_i D_i A_i^T, Q], [Q^T, -mu I]]
with D_i = dd_i/dg_i and Q = [A_i d_i]), switching a rotor whose rho or h leaves its set
(a primal-dual active-set method).  mu = MU adds (mu/2) sum ||U_i||^2 to the power: it picks
one point of a non-unique optimum (a hexacopter hovering has a 2-D face of optimal thrust
splits) and moves the power by at most mu n / 2.  Warm-started from the previous call's
(y, partition, rho), two steps suffice in flight; from a cold start first the parallel-thrust
closed form (:func:`.cold_starts.parallel`), then Newton from the least-squares thrusts
and, if that fails, from the force direction (:func:`.cold_starts.force_start`), mu first
taken larger where faces of optimal splits exist (MU_COLD_MANY).  Accepted only when
certified: U is formed, moved onto A U = B by the rotors in between, checked against the
limits to LIMIT_TOL, and the gap power(U) - phi(y) is at most GAP_TOL (relative).

Stage 2, interior point (:mod:`.cone_ipm`, primal-dual with Nesterov-Todd scaling and
Mehrotra's corrector, exploiting that no constraint couples two rotors) on the conic form --
robust where stage 1's switching does not settle (degenerate duals, rotors at the cones'
apex).  From its iterates stage 1 is retried as a polish (its partition read off the
iterate's thrusts where its dual y agrees, once the iterate is near feasible: POLISH_FROM_*),
which makes the result exact; short of IPM_TOL its best iterate within IPM_ACCEPT
is taken; an iterate with phi(y) > n stops it (infeasible).

Stage 3, degradation of an infeasible wrench: the same interior point on the exact-penalty
form  minimise sum ||U_i|| + sum_j w_j |(A U - B)_j|  (PRIORITY_WEIGHTS; A U - B = v+ - v-,
v+, v- >= 0, cost w^T (v+ + v-)): the reachable wrench nearest to B in the weighted L1 norm,
so the axes give way in the order of their weights -- yaw torque first, then force,
roll/pitch torque last (attitude is kept longest).
The result is flagged ``saturated``.

Every stage has a fixed work bound (steps, iterations); nothing divides by a quantity that
can vanish without a guard, so the result is finite for any finite B, and inside the limits.

Compiled with numba (``cache=True``: the machine code is kept on disk beside the modules, in
__pycache__, or in numba's user cache where that is not writable): the solver is built and
run once when :class:`MinPowerSolver` is constructed (:meth:`MinPowerSolver.warm_up`), so the
compilation, or the load of the cached code, happens before a control loop starts, never in it.
Numba rather than a C extension because the firmware ships as a pure wheel plus a wheelhouse
of binary wheels from the package index (tools/deploy/): numba and llvmlite publish manylinux
wheels for x86_64 and aarch64, so a Raspberry Pi-class companion computer needs no compiler and
the firmware wheel stays platform independent; the numerics stay readable Python.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np

from . import cone_ipm
from .cold_starts import cold_start, force_start, parallel
from .partition_newton import BETWEEN, FULL, LIMIT_TOL, OFF, partition_newton, phi, terms, workspace, workspace_size
from .small_linalg import all_finite, copy_into, mat_vec, max_abs

MU = 1e-10                      # the power's quadratic tie-break (units of thrust_max)
#: mu continued from a cold start where faces of optimal splits exist (n > 3): there the Newton
#: matrix is near singular at MU until the partition is right; three rotors have none (the
#: parallel-thrust system has 4 equations in 3 thrusts).  Straight from 1e-3 to MU the rotors in
#: between at small rho switched back and forth, so it went through 1e-6 (vt6, 1000 random feasible
#: wrenches, seed 1: 102 cold failures in NEWTON_STEPS_COLD, 61 through 1e-6); since stage 1 leaves
#: such cycles (partition_newton.CYCLE_WINDOW) the step through 1e-6 only costs one (vt6, 400 random
#: feasible wrenches, five seeds: steps p50 11 -> 10, p99 25-36 -> 22-32, failures 7 -> 6 in all)
MU_COLD_MANY = (1e-3,)
NEWTON_STEPS_WARM = 5           # stage-1 step bound from a warm start
#: what a certified result leaves the next call (state[0], out[3]): no warm start, a warm start for
#: Newton, or that the parallel-thrust closed form made it -- then the next call tries the closed form
#: first: a hexacopter's hover is on its degenerate face, where the warm Newton step is singular and
#: failed every call before the closed form settled it (vt6's flight set: 400 of 400 calls)
NO_WARM, WARM_NEWTON, WARM_PARALLEL = 0, 1, 2
WARM_RESIDUAL_MAX = 0.05        # a warm start this far off (scaled residual) is not tried
#: ... from each of the two cold starts (over the continuation).  The second, from the force
#: direction, settles half of vt3's and 38 of vt6's 61 wrenches (of 1000 random feasible ones,
#: seed 1) the first leaves, at 10-12 steps (p50)
NEWTON_STEPS_COLD = 24
POLISH_STEPS = 4                # ... as stage 2's polish
#: stage 2 tries the polish at an iterate whose gap power - phi(y) is below POLISH_FROM_GAP
#: (relative) and whose score (the interior point's relative residuals and gap) is below
#: POLISH_FROM_SCORE: a primal iterate still far from A U = B has a meaningless power (vt3's
#: cold wrenches spent 6 attempts, 22 steps at p50 without the score, 4 and 16 with it)
POLISH_FROM_GAP = 1e-5
POLISH_FROM_SCORE = 1e-3
#: the polish's partition: a rotor is read off OFF or FULL only where the dual agrees (h_i beyond
#: 1 by this), else in between -- vt6's first attempt then succeeds at p50 (2 attempts before)
READOFF_H = 1e-4
#: ... and, once the iterate is this accurate (score), a second read-off at READOFF_H_LATE: a rotor
#: whose h_i stays 4e-5 from 1 is off or full, and read in between its polish failed at every iterate
#: until the interior point stalled at a score of 5e-8, short of IPM_ACCEPT, and a feasible wrench was
#: degraded (vt6, 1 of 3200 random feasible wrenches, seed 22; 1 of 400 in the bench's, seed 1)
READOFF_LATE_SCORE = 1e-6
READOFF_H_LATE = 1e-6
IPM_ITERATIONS = 30             # stage 2 and 3 iteration bounds
IPM_TOL = 1e-10
#: stage 2 ends without IPM_TOL (a breakdown or the bound near a degenerate optimum): its best
#: iterate is taken if within this (Clarabel's default tolerances), then checked as any other
IPM_ACCEPT = 1e-8
#: exact-penalty weights of (Fx, Fy, Fz, tau_x, tau_y, tau_z) in scaled units: the degradation priority
PRIORITY_WEIGHTS = np.array([1e3, 1e3, 1e3, 1e4, 1e4, 1e2])


@dataclass(frozen=True)
class Solution:
    """U (n x 3, rows U_i in {b}, N), the wrench it makes, and how it was found."""
    U: np.ndarray
    wrench: np.ndarray
    power: float             # sum ||U_i||, (2.30)
    stage: int               # 1 partition Newton, 2 interior point (+ polish), 3 degraded
    steps: int               # Newton steps and interior-point iterations spent
    saturated: bool          # B was infeasible: wrench is the degraded one
    dual: np.ndarray | None = None        # y (scaled) of a certified result: the next warm start
    partition: tuple | None = None
    rho: tuple | None = None


class MinPowerSolver:
    """Problem (2.31) with thrust and tilt limits for one vehicle (A fixed, B per call)."""

    def __init__(self, A: np.ndarray, thrust_max: float, cone: float):
        A = np.asarray(A, dtype=float)
        if A.shape[0] != 6 or A.shape[1] % 3 or A.shape[1] < 9:
            raise ValueError(f"A must be 6 x 3n with n >= 3, got {A.shape}")
        if np.linalg.matrix_rank(A) < 6:
            raise ValueError("A has rank < 6: the rotors cannot make every wrench")
        if not (0.0 < cone < math.pi / 2) or thrust_max <= 0.0:
            raise ValueError("the tilt cone must be in (0, 90) deg and thrust_max positive")
        n = A.shape[1] // 3
        self.A, self.n, self.thrust_max = np.ascontiguousarray(A), n, float(thrust_max)
        if np.any(np.abs(A[:3] - np.tile(np.eye(3), n)) > 0):
            raise ValueError("the force rows of A must be [I I ... I] (the thrust vectors add up)")
        arm = np.linalg.norm(A[3:]) / np.linalg.norm(A[:3])
        self._row = np.array([1.0, 1.0, 1.0, 1.0 / arm, 1.0 / arm, 1.0 / arm]) / self.thrust_max
        As = self._row[:, None] * A * self.thrust_max                                # B_ = row B
        blocks = As.reshape(6, n, 3).transpose(1, 0, 2)                               # A_i (n, 6, 3)
        pieces = (blocks[:, 3:, :].reshape(n, 9),                                      # Mr
                  np.einsum("nai,nbi->nab", blocks, blocks),                           # Gm = A_i A_i^T
                  As, np.linalg.pinv(As), _pinv_table(As),
                  np.array([math.tan(cone), math.sin(cone), math.cos(cone)]),
                  self.A, np.array([self.thrust_max]), self._row,
                  np.zeros(workspace_size(n)), np.zeros(_scratch_size()))
        #: the problem data in one array (:func:`_unpack`), stage 1's scratch at its end: one argument per
        #: compiled call, not ten
        self._data = np.concatenate([[float(n)]] + [np.ravel(p) for p in pieces])
        self.warm_up()

    def warm_up(self) -> None:
        """Compile (or load from numba's cache) and run every stage once: the hover-like wrench
        (stage 1), a wrench beyond the limits (stages 2 and 3), and a warm-started call."""
        hover = self.solve(np.array([0.0, 0.0, self.n * 0.5 * self.thrust_max, 0, 0, 0]))
        self.solve(np.array([0.0, 0.0, 2.0 * self.n * self.thrust_max, 0, 0, 0]), hover)

    def solve(self, B, warm: "Solution | None" = None) -> Solution:
        """The optimum for wrench B (6 finite numbers), warm-started from the previous solution
        (or None).  Raises ValueError for a wrench that is not 6 finite numbers."""
        B = np.asarray(B, dtype=float).reshape(-1)
        n = self.n
        state = np.zeros(7 + 2 * n)                     # warm, y (6), rho (n), partition (n)
        if warm is not None and warm.dual is not None:
            state[0] = WARM_NEWTON
            state[1:7], state[7:7 + n], state[7 + n:] = warm.dual, warm.rho, warm.partition
        out = np.empty(5 + 3 * n + 6)                   # stage, steps, saturated, certified, power, U, wrench
        _solve(self._data, B, state, out)
        if out[0] == 0.0:
            raise ValueError(f"a wrench is 6 finite numbers, got {B.tolist()}")
        U, wrench, power = out[5:5 + 3 * n].reshape(n, 3), out[5 + 3 * n:], float(out[4])
        stage, steps, saturated = int(out[0]), int(out[1]), bool(out[2])
        if out[3] == 0.0:
            return Solution(U, wrench, power, stage, steps, saturated)
        return Solution(U, wrench, power, stage, steps, saturated, state[1:7],
                        tuple(state[7 + n:].astype(np.int64).tolist()), tuple(state[7:7 + n].tolist()))

    def power(self, U) -> float:
        return float(np.sqrt((np.asarray(U).reshape(self.n, 3) ** 2).sum(1)).sum())


def _pinv_table(As: np.ndarray) -> np.ndarray:
    """For every set of rotors (bit i: rotor i) the pseudo-inverse of A's columns of those
    rotors, embedded in 3n rows: stage 1's least-norm move onto A U = B by the rotors in between."""
    n = As.shape[1] // 3
    table = np.zeros((1 << n, 3 * n, 6))
    for mask in range(1, 1 << n):
        cols = [3 * i + k for i in range(n) if mask >> i & 1 for k in range(3)]
        table[mask, cols] = np.linalg.pinv(As[:, cols])
    return table


@numba.njit(cache=True, error_model="numpy")
def _sizes(n):
    """The lengths of the pieces packed by :class:`MinPowerSolver` after n."""
    return 9 * n, 36 * n, 18 * n, 18 * n, (1 << n) * 18 * n, 3, 18 * n, 1, 6, workspace_size(n), _scratch_size()


@numba.njit(cache=True, error_model="numpy")
def _scratch_size() -> int:
    """The scaled wrench b (6) and the continuation's mus (1 + len(MU_COLD_MANY))."""
    return 6 + 1 + len(MU_COLD_MANY)


@numba.njit(cache=True, error_model="numpy")
def data_size(n) -> int:
    """The length of the packed problem data (a caller may append its own after it)."""
    total = 1
    for size in _sizes(n):
        total += size
    return total


@numba.njit(cache=True, error_model="numpy")
def _unpack(data):
    """The views of the problem data packed by :class:`MinPowerSolver` (at the start of ``data``):
    (Mr, Gm, As, pinv_all, pinv_tab, cone, A, thrust_max, row, work, scratch).  Offsets, not a list of views: a
    list cost 0.6 us of every call."""
    n = int(data[0])
    s = _sizes(n)
    o1 = 1 + s[0]
    o2 = o1 + s[1]
    o3 = o2 + s[2]
    o4 = o3 + s[3]
    o5 = o4 + s[4]
    o6 = o5 + s[5]
    o7 = o6 + s[6]
    o8 = o7 + s[7]
    o9 = o8 + s[8]
    o10 = o9 + s[9]
    return (data[1:o1].reshape(n, 9), data[o1:o2].reshape(n, 6, 6), data[o2:o3].reshape(6, 3 * n),
            data[o3:o4].reshape(3 * n, 6), data[o4:o5].reshape(1 << n, 3 * n, 6), data[o5:o6],
            data[o6:o7].reshape(6, 3 * n), data[o7], data[o8:o9], data[o9:o10], data[o10:o10 + s[10]])


@numba.njit(cache=True, error_model="numpy")
def _solve(data, B, state, out) -> None:
    """The three stages for wrench B (N, N m) from state = (warm, y, rho, partition) (warm one of
    NO_WARM, WARM_NEWTON, WARM_PARALLEL); out = (stage, steps, saturated, certified, power, U (n x 3,
    N), wrench), state the result's (certified: a stage-1 result, the next warm start, as the next
    call's warm); stage 0 if B is not 6 finite numbers."""
    Mr, Gm, As, pinv_all, pinv_tab, cone, A, thrust_max, row, work, scratch = _unpack(data)
    n = Mr.shape[0]
    ws = workspace(work, n)
    if B.size != 6 or not all_finite(B):
        out[0] = 0.0
        return
    b = scratch[:6]
    for k in range(6):
        b[k] = row[k] * B[k]
    y, rho, part = state[1:7], state[7:7 + n], ws[13]
    for i in range(n):
        part[i] = int(state[7 + n + i])
    U = out[5:5 + 3 * n].reshape(n, 3)
    stage, steps, saturated, certified = _stages(Mr, Gm, As, pinv_all, pinv_tab, cone, b, y, part, rho,
                                                 int(state[0]), U, ws, scratch[6:])
    for i in range(n):
        state[7 + n + i] = part[i]
    power = 0.0
    for i in range(n):
        for k in range(3):
            U[i, k] *= thrust_max
        power += math.sqrt(U[i, 0] ** 2 + U[i, 1] ** 2 + U[i, 2] ** 2)
    mat_vec(A, out[5:5 + 3 * n], out[5 + 3 * n:])
    out[0], out[1], out[2], out[3], out[4] = stage, steps, saturated, certified, power


@numba.njit(cache=True, error_model="numpy")
def _stages(Mr, Gm, As, pinv_all, pinv_tab, cone, b, y, part, rho, warm, U, ws, mus):
    """(stage, steps, saturated, what the next call's warm start is: NO_WARM, WARM_NEWTON or
    WARM_PARALLEL) with U in scaled units, from the warm start ``warm`` (the same codes); ws is stage
    1's scratch, mus 1 + len(MU_COLD_MANY) of scratch for the continuation."""
    if max_abs(b, 6) < 1e-14:
        U[:, :] = 0.0
        return 1, 0, False, NO_WARM
    # the starts in turn -- 0 the warm one, 1 the least-squares thrusts (after the parallel-thrust closed
    # form), 2 the force direction -- through one call of stage 1: one compiled copy of partition_newton
    # serves the warm and the cold starts (a call per start compiled one copy a step bound, as a literal
    # each, and a cold call ran two of them: 7.5 kB more machine code to fetch, where the caches are cold)
    steps, n = 0, Mr.shape[0]
    mus[0], count, bound, residual_max = MU, 1, NEWTON_STEPS_WARM, WARM_RESIDUAL_MAX
    if warm == WARM_PARALLEL and parallel(Mr, As, pinv_tab, cone, b, y, part, rho, U, ws):
        return 1, steps, False, WARM_PARALLEL
    for start in range(0 if warm != NO_WARM else 1, 3):
        if start == 1:
            if warm != WARM_PARALLEL and parallel(Mr, As, pinv_tab, cone, b, y, part, rho, U, ws):
                return 1, steps, False, WARM_PARALLEL
            cold_start(pinv_all, b, y, part, rho, ws)
            count, bound, residual_max = 1, NEWTON_STEPS_COLD, math.inf
            if n > 3:
                for k in range(len(MU_COLD_MANY)):
                    mus[k] = MU_COLD_MANY[k]
                count = 1 + len(MU_COLD_MANY)
            mus[count - 1] = MU
        elif start == 2 and not force_start(b, y, part, rho):
            break
        ok, k = partition_newton(Mr, Gm, As, pinv_tab, cone, b, y, part, rho, mus[:count], bound, residual_max, U, ws)
        steps += k
        if ok:
            return 1, steps, False, WARM_NEWTON
    return _interior(Mr, Gm, As, pinv_all, pinv_tab, cone, b, y, part, rho, U, steps, ws)


@numba.njit(cache=True, error_model="numpy")
def _interior(Mr, Gm, As, pinv_all, pinv_tab, cone, b, y, part, rho, U, steps, ws):
    """Stage 2 (the exact form, stage 1 retried from its iterates as a polish; phi(y) > n
    proves B infeasible), then stage 3 (the exact-penalty form) for what it does not settle."""
    n = Mr.shape[0]
    c = cone[0]
    cost = np.zeros(4 * n)
    for i in range(n):
        cost[4 * i] = 1.0
    x, yy, s, z = np.zeros(4 * n), np.zeros(6), np.zeros(8 * n), np.zeros(8 * n)
    rx, ry, rz = np.empty(4 * n), np.empty(6), np.empty(8 * n)
    cones = cone_ipm._cones(n, 0)
    h = np.empty(n)
    Q, inside, P, side = np.empty((n, 6)), np.empty(n), np.empty((n, 6)), np.empty(n)
    converged, infeasible, it, best, x_best = False, False, 0, math.inf, np.empty(4 * n)
    if cone_ipm.start(As, c, b, n, 0, cost, cones, x, yy, s, z):
        for it in range(IPM_ITERATIONS + 1):
            done, gap, score = cone_ipm.residuals(As, c, b, n, 0, cost, x, yy, s, z, rx, ry, rz, IPM_TOL)
            if done:
                converged = True
                break
            if score < best:
                best = score
                copy_into(x_best, x)
            for k in range(6):
                y[k] = -yy[k]                             # c + E^T y + G^T z = 0: phi's y is -y
            terms(Mr, cone, y, h, Q, inside, P, side)
            bound = phi(b, y, h)
            if bound > n + 1e-9:                          # infeasible: no U has power above n
                infeasible = True
                break
            power = 0.0
            for i in range(n):
                power += x[4 * i]
            if score <= POLISH_FROM_SCORE and power - bound <= POLISH_FROM_GAP * max(1.0, power):
                for readoff in (READOFF_H, READOFF_H_LATE):
                    if readoff == READOFF_H_LATE and score > READOFF_LATE_SCORE:
                        break
                    for i in range(n):
                        r = math.sqrt(x[4 * i + 1] ** 2 + x[4 * i + 2] ** 2 + x[4 * i + 3] ** 2)
                        off, full = h[i] < 1.0 - readoff and r < 0.5, h[i] > 1.0 + readoff and r > 0.5
                        part[i] = OFF if off else (FULL if full else BETWEEN)
                        rho[i] = min(r, 1.0)
                    for k in range(6):
                        y[k] = -yy[k]
                    ok, k = partition_newton(Mr, Gm, As, pinv_tab, cone, b, y, part, rho, np.array([MU]),
                                             POLISH_STEPS, math.inf, U, ws)
                    steps += k
                    if ok:
                        return 2, steps + it, False, WARM_NEWTON
            if it == IPM_ITERATIONS or not cone_ipm.newton_step(As, c, n, 0, cones, x, yy, s, z, rx, ry, rz,
                                                                 gap / cones.shape[0]):
                break
    steps += it
    if not converged and not infeasible and best <= IPM_ACCEPT:
        copy_into(x, x_best)
        converged = True
    if converged:
        Uf, r, move = U.reshape(3 * n), np.empty(6), np.empty(3 * n)
        for i in range(n):
            for k in range(3):
                Uf[3 * i + k] = x[4 * i + 1 + k]
        mat_vec(As, Uf, r)
        for k in range(6):
            r[k] -= b[k]
        mat_vec(pinv_all, r, move)
        for k in range(3 * n):
            Uf[k] -= move[k]
        _onto_limits(U, cone)
        mat_vec(As, Uf, r)
        for k in range(6):
            r[k] -= b[k]
        if max_abs(r, 6) <= LIMIT_TOL * 1e3:
            return 2, steps, False, NO_WARM
    return 3, steps + _degrade(As, cone, b, U), True, NO_WARM


@numba.njit(cache=True, error_model="numpy")
def _degrade(As, cone, b, U) -> int:
    """Stage 3 into U (inside the limits, zeros after a breakdown); returns its iterations."""
    n = U.shape[0]
    c = cone[0]
    ne = 12
    cost = np.zeros(4 * n + ne)
    for i in range(n):
        cost[4 * i] = 1.0
    for k in range(6):
        cost[4 * n + k] = cost[4 * n + 6 + k] = PRIORITY_WEIGHTS[k]
    size = 8 * n + ne
    x, yy, s, z = np.zeros(4 * n + ne), np.zeros(6), np.zeros(size), np.zeros(size)
    rx, ry, rz = np.empty(4 * n + ne), np.empty(6), np.empty(size)
    cones = cone_ipm._cones(n, ne)
    it = 0
    if cone_ipm.start(As, c, b, n, ne, cost, cones, x, yy, s, z):
        for it in range(IPM_ITERATIONS + 1):
            done, gap, _ = cone_ipm.residuals(As, c, b, n, ne, cost, x, yy, s, z, rx, ry, rz, IPM_TOL)
            if done or it == IPM_ITERATIONS or not cone_ipm.newton_step(As, c, n, ne, cones, x, yy, s, z, rx, ry,
                                                                         rz, gap / cones.shape[0]):
                break
    for i in range(n):
        U[i, 0], U[i, 1], U[i, 2] = x[4 * i + 1], x[4 * i + 2], x[4 * i + 3]
    _onto_limits(U, cone)
    if not all_finite(U.reshape(U.size)):
        U[:, :] = 0.0
    return it


@numba.njit(cache=True, error_model="numpy")
def _onto_limits(U, cone) -> None:
    """Each U_i onto its limit set (the cone, then the ball), in place: removes the rounding
    of an interior-point iterate."""
    c, sn, cs = cone[0], cone[1], cone[2]
    for i in range(U.shape[0]):
        a = math.hypot(U[i, 0], U[i, 1])
        if a > c * U[i, 2]:
            if c * a <= -U[i, 2]:
                U[i, 0] = U[i, 1] = U[i, 2] = 0.0
            else:
                r = sn * a + cs * U[i, 2]
                U[i, 0], U[i, 1], U[i, 2] = r * sn * U[i, 0] / a, r * sn * U[i, 1] / a, r * cs
        nrm = math.sqrt(U[i, 0] ** 2 + U[i, 1] ** 2 + U[i, 2] ** 2)
        if nrm > 1.0:
            for k in range(3):
                U[i, k] /= nrm
