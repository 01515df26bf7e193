"""Allocation of the vector-thrust family (seed 2.4.2): wrench in, rotor speeds and tilts out.

``VectorThrustAllocator.from_vehicle(params.load_vehicle("vt3")).allocate(B)`` takes the
wanted thrust wrench B = [F; tau] in {b} (force, torque about the origin O) and returns each
rotor's thrust vector U_i (the minimum-power solution of :mod:`.min_power`), and from it by
(2.32) the speed and the two servo angles:

    omega_i = sqrt(||U_i|| / K_F)
    beta_i  = asin((U_ix C_g + U_iy S_g) / ||U_i||)
    alpha_i = atan2(U_ix S_g - U_iy C_g, U_iz)          (atan2, not the printed arctan)

which invert d_i = Rz(gamma_i) Rx(alpha_i) Ry(beta_i) e_z = [C_g S_b + S_g S_a C_b,
S_g S_b - C_g S_a C_b, C_a C_b].  A rotor with no thrust keeps its previous angles (its
direction is undefined there; below OFF_THRUST of thrust_max it is noise).  :func:`thrust_vectors` is the forward model (speeds and
angles back to U_i), :func:`wrench` is A U: together they return the wrench to rounding.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numba
import numpy as np

from params.vt_schema import allocation_matrix, arm_angles, rotor_positions, thrust_constant

from .min_power import MinPowerSolver, _solve, data_size

OFF_THRUST = 1e-9          # a rotor below this fraction of thrust_max keeps its previous angles


@dataclass(frozen=True)
class VectorThrustGeometry:
    """What the allocation knows of the vehicle (``--describe`` prints it)."""
    positions: np.ndarray      # r_i^b (n x 3), m
    gamma: np.ndarray          # arm angles gamma_i, rad
    spin_dirs: np.ndarray      # D_i
    k: float                   # K_M / K_F, m
    k_f: float                 # K_F, N s^2/rad^2
    thrust_max: float          # N
    cone: float                # tilt limit from Z^b, rad

    @classmethod
    def from_vehicle(cls, v) -> "VectorThrustGeometry":
        n = v.geometry.arms
        return cls(rotor_positions(n, v.geometry.arm_length), arm_angles(n),
                   np.asarray(v.rotors.spin_dirs, dtype=float), v.rotors.k, thrust_constant(v),
                   v.rotors.thrust_max, v.tilt.cone)

    @property
    def n(self) -> int:
        return len(self.gamma)

    @property
    def A(self) -> np.ndarray:
        return allocation_matrix(self.positions, self.spin_dirs, self.k)

    def describe(self) -> dict:
        return {"family": "vector_thrust", "arms": self.n, "arm_positions_m": self.positions.tolist(),
                "arm_angles_rad": self.gamma.tolist(), "spin_dirs": [int(d) for d in self.spin_dirs],
                "k_m": self.k, "k_f_N_s2": self.k_f, "thrust_min_N": 0.0, "thrust_max_N": self.thrust_max,
                "tilt_cone_rad": self.cone}


def rotor_directions(gamma, alpha, beta) -> np.ndarray:
    """d_i = Rz(gamma_i) Rx(alpha_i) Ry(beta_i) e_z (rows), the thrust axes in {b}."""
    cg, sg = np.cos(gamma), np.sin(gamma)
    ca, sa = np.cos(alpha), np.sin(alpha)
    cb, sb = np.cos(beta), np.sin(beta)
    return np.column_stack([cg * sb + sg * sa * cb, sg * sb - cg * sa * cb, ca * cb])


def thrust_vectors(geometry: VectorThrustGeometry, omega, alpha, beta) -> np.ndarray:
    """Forward model: U_i = K_F omega_i^2 d_i (2.1)-(2.2), rows."""
    f = geometry.k_f * np.asarray(omega, dtype=float) ** 2
    return f[:, None] * rotor_directions(geometry.gamma, alpha, beta)


def wrench(geometry: VectorThrustGeometry, U) -> np.ndarray:
    """B = A U: [sum U_i; sum r_i x U_i + D_i k U_i] in {b} (torque about O)."""
    U = np.asarray(U, dtype=float).reshape(geometry.n, 3)
    torque = np.cross(geometry.positions, U) + geometry.k * geometry.spin_dirs[:, None] * U
    return np.concatenate([U.sum(0), torque.sum(0)])


def rotor_commands(geometry: VectorThrustGeometry, U, alpha_prev=None, beta_prev=None):
    """(2.32): (thrust F_i, speed omega_i, alpha_i, beta_i) of each rotor from U_i (rows).
    Where U_i is (numerically) 0 the angles are the previous ones (zeros when none are given)."""
    U = np.ascontiguousarray(U, dtype=float).reshape(geometry.n, 3)
    n = geometry.n
    a0 = np.zeros(n) if alpha_prev is None else np.ascontiguousarray(alpha_prev, dtype=float)
    b0 = np.zeros(n) if beta_prev is None else np.ascontiguousarray(beta_prev, dtype=float)
    out = np.empty((4, n))
    _commands(U, np.cos(geometry.gamma), np.sin(geometry.gamma), geometry.k_f, OFF_THRUST * geometry.thrust_max,
              a0, b0, out)
    return out[0], out[1], out[2], out[3]


@numba.njit(cache=True, error_model="numpy")
def _commands(U, cg, sg, k_f, off, alpha_prev, beta_prev, out) -> None:
    """Rows of out: F_i, omega_i, alpha_i, beta_i by (2.32) (the angles kept where F_i <= off)."""
    for i in range(U.shape[0]):
        ux, uy, uz = U[i, 0], U[i, 1], U[i, 2]
        F = math.sqrt(ux * ux + uy * uy + uz * uz)
        out[0, i], out[1, i] = F, math.sqrt(F / k_f)
        if F > off:
            out[2, i] = math.atan2(ux * sg[i] - uy * cg[i], uz)
            out[3, i] = math.asin(min(max((ux * cg[i] + uy * sg[i]) / F, -1.0), 1.0))
        else:
            out[2, i], out[3, i] = alpha_prev[i], beta_prev[i]


class VectorThrustAllocation(NamedTuple):
    """One allocation: thrust vectors, rotor commands, the wrench made, and flags (a named tuple: immutable,
    and built in a fraction of a frozen dataclass's time, which was a tenth of the 300 Hz call)."""
    U: np.ndarray              # n x 3, {b}
    thrust: np.ndarray         # F_i = ||U_i||, N
    omega: np.ndarray          # rad/s
    alpha: np.ndarray          # rad
    beta: np.ndarray           # rad
    wrench: np.ndarray         # A U (the commanded one unless saturated)
    power: float               # sum ||U_i||, (2.30)
    saturated: bool            # B was infeasible and was degraded (min_power.PRIORITY_WEIGHTS)
    stage: int


class VectorThrustAllocator:
    """The 300 Hz loop's allocator: one per loop (it keeps the warm start and the angles).
    Constructing it compiles the solver (or loads it from numba's cache): do it before the
    loop starts."""

    def __init__(self, geometry: VectorThrustGeometry):
        self.geometry = geometry
        self.solver = MinPowerSolver(geometry.A, geometry.thrust_max, geometry.cone)
        n = geometry.n
        o = self.solver._data.size
        #: everything the compiled call reads or keeps in one array (numba checks every argument's type
        #: at each call, about 0.25 us an array: 3 arguments, not 8): the solver's problem data, cos and
        #: sin gamma_i, (K_F, the off thrust), the warm start in the solver's packed form (min_power._solve's
        #: state; [0] = 1: use it), the last alpha_i, beta_i (kept for a rotor off), and the solver's
        #: output (min_power._solve's out: _allocate copies what the result shows from it)
        self._buf = np.concatenate([self.solver._data, np.cos(geometry.gamma), np.sin(geometry.gamma),
                                    [geometry.k_f, OFF_THRUST * geometry.thrust_max], np.zeros(7 + 2 * n),
                                    np.zeros(2 * n), np.zeros(5 + 3 * n + 6)])
        self._state = self._buf[o + 2 * n + 2:o + 4 * n + 9]
        self._angles = self._buf[o + 4 * n + 9:o + 6 * n + 9]
        self._n = n
        rotor_commands(geometry, np.zeros((n, 3)))                   # compiled before the loop too
        self.allocate(np.zeros(6))
        self._state[:], self._angles[:] = 0.0, 0.0

    @classmethod
    def from_vehicle(cls, v) -> "VectorThrustAllocator":
        return cls(VectorThrustGeometry.from_vehicle(v))

    def allocate(self, B) -> VectorThrustAllocation:
        """Allocate B = [Fx, Fy, Fz, tau_x, tau_y, tau_z] ({b}, N and N m about O), warm-started from the
        previous call.  Raises ValueError for a wrench that is not 6 finite numbers.  One compiled call
        (:func:`_allocate`) into one new output array: the Python around it is the result's views (each
        result owns its array, so a kept result never changes)."""
        B = np.asarray(B, dtype=float).reshape(-1)
        n = self._n
        out = np.empty(7 * n + 6)
        stage, saturated, power = _allocate(self._buf, B, out)
        if stage == 0:
            raise ValueError(f"a wrench is 6 finite numbers, got {B.tolist()}")
        rows = out[3 * n:7 * n].reshape(4, n)
        # tuple.__new__ is what the named tuple's own constructor calls (0.15 us less than calling it)
        return tuple.__new__(VectorThrustAllocation, (out[:3 * n].reshape(n, 3), rows[0], rows[1], rows[2], rows[3],
                                                      out[7 * n:], power, saturated, stage))


@numba.njit(cache=True, error_model="numpy")
def _allocate(buf, B, out):
    """min_power._solve from the warm start kept in ``buf`` (laid out by :class:`VectorThrustAllocator`),
    which it leaves there for the next call (used only if certified), then (2.32): out = (U (n x 3, N),
    F, omega, alpha, beta (n each), wrench A U (6)), the angles kept in ``buf`` for a rotor off.  Returns
    (stage, saturated, power); stage 0 for a wrench that is not 6 finite numbers."""
    n = int(buf[0])
    m, o = 5 + 3 * n + 6, data_size(n)
    cg, sg, k_f, off = buf[o:o + n], buf[o + n:o + 2 * n], buf[o + 2 * n], buf[o + 2 * n + 1]
    state, angles = buf[o + 2 * n + 2:o + 4 * n + 9], buf[o + 4 * n + 9:o + 6 * n + 9]
    solved = buf[o + 6 * n + 9:o + 6 * n + 9 + m]
    _solve(buf, B, state, solved)
    if solved[0] == 0.0:
        return 0, False, 0.0
    state[0] = solved[3]                   # a certified result is the next call's warm start
    for k in range(3 * n):
        out[k] = solved[5 + k]
    for k in range(6):
        out[7 * n + k] = solved[5 + 3 * n + k]
    cmd = out[3 * n:7 * n].reshape(4, n)
    _commands(out[:3 * n].reshape(n, 3), cg, sg, k_f, off, angles[:n], angles[n:], cmd)
    for i in range(n):
        angles[i], angles[n + i] = cmd[2, i], cmd[3, i]
    return int(solved[0]), solved[2] != 0.0, solved[4]
