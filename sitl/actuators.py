"""Actuator dynamics of the plant: rotors (first-order motor) and position servos.

Both advance by exact discretisations over one physics step, so their
response does not depend on the physics rate.  ``ideal`` models (replay
--ideal) make the command act at once.
"""
from __future__ import annotations

import math


class Rotors:
    """``count`` rotors (four by default): F_dot = (F_cmd - F) / T_m, thrust clamped to [F_min, F_max]."""

    def __init__(self, time_constant: float, thrust_min: float, thrust_max: float, ideal: bool = False,
                 count: int = 4):
        self.time_constant = time_constant
        self.thrust_min, self.thrust_max = thrust_min, thrust_max
        self.ideal = ideal or time_constant <= 0.0
        self.count = count
        self.command = [0.0] * count
        self.thrust = [0.0] * count
        self._decay: tuple[float, float] | None = None  # (dt, 1 - e^(-dt/T)) cached

    def set_command(self, thrusts) -> None:
        lo, hi = self.thrust_min, self.thrust_max
        self.command = [min(hi, max(lo, float(f))) for f in thrusts]
        if self.ideal:
            self.thrust = list(self.command)

    def step(self, dt: float) -> list[float]:
        if self.ideal:
            self.thrust = list(self.command)
        else:
            if self._decay is None or self._decay[0] != dt:
                self._decay = (dt, 1.0 - math.exp(-dt / self.time_constant))
            k = self._decay[1]
            self.thrust[:] = [f + (c - f) * k for f, c in zip(self.thrust, self.command)]
        return self.thrust


class Servo:
    """A position servo: range limit, first-order lag T_s, slew-rate limit.

    The rate is (clamp(cmd) - angle) / T_s limited to +-slew; with T_s = 0 the
    servo moves at its slew rate until it reaches the command.
    """

    def __init__(self, angle_min: float, angle_max: float, slew_rate: float,
                 time_constant: float, ideal: bool = False, angle: float = 0.0):
        self.angle_min, self.angle_max = angle_min, angle_max
        self.slew_rate, self.time_constant = slew_rate, time_constant
        self.ideal = ideal
        self.command = self.angle = float(angle)
        self.rate = 0.0

    def set_command(self, angle: float) -> None:
        self.command = min(self.angle_max, max(self.angle_min, float(angle)))
        if self.ideal:
            self.angle = self.command

    def step(self, dt: float) -> float:
        if self.ideal or (self.angle == self.command and self.rate == 0.0):
            self.rate, self.angle = 0.0, self.command
            return self.angle
        err = self.command - self.angle
        if abs(err) < 1e-9:  # settled: snap, so the plant can skip re-driving a resting joint
            self.rate, self.angle = 0.0, self.command
            return self.angle
        if self.time_constant > 0.0:
            # the lag's exact step is err (1 - e^(-dt/T)): it never overshoots within a step
            rate = err * (1.0 - math.exp(-dt / self.time_constant)) / dt
        else:
            rate = err / dt
        rate = max(-self.slew_rate, min(self.slew_rate, rate))
        self.rate = rate
        self.angle += rate * dt
        return self.angle
