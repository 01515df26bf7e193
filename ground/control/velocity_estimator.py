"""The ground's position and velocity estimate: a Kalman filter on the mocap stream with the vehicle's
commanded force as its known input.

Model, per axis of {e} (the three axes share it), state x = [p, v, b]:

    p_dot = v,    v_dot = a_in + b + w_a,    b_dot = w_b,    z_k = p(t_k) + n_k

* a_in: the acceleration the ground commanded, as the position ARC models it (4.5), (4.20):
  a_in = Theta_H1 R F_p^b + G + R [Theta_H2, Theta_H3, Theta_H4]^T with R the measured
  attitude and F_p^b = [0, F_py, F_pz] the body force *as applied*: the force sent for the
  sample captured at t_j reaches the rotors ``input_delay`` later (mocap latency, radio,
  the firmware's tick, the actuator frame) and the rotors follow it with their first-order
  lag ``input_lag`` (the motors' time constant).  Over one interval a_in is the mean of its
  values at the two ends (the attitude moves within it);
* b: what that model misses (drag, wind, contact, thrust-curve and mass errors), a random
  walk of density ``bias_walk`` (m/s^2 per sqrt(s));
* w_a: white acceleration noise of density ``accel_noise`` ((m/s^2)/sqrt(Hz)): the fast part
  of the model error (attitude noise and lag, rotor thrust ripple);
* n_k: the mocap's position noise, std ``position_noise`` (m).

Discretised exactly over each interval dt (F = e^{A dt}, Q the integral of the noise), the
filter is the textbook one:

    predict:  x <- F x + G a_in,   P <- F P F^T + Q
              F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]],  G = [dt^2/2, dt, 0]
              Q = q_a [[dt^3/3, dt^2/2, 0], [dt^2/2, dt, 0], [0, 0, 0]]
                + q_b [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]
    update:   K = P H^T / (H P H^T + r),  x <- x + K (z - p),  P <- (I - K H) P,   H = [1, 0, 0]

with q_a = accel_noise^2, q_b = bias_walk^2, r = position_noise^2.  Its steady-state velocity
bandwidth is about (q_a / (r dt))^(1/4); the input carries the manoeuvre's acceleration, so
that bandwidth can sit well below an alpha-beta filter's without its lag (an alpha-beta
filter is this filter with a_in = 0, no b and fixed gains).  A missing sample is a longer
interval: the prediction runs on the input and the covariance grows.

b is not fed forward: the position ARC owns the disturbance (its Theta^_H2:4, (4.20)).  The filter's
model includes R Theta^_H2:4, so b is the part the ARC has not yet adapted to; fed forward as
-b / Theta^_H1 it cancels each change the adaptation makes (b moves by -d Theta^_H2:4 as Theta^_H2:4
moves), the ARC loses its integral action and only its soft sliding-mode gain holds the position
(docs/smoothness.md: on the pick-up the vehicle stood 0.1 m off its setpoint for 3 s).

A step in b (a payload caught, a contact) is a change the random walk takes seconds to follow: the
prediction then runs on a wrong input, the velocity estimate errs by tenths of m/s and the position
ARC's mass adaptation waits on it.  Each axis therefore keeps its own covariance and tests its
innovations nu = z - p_pred, the chi-square consistency test on the normalised innovation squared
nu^2 / (P_pp + r) (mean 1 for a consistent filter; Bar-Shalom, Li and Kirubarajan, *Estimation with
Applications to Tracking and Navigation*, 5.4 and 11.2): when its mean over the last
``innovation_window`` samples exceeds ``innovation_gate``, the axis's b is re-opened (P_bb +=
``bias_reopen``^2, the other entries kept, so P stays positive definite), the next samples find the
new b, and the test starts over on that axis.  ``bias_reopened`` counts it per axis.

The state starts at the first sample with v = b = 0 and P = diag(r, v0^2, b0^2)
(``INITIAL_SPEED_STD``, ``INITIAL_BIAS_STD``).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from params.physics import GRAVITY

INITIAL_SPEED_STD = 0.5     # m/s: the first sample says nothing of the speed
INITIAL_BIAS_STD = 2.0      # m/s^2: nor of the unmodelled acceleration


@dataclass(frozen=True)
class EstimatorParams:
    """The ``velocity_estimator`` section of a gains file (params/gain_schema.py), SI."""
    position_noise: float   # m
    accel_noise: float      # (m/s^2)/sqrt(Hz)
    bias_walk: float        # (m/s^2)/sqrt(s)
    input_delay: float      # s
    input_lag: float        # s
    innovation_window: int = 12       # samples: the innovation test's moving mean
    innovation_gate: float = math.inf  # that mean's threshold for re-opening b (1 for a consistent filter)
    bias_reopen: float = 0.0          # m/s^2: the std added to a re-opened b

    @classmethod
    def from_gains(cls, gains) -> "EstimatorParams":
        s = gains.velocity_estimator
        return cls(float(s.position_noise), float(s.accel_noise), float(s.bias_walk), float(s.input_delay),
                   float(s.input_lag), int(s.innovation_window), float(s.innovation_gate),
                   float(s.bias_reopen))


class AppliedForce:
    """The body force [F_py, F_pz] acting on the vehicle: the commands delayed by ``delay`` and
    lagged by ``lag`` (first order, exact for a command held between samples)."""

    def __init__(self, delay: float, lag: float):
        if not (delay >= 0.0 and lag >= 0.0):
            raise ValueError(f"need delay >= 0 and lag >= 0, got {delay}, {lag}")
        self.delay, self.lag = float(delay), float(lag)
        self._sent: deque[tuple[float, float, float]] = deque(maxlen=64)   # (t, F_py, F_pz)
        self._held = (0.0, 0.0)       # the command acting at the rotors' input
        self.force = (0.0, 0.0)       # the rotors' output
        self.t: float | None = None

    def command(self, t: float, f_py: float, f_pz: float) -> None:
        """The force sent in answer to the sample captured at ``t``."""
        if self.t is None:       # before the first command the rotors hold it (no start-up transient)
            self.force = self._held = (float(f_py), float(f_pz))
            self.t = t
        self._sent.append((t, float(f_py), float(f_pz)))

    def advance(self, t: float) -> tuple[float, float]:
        """The applied force at ``t`` (not before the last call's t)."""
        if self.t is None:
            return self.force
        sent, due = self._sent, t - self.delay
        while sent and sent[0][0] <= due:
            _, fy, fz = sent.popleft()
            self._step(_ + self.delay)
            self._held = (fy, fz)
        self._step(t)
        return self.force

    def _step(self, t: float) -> None:
        dt = t - self.t
        if dt <= 0.0:
            return
        k = 1.0 if self.lag <= 0.0 else 1.0 - math.exp(-dt / self.lag)
        (fy, fz), (hy, hz) = self.force, self._held
        self.force = (fy + k * (hy - fy), fz + k * (hz - fz))
        self.t = t


class VelocityKalman:
    """The filter of the module docstring; :meth:`update` once per mocap sample."""

    def __init__(self, p: EstimatorParams, gravity: float = GRAVITY):
        for name in ("position_noise", "accel_noise", "bias_walk"):
            if not getattr(p, name) > 0.0:
                raise ValueError(f"velocity estimator: {name} must be > 0, got {getattr(p, name)}")
        self.params = p
        self.r = p.position_noise ** 2
        self.q_a, self.q_b = p.accel_noise ** 2, p.bias_walk ** 2
        self.g = np.array([0.0, 0.0, -float(gravity)])
        self.force = AppliedForce(p.input_delay, p.input_lag)
        self._x: np.ndarray | None = None        # 3 states x 3 axes
        self._p = self._initial_covariance()       # one 3 x 3 per axis
        self._nis: deque[np.ndarray] = deque(maxlen=max(1, p.innovation_window))
        self.bias_reopened = [0, 0, 0]
        self._a_prev: np.ndarray | None = None
        self._discrete: dict[float, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self.t: float | None = None

    @property
    def x(self) -> np.ndarray | None:
        return None if self._x is None else self._x[0].copy()

    @property
    def v(self) -> np.ndarray:
        return np.zeros(3) if self._x is None else self._x[1].copy()

    @property
    def bias(self) -> np.ndarray:
        """The estimated unmodelled acceleration b (m/s^2, {e})."""
        return np.zeros(3) if self._x is None else self._x[2].copy()

    @property
    def velocity_std(self) -> np.ndarray:
        """sqrt(P_vv) per axis: the filter's own account of its velocity error (m/s)."""
        return np.sqrt(self._p[:, 1, 1])

    def _initial_covariance(self) -> np.ndarray:
        return np.tile(np.diag([self.r, INITIAL_SPEED_STD ** 2, INITIAL_BIAS_STD ** 2]), (3, 1, 1))

    def restart(self) -> None:
        """Forget the track (after a gap, ground/position_loop.py): the next sample starts it over at
        rest with the initial covariance and b at zero; the force history is kept."""
        self._x, self._a_prev, self.t = None, None, None
        self._p = self._initial_covariance()
        self._nis.clear()

    def command(self, t: float, f_py: float, f_pz: float) -> None:
        """The body force the ground sent for the sample captured at ``t`` (:class:`AppliedForce`)."""
        self.force.command(t, f_py, f_pz)

    def _model(self, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        d = self._discrete.get(dt)
        if d is None:
            if len(self._discrete) >= 8:
                del self._discrete[next(iter(self._discrete))]
            h = 0.5 * dt * dt
            f = np.array([[1.0, dt, h], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
            gv = np.array([h, dt, 0.0])
            d2, d3, d4, d5 = dt ** 2, dt ** 3, dt ** 4, dt ** 5
            q = (self.q_a * np.array([[d3 / 3, d2 / 2, 0.0], [d2 / 2, dt, 0.0], [0.0, 0.0, 0.0]])
                 + self.q_b * np.array([[d5 / 20, d4 / 8, d3 / 6], [d4 / 8, d3 / 3, d2 / 2], [d3 / 6, d2 / 2, dt]]))
            d = self._discrete[dt] = (f, gv, q)
        return d

    def accel_input(self, t: float, rot_be: np.ndarray, theta_hat_H) -> np.ndarray:
        """a_in at ``t`` (module docstring) for the measured R_b^e and the ARC's estimate Theta^_H."""
        f_py, f_pz = self.force.advance(t)
        th = theta_hat_H
        body = np.array([th[1], th[2] + th[0] * f_py, th[3] + th[0] * f_pz])
        return rot_be @ body + self.g

    def update(self, t: float, z, rot_be: np.ndarray, theta_hat_H) -> tuple[np.ndarray, np.ndarray]:
        """(position, velocity) after the sample z (m, {e}) captured at t with attitude rot_be.

        A sample not newer than the last one changes nothing (the last estimate is returned)."""
        z = np.asarray(z, dtype=float)
        if self._x is not None and self.t is not None and t <= self.t:
            return self._x[0].copy(), self._x[1].copy()
        a = self.accel_input(t, rot_be, theta_hat_H)
        if self._x is None:
            self._x = np.vstack([z, np.zeros(3), np.zeros(3)])
        else:
            f, gv, q = self._model(t - self.t)
            a_mean = a if self._a_prev is None else 0.5 * (a + self._a_prev)
            self._x = f @ self._x + np.outer(gv, a_mean)
            p = f @ self._p @ f.T + q                  # (axis, 3, 3)
            s = p[:, 0, 0] + self.r
            nu = z - self._x[0]
            k = p[:, :, 0] / s[:, None]                # (axis, state)
            self._x += k.T * nu
            self._p = p - k[:, :, None] * p[:, 0, None, :]
            self._test_innovations(nu * nu / s)
        # before the first command there is no applied force to average with
        self._a_prev, self.t = (a if self.force.t is not None else None), t
        return self._x[0].copy(), self._x[1].copy()

    def _test_innovations(self, nis: np.ndarray) -> None:
        """The module docstring's consistency test on this sample's normalised innovations (per axis)."""
        self._nis.append(nis)
        if len(self._nis) < self._nis.maxlen:
            return
        mean = np.mean(self._nis, axis=0)
        for axis in np.flatnonzero(mean > self.params.innovation_gate):
            self._p[axis, 2, 2] += self.params.bias_reopen ** 2
            self.bias_reopened[axis] += 1
            for sample in self._nis:
                sample[axis] = 0.0
