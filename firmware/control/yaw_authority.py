"""The yaw torque a vector-thrust vehicle's servos can follow: the cap on the ARC's tau_z.

A vector-thrust vehicle makes yaw torque by tilting its rotors sideways.  Every rotor tilted by
theta along its arm's tangent, at a total thrust F, gives

    tau_z = F l tan(theta)

(the thrust vectors' tangential parts sum to F tan(theta) at the arm length l, whatever the
number of arms n).  The ARC's yaw loop about O, Izz psi'' = -(k2 + k_s2)(psi' + k1 psi) of
(2.19)-(2.25), has the natural frequency

    omega_n = sqrt(k1 (k2 + k_s2_max) / Izz)

with the robust gain at its cap, the stiffest the loop gets.  A tilt swinging at omega_n with
amplitude theta needs the servo rate theta omega_n.  Past the servo's slew rate the tilt lags more
and more, and the loop goes into a limit cycle.  Measured in the deterministic rig of
tests/test_vt_failsafe.py: a 2 rad/s yaw-rate kick in hover left vt3 in a +-9 deg, 2.5 Hz yaw
oscillation, with tau_z up to 3.8 N m, the tilts at the 80 deg cone and the total thrust swinging
2.5-8.4 N about its 5.0 N hover.  After a touch-down in the failsafe the same cycle hopped the
vehicle and ended in a KILL.  So tau_z is capped where the slew stops being linear:

    tau_z_max = |F| l tan(slew / omega_n)

with |F| the thrust the ARC asks for in the same cycle.  On the ground, at low thrust, the same
torque needs more tilt, so the cap falls with the thrust.  The tilt is kept inside the cone of the
thrust vectors.  In the hover the cap is 0.41 N m for vt3 and 0.72 N m for vt6.  In the rig, fixed
caps of 0.3-0.7 N m damp kicks of 2-6 rad/s, and 1.0 N m still limit-cycles.  The spiral of 2.5
needs about 0.01 N m, so the cap never binds in it.
"""
from __future__ import annotations

import math

from params.vt_schema import inertia_origin_matrix


def yaw_torque_per_thrust(vehicle, k1_yaw: float, k2_yaw: float, k_s2_max_yaw: float) -> float:
    """l tan(min(slew / omega_n, cone)) (m): tau_z_max per newton of thrust (module docstring).  Taken from
    the vehicle file: the arm length, the servo slew (rad/s), the cone (rad) and Izz about O; from the
    ARC: its yaw gains."""
    izz = inertia_origin_matrix(vehicle)[2, 2]
    omega_n = math.sqrt(k1_yaw * (k2_yaw + k_s2_max_yaw) / izz)
    tilt = min(float(vehicle.tilt.servo.slew_rate) / omega_n, float(vehicle.tilt.cone))
    return float(vehicle.geometry.arm_length) * math.tan(tilt)
