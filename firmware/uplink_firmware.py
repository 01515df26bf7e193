"""What the families flown on the vector-thrust uplink share (firmware/vt_firmware.py, quad_firmware.py).

Both take their pose (ARCFLIGHT_VT_STATE) and setpoint (ARCFLIGHT_VT_REFERENCE) from
:class:`~firmware.vt_uplink.VtUplink`; each cycle starts the same way: the inputs read, a new
pose's mocap yaw relayed to the AHRS, the attitude and rates taken from the AHRS, the commander's
mode advanced on the uplink's age and the last attitude error.  The family's control law follows.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .app import Firmware
from .commander import Mode
from .params_store import ParamStore
from .vt_uplink import VtLimits, VtUplink


class CycleInputs(NamedTuple):
    state: object           # the uplink's latest pose (None before the first)
    reference: object       # the uplink's latest reference (None before the first)
    ahrs: object            # the AHRS's latest sample (None before the first)
    eta: np.ndarray         # attitude (rad): the AHRS's, through the family's estimate
    omega: np.ndarray       # body rates (rad/s)
    mode: Mode


class UplinkFirmware(Firmware):
    """A :class:`~firmware.app.Firmware` whose setpoints come on the vector-thrust uplink."""

    def __init__(self, vehicle, gains, store: ParamStore, devices, signing=None):
        super().__init__(vehicle, gains, store, devices, signing=signing)
        self.uplink = VtUplink(self.link, VtLimits(tilt_max=float(store.get("FS_ATT_MAX"))))
        self._last_state_seq: int | None = None
        self._error_inf = 0.0          # the last cycle's largest attitude error (rad), for the commander

    def _cycle_inputs(self, now: float, fc: bytes, radio: bytes) -> CycleInputs:
        """The shared start of a cycle (module docstring)."""
        self._read_inputs(now, fc, radio)
        st, ref = self.uplink.state, self.uplink.reference
        uplink_age = math.inf if st is None or ref is None else now - st.t_rx
        if st is not None and st.seq != self._last_state_seq:
            self._last_state_seq = st.seq
            self._relay_mocap_yaw(now, round(st.t * 1e6) & 0xFFFFFFFF, st.yaw)
        a = self.ahrs.latest
        eta = self.estimate.eta(a.eta) if a is not None else np.zeros(3)
        omega = a.omega if a is not None else np.zeros(3)
        return CycleInputs(st, ref, a, eta, omega, self._update_mode(now, uplink_age, eta, self._error_inf))
