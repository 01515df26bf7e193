"""Scenario ``idle`` for a vector-thrust vehicle: a GCS flies it as it flies the H-quad, and commands all three angles.

The endpoint, the backend and the guidance are the H-quad's (ground/interactive.py,
ground/gcs/stack_backend.py, ground/guidance.py: arm, take-off, HOLD, offboard position, land,
parameters) with what a fully actuated vehicle adds:

* :class:`VtStackBackend.set_attitude`: SET_ATTITUDE_TARGET in OFFBOARD (ground/gcs/offboard.py) sets
  roll, pitch and yaw (FRD in NED at the endpoint, the seed's frames here), each within ``tilt_max``
  (60 deg, as the H-quad's roll); from then on the attitude is the client's, and the yaw of its
  position setpoints is ignored, until HOLD (the attitude reached is held), landing or disarming (level);
* :class:`AttitudeFilter`: the attitude reference moves to its target with its rate (1 rad/s),
  acceleration (2 rad/s^2) and jerk (10 rad/s^3) bounded (ground/jerk_limited.py), so that the onboard
  ARC gets eta_d with its true first two derivatives, which it extrapolates between the 20 Hz
  references (the H-quad's roll ramp reports a zero rate);
* :meth:`VtInteractive.reference`: the 6-DOF reference = the guidance's position, velocity and
  acceleration and this filter's attitude.
"""
from __future__ import annotations

import math

import numpy as np

from firmware.frames import euler_flip_yz, wrap_pi

from .gcs import GcsListen
from .gcs.stack_backend import StackBackend
from .guidance import Guidance, Phase
from .interactive import Interactive
from .jerk_limited import JerkLimited
from .trajectories import Setpoint
from .vt_reference import Reference6

TILT_MAX = math.radians(60.0)
RATE_MAX = 1.0          # rad/s per axis
ACC_MAX = 2.0           # rad/s^2: 0.033 N m of vt3's yaw inertia, a small part of its torque authority
JERK_MAX = 10.0         # rad/s^3: over 77 ms (a 20 Hz reference 27 ms late) the firmware's extrapolation errs < 0.03 rad/s


class AttitudeFilter(JerkLimited):
    """eta_d, eta_d', eta_d'' moving to a target attitude with rate, acceleration and jerk bounded per axis
    (ground/jerk_limited.py), the yaw target taken the short way round."""

    def __init__(self, rate_max: float = RATE_MAX, acc_max: float = ACC_MAX, jerk_max: float = JERK_MAX):
        super().__init__(3, rate_max, acc_max, jerk_max)

    @property
    def eta(self) -> np.ndarray:
        return self.x

    def step(self, target, dt: float) -> None:
        target = np.array(target, dtype=float)
        target[2] = self.x[2] + wrap_pi(target[2] - self.x[2])
        super().step(target, dt)


class VtGuidance(Guidance):
    """The H-quad's guidance with a pitch and a commanded attitude (see the module docstring)."""

    def __init__(self, z_ground: float, tilt_max: float = TILT_MAX, **kw):
        super().__init__(z_ground, roll_max=tilt_max, **kw)
        self.pitch_target = 0.0
        self.attitude = AttitudeFilter()
        self.attitude_held = False          # SET_ATTITUDE_TARGET owns the attitude
        self._t_attitude: float | None = None

    def reset(self, position, yaw: float) -> None:
        super().reset(position, yaw)
        self.attitude.reset([0.0, 0.0, yaw])

    def set_attitude(self, roll: float, pitch: float, yaw: float) -> tuple[bool, str]:
        if not all(math.isfinite(x) for x in (roll, pitch, yaw)):
            return False, "attitude target not finite"
        tilt = max(abs(roll), abs(pitch))
        if tilt > self.roll_max:
            return False, (f"attitude {math.degrees(roll):.0f}/{math.degrees(pitch):.0f} deg beyond the vehicle's "
                           f"{math.degrees(self.roll_max):.0f} deg")
        self.roll_target, self.pitch_target, self.target_yaw = float(roll), float(pitch), float(yaw)
        self.attitude_held = True
        return True, ""

    def offboard(self, target, yaw: float | None) -> tuple[bool, str]:
        return super().offboard(target, None if self.attitude_held else yaw)

    def hold(self) -> tuple[bool, str]:
        ok, reason = super().hold()
        if ok:                              # the pose reached is held: position and attitude
            self.roll_target, self.pitch_target, self.target_yaw = (float(x) for x in self.attitude.eta)
        return ok, reason

    def land(self) -> tuple[bool, str]:
        ok, reason = super().land()
        if ok:
            self.pitch_target, self.attitude_held = 0.0, False
        return ok, reason

    def disarmed(self) -> None:
        super().disarmed()
        self.pitch_target, self.attitude_held = 0.0, False

    def step_attitude(self, t: float, eta_measured) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """eta_d, eta_d', eta_d'' at time t: on the ground level at the measured yaw, else the filter's."""
        dt = 0.0 if self._t_attitude is None else max(0.0, min(0.1, t - self._t_attitude))
        self._t_attitude = t
        if self.phase == Phase.ON_GROUND:
            self.attitude.reset([0.0, 0.0, float(eta_measured[2])])
        else:
            self.attitude.step([self.roll_target, self.pitch_target, self.target_yaw], dt)
        a = self.attitude
        return a.eta.copy(), a.rate.copy(), a.acc.copy()


class VtStackBackend(StackBackend):
    """The H-quad's backend with the whole attitude commandable (the endpoint's SET_ATTITUDE_TARGET)."""

    def set_attitude(self, roll: float, pitch: float, yaw: float) -> tuple[bool, str]:
        """Roll, pitch, yaw of the FRD body in NED (MAVLink's), as the seed's ZYX angles of R_b^e."""
        phi, theta, psi = euler_flip_yz((roll, pitch, yaw))
        return self.g.set_attitude(float(phi), float(theta), float(psi))


class VtInteractive(Interactive):
    """Scenario ``idle`` for a vector-thrust vehicle (no manipulator)."""

    guidance_class = VtGuidance
    backend_class = VtStackBackend

    def __init__(self, link, z_ground: float, gcs: GcsListen = GcsListen()):
        super().__init__(link, z_ground, gcs, manipulator=None)

    def reference(self, t: float, sp: Setpoint, eta_measured) -> Reference6:
        """The 6-DOF reference of this cycle: the guidance's position ``sp`` and the attitude filter."""
        eta, rate, acc = self.guidance.step_attitude(t, eta_measured)
        return Reference6(np.concatenate([sp.pos, eta]), np.concatenate([sp.vel, rate]),
                          np.concatenate([sp.acc, acc]))
