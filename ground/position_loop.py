"""One cycle of the ground's 120 Hz position loop, as pure math: mocap sample in, vehicle setpoint out.

    mocap pose  ->  velocity (control/velocity_estimator.py: a Kalman filter with the commanded
                   force as its input; the model-free alpha-beta filter below where no model is given)
                ->  position ARC (4.19)-(4.26): mu
    mu, phi_d, psi_d  ->  connection method 1 (corrected (4.27)): F_py, F_pz, theta_r
    theta_r  ->  pitch filter (4.28): theta_d and the means of its derivatives over the interval
    -> setpoint: F_py, F_pz, eta_d = [phi_d, theta_d, psi_d] and its derivatives, mocap yaw

A force override replaces the Y^e component of mu by the operator's command
(the human-guided drilling of 4.5.3: after contact the force along Y^e is
commanded, not synthesised by the position law); a thrust override replaces mu
altogether (chapter 5: the selective impedance law's F_p^e, ground/work/contact.py).

After a gap between samples longer than ``GAP_S`` (a stall of the ground -- SIGSTOP, a swap
storm -- or a mocap dropout) the loop restarts from the present state instead of integrating
across the gap: the velocity filter starts over at the new sample (velocity 0), the pitch filter
rests at the new theta_r, and the adaptation and the filters take one nominal period as their dt
(the ARC's estimates, valid parameters of the vehicle, are kept).  Between ordinary samples the
adaptation's dt is clamped to ``DT_MAX`` (three periods: a lost frame or two).  Without this, a
2 s stall fed dt = 2 s to the alpha-beta filter and the adaptation: F_pz = 173.6 N came out.

While the ARC flies the vehicle (no override), the loop low-passes (HOLD_TAU) what it commands
beyond the trajectory's acceleration, <mu - m^ lambda_d''>: :meth:`PositionLoop.hold_disturbance`
turns it into the lumped force the hold actually met, F_Delta^e = -<mu - m^ lambda_d''> - F_g(m^).
The ARC's own estimate R Theta^_H2:4 / Theta^_H1 adapts slowly (Gamma_H) and its robust feedback
carries the rest as a position error: in drill-vision the estimate was 0.04 N off the force the
hold needed, which the ARC's stiff feedback held at 0.8 mm but the selective impedance law's
K_x = 30 N/m, engaged with that estimate, left as a 1.3 mm offset of the hole (docs/vision.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware.frames import euler_from_rot, rot_from_quat, wrap_pi

from params.physics import GRAVITY

from .control.pitch_filter import PitchFilter
from .control.position_arc import PositionArc
from .control.thrust_split import split_thrust
from .control.velocity_estimator import VelocityKalman
from .trajectories import Setpoint


PERIOD_S = 1.0 / 120.0  # the nominal mocap period
GAP_S = 0.25            # s between samples beyond which the loop restarts from the present state
DT_MAX = 3 * PERIOD_S   # the adaptation's longest step between ordinary samples
PITCH_RATE_MAX = 2.0    # rad/s, clamp of theta_d_dot sent to the vehicle
PITCH_ACCEL_MAX = 4.0   # rad/s^2, clamp of theta_d_ddot (the experiments' references stay below 1)
HOLD_TAU = 1.0          # s, the low-pass of the ARC's command for hold_disturbance


class AlphaBeta:
    """Position and velocity from noisy position samples (alpha-beta tracker, per axis).

    The defaults (alpha 0.5, beta 0.2 at 120 Hz) were chosen in SITL hover (0.2 mm mocap
    jitter): z held within +-6 mm and pitch jitter 0.5 deg std.  Smoother gains (0.35,
    0.07) halve the pitch jitter, which the velocity noise causes through the pitch
    reference and the 100 rad/s filter (4.28), but their lag makes z oscillate by +-6 cm.
    """

    def __init__(self, alpha: float = 0.5, beta: float = 0.2):
        self.alpha, self.beta = alpha, beta
        self._x: tuple[float, float, float] | None = None
        self._v = (0.0, 0.0, 0.0)
        self.t: float | None = None

    @property
    def x(self) -> np.ndarray | None:
        return None if self._x is None else np.array(self._x)

    @property
    def v(self) -> np.ndarray:
        return np.array(self._v)

    def restart(self) -> None:
        """Forget the track: the next sample starts it over, at rest."""
        self._x, self._v, self.t = None, (0.0, 0.0, 0.0), None

    def command(self, t: float, f_py: float, f_pz: float) -> None:
        """Model-free: the commanded force is not used (the estimator interface of PositionLoop)."""

    def update(self, t: float, z, rot_be=None, theta_hat_H=None) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) after the sample z taken at t; per axis on floats (the attitude and
        the ARC's estimate, which a model-based estimator takes, are not used)."""
        z = z.tolist() if isinstance(z, np.ndarray) else [float(c) for c in z]
        if self._x is None or self.t is None or t <= self.t:
            self._x, self.t = tuple(z), t
            return np.array(self._x), np.array(self._v)
        dt = t - self.t
        alpha, gain = self.alpha, self.beta / dt
        x, v = [], []
        for xi, vi, zi in zip(self._x, self._v, z):
            pred = xi + vi * dt
            r = zi - pred
            x.append(pred + alpha * r)
            v.append(vi + gain * r)
        self._x, self._v, self.t = tuple(x), tuple(v), t
        return np.array(x), np.array(v)


@dataclass(frozen=True)
class VehicleSetpoint:
    """What the ground sends the vehicle for one cycle (SI, seed frames)."""
    t: float               # the mocap capture time this answers
    f_py: float
    f_pz: float
    eta_d: np.ndarray
    eta_d_dot: np.ndarray
    eta_d_ddot: np.ndarray
    yaw_mocap: float
    mu: np.ndarray
    theta_r: float
    downward: bool


class PositionLoop:
    """Owns the position ARC, the pitch filter and the velocity estimator of one vehicle.

    ``velocity``: ``update(t, z, R_b^e, Theta^_H) -> (position, velocity)`` per mocap sample and
    ``command(t, F_py, F_pz)`` with the force sent for it, ``restart()`` after a gap (a VelocityKalman;
    default AlphaBeta)."""

    def __init__(self, arc: PositionArc, pitch: PitchFilter, velocity: "VelocityKalman | AlphaBeta | None" = None):
        self.arc, self.pitch = arc, pitch
        self.velocity = velocity or AlphaBeta()
        self.t_last: float | None = None
        self.restarts = 0            # gaps after which the loop restarted from the present state
        self.last_output = None
        self.position = np.zeros(3)
        self.vel = np.zeros(3)
        self.eta = np.zeros(3)
        self._hold: np.ndarray | None = None   # <mu - m^ lambda_d''> while the ARC flies (module docstring)

    def hold_disturbance(self, mass: float) -> np.ndarray | None:
        """F_Delta^e the ARC's hold met, -<mu - m^ lambda_d''> - F_g(m^) with F_g = [0, 0, -m g] (module
        docstring); None unless the ARC has flown the vehicle since the last override or restart."""
        if self._hold is None:
            return None
        return -self._hold + np.array([0.0, 0.0, float(mass) * GRAVITY])

    def step(self, t: float, position: np.ndarray, quat: np.ndarray, sp: Setpoint,
             adapt_on: bool = True, push: tuple[np.ndarray, float] | None = None,
             thrust: np.ndarray | None = None) -> VehicleSetpoint:
        """The setpoint for the mocap sample (t, position, quat) and the trajectory setpoint ``sp``.

        ``push`` = (d, F): along the unit vector d of {e} the virtual force is F instead of the
        position law's (the drilling force of 4.5.3): mu <- mu + (F - mu.d) d.  ``thrust``: mu itself
        (N, {e}) from another law; the ARC is still evaluated against ``sp`` (its output is logged)."""
        gap = self.t_last is not None and t - self.t_last > GAP_S
        if self.t_last is None or t <= self.t_last or gap:
            dt = PERIOD_S
        else:
            dt = min(t - self.t_last, DT_MAX)
        self.t_last = t
        if gap:
            self.velocity.restart()
            self.restarts += 1
        r = rot_from_quat(quat)
        pos, vel = self.velocity.update(t, position, r, self.arc.theta_hat)
        self.position, self.vel, self.eta = pos, vel, euler_from_rot(r)
        out = self.arc.step(pos, vel, r, sp.pos, sp.vel, sp.acc, dt, adapt_on=adapt_on)
        self.last_output = out
        if thrust is None and push is None and not gap:
            held = out.mu - self.arc.mass_estimate * np.asarray(sp.acc, dtype=float)
            a = 1.0 - float(np.exp(-dt / HOLD_TAU))
            self._hold = held if self._hold is None else self._hold + a * (held - self._hold)
        else:
            self._hold = None
        mu = np.array(out.mu if thrust is None else thrust, dtype=float)   # a copy: push edits it
        if push is not None:
            d, force = push
            mu += (force - float(mu @ d)) * d
        phi_d, psi_d = float(sp.roll[0]), float(sp.yaw[0])
        split = split_thrust(mu, phi_d, psi_d)
        if gap:
            self.pitch.reset(split.theta_r)
        self.velocity.command(t, split.f_py, split.f_pz)
        theta_d, theta_d_dot, theta_d_ddot = self.pitch.step_held(split.theta_r, dt)
        # the filter passes the pitch reference's noise (from the velocity estimate) into its
        # derivatives amplified by omega_n^2; no trajectory here needs more than these
        theta_d_dot = max(-PITCH_RATE_MAX, min(PITCH_RATE_MAX, theta_d_dot))
        theta_d_ddot = max(-PITCH_ACCEL_MAX, min(PITCH_ACCEL_MAX, theta_d_ddot))
        return VehicleSetpoint(
            t=t, f_py=split.f_py, f_pz=split.f_pz,
            eta_d=np.array([phi_d, theta_d, psi_d]),
            eta_d_dot=np.array([sp.roll[1], theta_d_dot, sp.yaw[1]]),
            eta_d_ddot=np.array([sp.roll[2], theta_d_ddot, sp.yaw[2]]),
            yaw_mocap=float(wrap_pi(self.eta[2])), mu=mu, theta_r=split.theta_r, downward=split.downward)
