"""The quadcopter's actuator outputs: four ESCs on a Pololu Mini Maestro, channels 0..3 for rotors 1..4.

The H-quad's channel map (firmware/outputs.py) without its tilt servos: the quad's rotors are fixed
(params/quad_schema.py), so the frame carries only the four ESC pulses, by the inverse of the
vehicle file's static thrust curve.  SITL's board (sitl/devices/actuator_board.py) reads the same
channels; its servo channels are then never set and hold the fixed mounts.
"""
from __future__ import annotations

import struct

from params import Tree

from .hal.maestro import frame_length, set_multiple_targets
from .outputs import EscCurve, MaestroActuators

ROTORS = 4


class QuadMaestroActuators(MaestroActuators):
    """F1..F4 to one Set Multiple Targets frame a cycle (MaestroActuators' packing and pulse record)."""

    def __init__(self, port, vehicle: Tree):
        self.port, self.v = port, vehicle
        self.n_channels = ROTORS
        self.frame_bytes = frame_length(ROTORS)
        self._esc = EscCurve(vehicle)
        esc = vehicle.rotors.esc
        self._lo_us, self._hi_us = float(esc.pwm_min) * 1e6, float(esc.pwm_max) * 1e6
        set_multiple_targets(0, [self._lo_us] * ROTORS, self._lo_us, self._hi_us)   # block and range valid
        self._frame_struct = struct.Struct(f"<3B{ROTORS}H")
        self._last: list[float] = []

    def write(self, thrusts, arm_angles=(), manipulator_angle=None, *_) -> int:
        """F1..F4 (N); this vehicle has no tilt servos, manipulator or spindle."""
        esc = self._esc.pulse_us
        self._last = [esc(f) for f in thrusts]
        return self.port.write(self._frame(self._last))
