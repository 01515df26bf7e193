"""The ground's end of a vector-thrust vehicle's radio: its mocap state and 6-DOF reference out, its ARC's estimates in.

:class:`VtVehicleLink` is the H-quad's :class:`ground.vehicle_link.VehicleLink` (heartbeat,
TIMESYNC, commands, parameters, telemetry into ``view``) with this family's two uplink
messages (params/mavlink/arcflight.xml, scales in firmware/vt_uplink.py, the budget in
docs/radio.md) instead of the tilt-rotor setpoint:

* ARCFLIGHT_VT_STATE, every ground cycle (120 Hz): the mocap sample's position and velocity in
  {e}, its yaw, flag ADAPT while airborne;
* ARCFLIGHT_VT_REFERENCE, every ``REFERENCE_EVERY``-th cycle (20 Hz): chi_d, chi_d', chi_d''.

Both carry their sample time on the vehicle's clock (the TIMESYNC offset applied, as the
tilt setpoint's).  A value beyond its int16 range is clamped and the message flagged
SATURATED, which the firmware refuses (a vehicle outside +-6.55 m of the mocap origin holds the
last good state until the uplink failsafe).  The firmware's DEBUG_FLOAT_ARRAY "THETA_L" is read
as Theta_hat (10) and B (6) into :attr:`theta_hat` and :attr:`wrench`.
"""
from __future__ import annotations

import math

import numpy as np

from firmware import vt_uplink as vt

from .vehicle_link import VEHICLE_SYSID, VehicleLink, _name

_I16 = 32767
REFERENCE_EVERY = 6        # ground cycles per reference message: 120 / 6 = 20 Hz


def _counts(values, scale: float) -> tuple[list[int], bool]:
    """int16 counts of ``values`` at ``scale``; True if any was clamped or not finite."""
    out, clamped = [], False
    for x in values:
        n = round(x / scale) if math.isfinite(x) else 0
        c = max(-_I16, min(_I16, n))
        clamped |= c != n or not math.isfinite(x)
        out.append(c)
    return out, clamped


class VtVehicleLink(VehicleLink):
    """MAVLink to a vector-thrust vehicle's firmware (see the module docstring)."""

    def __init__(self, port, signing=None, radio_timing=None):
        super().__init__(port, signing, radio_timing=radio_timing)
        self.theta_hat = np.full(10, np.nan)       # nothing heard yet
        self.wrench = np.zeros(6)
        self._state_seq = 0
        self._ref_seq = 0
        self.clamped = 0

    def send_state(self, t: float, position, velocity, yaw: float, adapt: bool) -> int:
        """ARCFLIGHT_VT_STATE of the mocap sample captured at ``t`` (our clock)."""
        p, cp = _counts(position, vt.POSITION_SCALE)
        v, cv = _counts(velocity, vt.VELOCITY_SCALE)
        (y,), cy = _counts((yaw,), vt.YAW_SCALE)
        clamped = cp or cv or cy
        self.clamped += clamped
        flags = vt.FLAG_YAW_VALID | (vt.FLAG_ADAPT if adapt else 0) | (vt.FLAG_SATURATED if clamped else 0)
        n = self._send(self.d.MAVLink_arcflight_vt_state_message, self.vehicle_us(t), p, v, y, flags,
                       self._state_seq & 0xFF)
        self._state_seq += 1
        return n

    def send_reference(self, t: float, chi, chi_dot, chi_ddot, attitude: bool = False) -> int:
        """ARCFLIGHT_VT_REFERENCE: chi_d and its derivatives at ``t`` (our clock); the yaw wrapped into [-pi, pi];
        ``attitude``: flag ATTITUDE (a quadcopter's attitude mode, firmware/quad_uplink.py)."""
        chi = np.asarray(chi, dtype=float).copy()
        chi[5] = math.remainder(chi[5], 2.0 * math.pi)
        fields, clamped = [], False
        for values, scale in ((chi[:3], vt.POSITION_SCALE), (chi_dot[:3], vt.VELOCITY_SCALE),
                              (chi_ddot[:3], vt.ACCEL_SCALE), (chi[3:], vt.ETA_SCALE),
                              (chi_dot[3:], vt.ETA_DOT_SCALE), (chi_ddot[3:], vt.ETA_DDOT_SCALE)):
            counts, c = _counts(values, scale)
            fields.append(counts)
            clamped |= c
        self.clamped += clamped
        n = self._send(self.d.MAVLink_arcflight_vt_reference_message, self.vehicle_us(t), *fields,
                       (vt.FLAG_SATURATED if clamped else 0) | (vt.FLAG_ATTITUDE if attitude else 0),
                       self._ref_seq & 0xFF)
        self._ref_seq += 1
        return n

    def feed(self, data: bytes, now: float) -> list:
        msgs = super().feed(data, now)
        for m in msgs:
            if m.get_type() == "DEBUG_FLOAT_ARRAY" and _name(m) == "THETA_L" and m.get_srcSystem() == VEHICLE_SYSID:
                self.theta_hat = np.array(m.data[:10])
                self.wrench = np.array(m.data[10:16])
        return msgs
