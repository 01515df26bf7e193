"""Single-level 6-DOF adaptive robust control of the vector-thrust family, (2.19)-(2.28).

    chi = [lambda; eta] (position of O in {e}, ZYX Euler angles), e = chi - chi_d (angles wrapped)
    Lambda = diag(R_b^e, Psi)                                            (2.13), (2.14)
    s = nu - Lambda^-1 (chi_d' - k1 e)                                   (2.19)
    Z = d/dt[Lambda^-1 (chi_d' - k1 e)]
      = (Lambda^-1)' (chi_d' - k1 e) + Lambda^-1 (chi_d'' - k1 e'),  e' = Lambda nu - chi_d'
        (the printed Z lacks the dot on its first Lambda^-1; (Lambda^-1)' = diag(-S(w) R^T, (Psi^-1)'))
    M s' = B + Phi^T Theta + Delta,  Phi^T = -Y(Z)  (Y: vt_dynamics.regressor, Y Theta = M Z - N)
    B = B_a + B_s1 + B_s2,  B_a = Y(Z) Theta_hat,  B_s1 = -k2 s            (2.22), (2.24)
    B_s2 = -min(h^2 / (4 eps), k_s2_max) s                              (2.25), capped per axis
    Theta_hat' = Proj(Gamma sigma),  sigma = Phi s = -Y(Z)^T s          (2.16), (2.26)

With a ``composite`` estimator (firmware.control.vt_composite, the gains' ``arc.composite``) the
adaptation is Slotine and Li's composite law instead: the same sigma with the least-squares gain
P, plus the filtered torque prediction error (the inertia, which the tracking error alone does
not find on the spiral); the caller then reports each cycle's realised wrench (:meth:`realised`).

Far from the reference (the seed's start of 2.5 is 0.7 m and 0.5 rad off) the wrench this asks
for is beyond the rotors' reach; so e enters s through sat(e) = clip(e, -e_max, e_max) (and
its derivative, zero where it clips), which bounds the demanded approach speed to k1 e_max --
inside |e| < e_max the law is the seed's.  The caller freezes the adaptation (adapt_on=False)
while the allocation saturates: the wrench applied is then not the B the regressor assumes.

h = sum_j (Theta_max - Theta_min)_j ||Y_j|| + delta bounds ||Phi^T Theta_tilde + Delta|| (as
the attitude ARC of 4.4.1 bounds it), so s^T (B_s2 - Phi^T Theta_tilde + Delta) <= eps where the
cap does not bind.  B is the thrust wrench in {b}, torque about O, for the allocation.
Pure math; runs where the attitude is measured at 300 Hz (docs/vector_thrust.md).
"""
from __future__ import annotations

import math

import numpy as np

from firmware.control.projection import adapt
from firmware.control.vt_composite import TorquePredictionError
from firmware.control.vt_dynamics import regressor
from firmware.frames import cross3, psi_inverse, psi_inverse_dot, psi_matrix, rot_be, wrap_pi


class VectorThrustARC:
    """One controller instance (it holds Theta_hat)."""

    def __init__(self, k1, k2, gamma, eps: float, k_s2_max, delta: float, theta0, theta_min, theta_max,
                 e_max=None, composite: TorquePredictionError | None = None):
        self.k1, self.k2 = np.asarray(k1, float), np.asarray(k2, float)
        self.e_max = np.full(6, np.inf) if e_max is None else np.asarray(e_max, float)
        self.gamma = np.asarray(gamma, float)
        self.eps, self.delta = float(eps), float(delta)
        self.k_s2_max = np.asarray(k_s2_max, float)
        self.theta_min, self.theta_max = np.asarray(theta_min, float), np.asarray(theta_max, float)
        self.theta_hat = np.clip(np.asarray(theta0, float), self.theta_min, self.theta_max)
        self.composite = composite
        self.s = np.zeros(6)
        self.B = np.zeros(6)

    @classmethod
    def from_gains(cls, gains, theta0, wrench_lag_s: float = 0.0, period: float = 1.0 / 300.0) -> "VectorThrustARC":
        """From the gains' ``arc`` section; ``wrench_lag_s`` is the rotors' time constant (the vehicle
        file's ``rotors.time_constant``), ``period`` the loop's, both for the composite law."""
        g = gains
        c = g.get("composite")
        composite = None if c is None else TorquePredictionError(
            g.gamma, c.drag_gain, c.filter_rate, c.weight, wrench_lag_s, period)
        return cls(g.k1, g.k2, g.gamma, g.eps, g.k_s2_max, g.delta, theta0, g.theta_min, g.theta_max, g.e_max,
                   composite)

    def realised(self, wrench) -> None:
        """The wrench the allocation realised for this cycle's B (the composite law's applied torque)."""
        if self.composite is not None:
            self.composite.realised(wrench)

    def step(self, position, eta, velocity_e, omega, chi_d, chi_d_dot, chi_d_ddot, dt: float,
             adapt_on: bool = True) -> np.ndarray:
        """The wrench B for the state (lambda, eta, lambda', omega^b) and the reference
        (chi_d, chi_d', chi_d''), then one adaptation step of dt."""
        phi, theta, psi = eta
        R = rot_be(phi, theta, psi)
        Psi = psi_matrix(phi, theta)
        Pinv = psi_inverse(phi, theta)
        omega = np.asarray(omega, float)
        v_b = R.T @ np.asarray(velocity_e, float)
        e = np.concatenate([np.asarray(position, float) - chi_d[:3],
                            [wrap_pi(a - b) for a, b in zip(eta, chi_d[3:])]])
        chi_dot = np.concatenate([velocity_e, Psi @ omega])
        e_dot = chi_dot - chi_d_dot
        inside = np.abs(e) < self.e_max
        e_dot = np.where(inside, e_dot, 0.0)                     # d/dt sat(e)
        e = np.clip(e, -self.e_max, self.e_max)
        r = chi_d_dot - self.k1 * e
        eta_dot = chi_dot[3:]
        lam_inv_r = np.concatenate([R.T @ r[:3], Pinv @ r[3:]])
        s = np.concatenate([v_b, omega]) - lam_inv_r                                   # (2.19)
        rd = chi_d_ddot - self.k1 * e_dot
        Z = np.concatenate([-cross3(omega, R.T @ r[:3]) + R.T @ rd[:3],
                            psi_inverse_dot(phi, theta, eta_dot[0], eta_dot[1]) @ r[3:] + Pinv @ rd[3:]])
        Y = regressor(Z, R, v_b, omega)
        h = float(np.sum((self.theta_max - self.theta_min) * np.sqrt((Y * Y).sum(0)))) + self.delta
        k_s2 = np.minimum(h * h / (4.0 * self.eps), self.k_s2_max)
        B = Y @ self.theta_hat - self.k2 * s - k_s2 * s                                 # (2.22), (2.24)
        if self.composite is not None:
            theta = self.composite.update(self.theta_hat, Y, Z, s, R, v_b, omega, dt, adapt_on)
            self.theta_hat = np.clip(theta, self.theta_min, self.theta_max)
        elif adapt_on:
            self.theta_hat = adapt(self.theta_hat, self.gamma, -(Y.T @ s), self.theta_min, self.theta_max, dt)
        self.s, self.B = s, B
        return B


def spiral_reference(t: float):
    """Seed 2.5: lambda_d = (sin 0.5t, cos 0.5t, 0.1t) m, eta_d = sin 0.5t rad on each axis;
    returns (chi_d, chi_d', chi_d'')."""
    s, c = math.sin(0.5 * t), math.cos(0.5 * t)
    chi = np.array([s, c, 0.1 * t, s, s, s])
    dchi = np.array([0.5 * c, -0.5 * s, 0.1, 0.5 * c, 0.5 * c, 0.5 * c])
    ddchi = np.array([-0.25 * s, -0.25 * c, 0.0, -0.25 * s, -0.25 * s, -0.25 * s])
    return chi, dchi, ddchi
