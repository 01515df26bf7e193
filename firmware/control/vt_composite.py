"""Composite adaptation of the vector-thrust ARC: the filtered torque prediction error, with the
gain of recursive least squares (Slotine & Li, composite adaptive control).

Why: the ARC's direct law Theta_hat' = -Gamma Y^T s moves Theta_hat only as far as the tracking
error s shows a mismatch, and on the spiral the inertia's share of the torque is 1.5-4e-3 N m RMS
against 0.12-0.19 N m of thrust torque (most of it holding the CoM offset against gravity).  Two
unmodelled torques of the same size as the inertia's bias any estimate drawn from that torque:

* the body drag at the CoM, -c v, which about O is r_g x (-c v) = S(v) d with d = c r_g
  (1e-3 N m RMS on vt3's spiral: the plant's torque residual against the regressor with the
  true Theta drops from 1.0e-3 to 1.6e-4 N m RMS when it is included);
* the rotors' lag: the torque applied is the realised one through the motors' first-order lag
  T_m (20 ms), while the gravity torque the thrust balances turns in {b} at the attitude's rate.

Both are modelled here; so the estimate takes the applied torque, not the commanded one, and a
drag term.  Filtered torque equation: with H(s) = lambda_f / (s + lambda_f) on both sides of the
torque rows of M nu' - N = tau_a + S(v) d, and M constant, H[M nu'] = M lambda_f (nu - H[nu]):

    W phi = tau_f,   W = [Y_a(lambda_f (nu - nu_f)) + H[Y_n(R, v, w)] | -H[S(v)]],   phi = [Theta; d]

(rows 4-6; Y_a(a) the regressor's part linear in the acceleration a, Y_n = regressor(0, R, v, w)
of firmware.control.vt_dynamics; tau_f = H[tau_a]).  No acceleration is differentiated from the
measurements.  lambda_f is low (1 rad/s, the spiral's content is at 0.5 rad/s): the filtered
acceleration carries the rate noise times lambda_f, which in the regressor biases least squares
towards zero (errors in variables: 20 % low at lambda_f 10, 40 % at 20, on vt3's noisy spiral).

The law, per cycle of dt, with the prediction error eps = W phi_hat - tau_f:

    P <- P - P W^T (I / (rho dt) + W P W^T)^-1 W P                 (least squares, no forgetting:
    phi_hat <- phi_hat - P ([Y^T s; 0] dt + W^T rho dt eps)          the parameters are constant)

P starts at diag(Gamma, p_d): until data accrue it is the ARC's gradient law.  The mass is not
in the torque rows, so its gain stays Gamma_m and its estimate the direct law's.  The filters
restart whenever the adaptation comes on (:meth:`restart`), so nothing from the ground or a
saturated stretch enters them, and the prediction error counts after ``hold_s`` (3 / lambda_f)
of adaptation: the transient after a start or a saturation (the tilt servos at their slew
limit, where the lag model does not hold) has left the filters by then.  Pure math (numpy).
"""
from __future__ import annotations

import math

import numpy as np

from firmware.control.vt_dynamics import N_THETA, inertia_columns, regressor, skew

_ZERO6 = np.zeros(6)


def torque_acceleration_rows(a) -> np.ndarray:
    """Rows 4-6 of Y_a(a) (3 x 10), the regressor's part linear in the acceleration a = [a_v; a_w]
    (M a's torque rows: S(m r_g) a_v + I a_w = [0 | -S(a_v) | L(a_w)] Theta)."""
    out = np.zeros((3, N_THETA))
    out[:, 1:4] = -skew(a[:3])
    out[:, 4:] = inertia_columns(a[3:])
    return out


class TorquePredictionError:
    """The composite law's estimator state (see the module docstring)."""

    def __init__(self, gamma, drag_gain: float, filter_rate: float, weight: float, lag_s: float,
                 period: float, hold_s: float | None = None):
        if not (filter_rate > 0.0 and weight > 0.0 and lag_s >= 0.0 and period > 0.0 and drag_gain > 0.0):
            raise ValueError("need filter_rate, weight, drag_gain, period > 0 and lag_s >= 0")
        self.filter_rate, self.weight = float(filter_rate), float(weight)
        self.k_filter = 1.0 - math.exp(-filter_rate * period)
        self.a_lag = math.exp(-period / lag_s) if lag_s > 0.0 else 0.0
        self.P = np.diag(np.concatenate([np.asarray(gamma, float), np.full(3, float(drag_gain))]))
        self.drag = np.zeros(3)           # d_hat = c r_g, N s
        self.tau_applied = np.zeros(3)    # the lag model's applied thrust torque, N m
        self.hold_s = 3.0 / filter_rate if hold_s is None else float(hold_s)
        self._on_for = 0.0
        self.restart(np.zeros(3), np.zeros(3))
        self._adapting = False
        self.eps = np.zeros(3)

    def realised(self, wrench) -> None:
        """The wrench the allocation realised this cycle: the lag model advances over the cycle."""
        self.tau_applied = self.a_lag * self.tau_applied + (1.0 - self.a_lag) * np.asarray(wrench[3:], float)

    def restart(self, v_b, omega) -> None:
        """Start the filters afresh at this state: H[nu] at nu (the identity H[M nu'] = M lambda_f (nu - H[nu])
        then holds from now on with no initial term), every other filtered quantity at zero, as an LTI
        filter started at rest sees both sides of the torque equation.  Nothing from before counts."""
        self._nu_f = np.concatenate([v_b, omega]).astype(float)
        self._yn_f = np.zeros((3, N_THETA))
        self._sv_f = np.zeros((3, 3))
        self._tau_f = np.zeros(3)

    def regression(self, R, v_b, omega, yn=None) -> tuple[np.ndarray, np.ndarray]:
        """Advance the filters with this cycle's state: (W (3 x 13), tau_f), W phi = tau_f;
        ``yn`` the torque rows of Y_n(R, v_b, omega) if the caller has them."""
        k = self.k_filter
        nu = np.concatenate([v_b, omega])
        if yn is None:
            yn = regressor(_ZERO6, R, v_b, omega)[3:]
        self._nu_f += k * (nu - self._nu_f)
        self._yn_f += k * (yn - self._yn_f)
        self._sv_f += k * (skew(v_b) - self._sv_f)
        self._tau_f += k * (self.tau_applied - self._tau_f)
        ya = torque_acceleration_rows(self.filter_rate * (nu - self._nu_f))
        return np.hstack([ya + self._yn_f, -self._sv_f]), self._tau_f

    def update(self, theta_hat, Y, accel, s, R, v_b, omega, dt: float, adapt_on: bool) -> np.ndarray:
        """Theta_hat after one cycle of the composite law, for the ARC's Y = regressor(accel, R, v_b, omega)
        and s (unchanged while not ``adapt_on``; the filters restart when it comes on: what the
        vehicle did on the ground or saturated does not count)."""
        if not adapt_on:
            self._adapting = False
            return theta_hat
        if not self._adapting:
            self.restart(v_b, omega)
            self._adapting, self._on_for = True, 0.0
        W, tau_f = self.regression(R, v_b, omega, Y[3:] - torque_acceleration_rows(accel))
        phi = np.concatenate([theta_hat, self.drag])
        self._on_for += dt
        if self._on_for < self.hold_s:
            phi = phi - self.P[:, :N_THETA] @ (Y.T @ s) * dt
            self.drag = phi[N_THETA:]
            return phi[:N_THETA]
        PW = self.P @ W.T
        S = np.eye(3) / (self.weight * dt) + W @ PW                # positive definite: I / (rho dt) > 0
        P = self.P - PW @ np.linalg.solve(S, PW.T)
        eps = W @ phi - tau_f
        phi = phi - P @ (np.concatenate([Y.T @ s, np.zeros(3)]) * dt + W.T @ eps * (self.weight * dt))
        if not (np.all(np.isfinite(phi)) and np.all(np.isfinite(P))):
            self._adapting = False    # a non-finite sample changes nothing; the filters restart next cycle
            return theta_hat
        self.P, self.eps, self.drag = 0.5 * (P + P.T), eps, phi[N_THETA:]
        return phi[:N_THETA]
