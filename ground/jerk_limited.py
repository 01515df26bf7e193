"""A reference that moves to its target with its rate, acceleration and jerk bounded (per axis).

The vector-thrust vehicle's onboard ARC gets its reference at 20 Hz and extrapolates it between
messages at constant acceleration (firmware/vt_uplink.py ``VtReference.at``), 50 ms and the radio's
latency beyond each sample.  That is exact for a reference whose acceleration is continuous and
slowly varying; it is not for a rate-clipped second-order filter, whose acceleration jumps (at the
start, at the clip), and whose backward-difference acceleration is extrapolated forward: the
reference the ARC flew then had 0.3-0.4 rad/s steps of rate every message at the start of a 90 deg
yaw turn, enough to drive vt3's servo-slew-limited yaw into a growing limit cycle (docs/vector_thrust.md).

Here the reference is the state (x, x', x'') of a triple integrator driven by a bounded jerk:

    v_cmd = sign(e) min(rate_max, k_p |e|, sqrt(acc_max |e|))      e = target - x
    a_cmd = clip(k_v (v_cmd - x'), +-acc_max)
    x'''  = clip(k_a (a_cmd - x''), +-jerk_max)

integrated exactly over sub-steps of at most ``SUBSTEP_S``.  x'' is the true acceleration of the
reference at the sample (not a difference over the last step), and between samples it changes by
at most jerk_max dt, so the firmware's extrapolation errs by at most jerk_max T^2 / 2 in rate and
jerk_max T^3 / 6 in angle over T.  The braking rate sqrt(acc_max |e|) (half the deceleration
available: the rest covers the jerk-limited turn-round of x'') and the default gains, whose linear part
has its poles at -18.3, -8.6 and -3.0 rad/s (real: no overshoot), stop steps of 0.05 to 3 rad within
0.01 deg of the target (k_p 3 overshot a 0.5 rad step by 2.2 deg).
"""
from __future__ import annotations

import numpy as np

SUBSTEP_S = 0.002


class JerkLimited:
    """x, x', x'' (arrays of one length) tracking a target within rate, acceleration and jerk bounds."""

    def __init__(self, n: int, rate_max: float, acc_max: float, jerk_max: float,
                 k_p: float = 2.0, k_v: float = 8.0, k_a: float = 30.0):
        if min(rate_max, acc_max, jerk_max, k_p, k_v, k_a) <= 0.0:
            raise ValueError("rate, acceleration and jerk bounds and the gains must be > 0")
        self.rate_max, self.acc_max, self.jerk_max = float(rate_max), float(acc_max), float(jerk_max)
        self.k_p, self.k_v, self.k_a = float(k_p), float(k_v), float(k_a)
        self.x, self.rate, self.acc = np.zeros(n), np.zeros(n), np.zeros(n)

    def reset(self, x) -> None:
        """At rest at ``x``."""
        self.x = np.array(x, dtype=float)
        self.rate, self.acc = np.zeros_like(self.x), np.zeros_like(self.x)

    def step(self, target, dt: float) -> None:
        """Advance ``dt`` s toward ``target`` (held over the step)."""
        target = np.asarray(target, dtype=float)
        n = max(1, int(np.ceil(dt / SUBSTEP_S - 1e-9)))
        h = dt / n
        for _ in range(n):
            e = target - self.x
            speed = np.minimum(np.minimum(self.k_p * np.abs(e), np.sqrt(self.acc_max * np.abs(e))), self.rate_max)
            a_cmd = np.clip(self.k_v * (np.sign(e) * speed - self.rate), -self.acc_max, self.acc_max)
            jerk = np.clip(self.k_a * (a_cmd - self.acc), -self.jerk_max, self.jerk_max)
            self.x = self.x + self.rate * h + 0.5 * self.acc * h * h + jerk * h ** 3 / 6.0
            self.rate = self.rate + self.acc * h + 0.5 * jerk * h * h
            self.acc = self.acc + jerk * h
