"""The quadcopter's setpoint on the radio: a QuadSetpoint as an ARCFLIGHT_VT_REFERENCE and back.

The quad (family ``quad``, seed 3.4) flies its whole cascade onboard (firmware/quad_firmware.py), as
the vector-thrust vehicle flies its ARC, so its uplink is that family's two messages
(firmware/vt_uplink.py decodes and checks them, ground/vt_link.py sends them): ARCFLIGHT_VT_STATE
(the mocap or rig pose's position, velocity and yaw, 120 Hz) and ARCFLIGHT_VT_REFERENCE (20 Hz),
whose fields carry a :class:`~firmware.control.quad_pid.QuadSetpoint` as

    chi_d    = [x, y, z, roll, pitch, yaw]         (x, y 0 in attitude mode; roll, pitch 0 in position mode)
    chi_d'   = [vx, vy, vz, 0, 0, yaw_rate]
    chi_d''  = [ax, ay, az, 0, 0, 0]
    flag ATTITUDE: attitude mode (``xy`` None: roll and pitch held, the teleop of Figure 3.7)

The firmware extrapolates the reference to its cycle with constant acceleration
(:meth:`VtReference.at`), which is the setpoint's own feed-forward: z + vz dt + az dt^2 / 2.
Pure functions; the ground and the firmware share them.
"""
from __future__ import annotations

import numpy as np

from .control.quad_pid import QuadSetpoint


def reference_of(sp: QuadSetpoint) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(chi_d, chi_d', chi_d'', attitude) of ``sp`` (the layout of the module docstring)."""
    attitude = sp.xy is None
    x, y = (0.0, 0.0) if attitude else sp.xy
    roll, pitch = (sp.roll, sp.pitch) if attitude else (0.0, 0.0)
    chi = np.array([x, y, sp.z, roll, pitch, sp.yaw], dtype=float)
    chi_dot = np.array([*sp.vxy, sp.vz, 0.0, 0.0, sp.yaw_rate], dtype=float)
    chi_ddot = np.array([*sp.axy, sp.az, 0.0, 0.0, 0.0], dtype=float)
    return chi, chi_dot, chi_ddot, attitude


def setpoint_of(chi, chi_dot, chi_ddot, attitude: bool) -> QuadSetpoint:
    """The QuadSetpoint a reference (at the firmware's cycle) stands for; the inverse of :func:`reference_of`."""
    c, d, a = (np.asarray(v, dtype=float) for v in (chi, chi_dot, chi_ddot))
    common = dict(z=float(c[2]), yaw=float(c[5]), vz=float(d[2]), az=float(a[2]), yaw_rate=float(d[5]))
    if attitude:
        return QuadSetpoint(**common, roll=float(c[3]), pitch=float(c[4]))
    return QuadSetpoint(**common, xy=(float(c[0]), float(c[1])), vxy=(float(d[0]), float(d[1])),
                        axy=(float(a[0]), float(a[1])))
