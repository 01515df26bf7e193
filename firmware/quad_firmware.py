"""The fixed-rotor quadcopter's 300 Hz loop (seed 3.4's rig test vehicle): its cascaded PID onboard.

The cycle is :class:`firmware.app.Firmware`'s (devices, commander, downlink, fault handling); its
middle is this family's::

    flight controller, radio   -> AHRS eta, omega (300 Hz); VtUplink: the rig's (or mocap's) state
                                  (120 Hz) and the setpoint as a reference (20 Hz, firmware/quad_uplink.py)
    Commander.update           -> mode (uplink loss, attitude limit, runaway error, kill), as the H-quad's
    ARMED:    position, velocity: the newest state moved on at its velocity to this cycle (at most
              PREDICT_MAX_S; on the rig the arm carries the vehicle, so the commanded thrust is no
              prediction of its motion), the setpoint from the reference at this cycle,
              QuadCascade.step (firmware/control/quad_pid.py): position -> velocity -> tilt and
              collective -> attitude -> rate -> torque -> QuadMixer (attitude first when saturated)
    FAILSAFE: level at the yaw held when the uplink was lost, descending at FS_DESC_RATE: the cascade in
              its attitude mode (roll = pitch = 0) with the altitude error held at zero and the climb rate
              from the flight controller; without one, 0.9 of the hover thrust (the H-quad's gentle
              fixed under-thrust)
    otherwise motors off; the cascade's integrators and filter reset
    four ESC pulses (firmware/quad_outputs.py)

Telemetry: DEBUG_FLOAT_ARRAY "THETA_L" carries [T, tau_x, tau_y, tau_z] (this family estimates nothing).
"""
from __future__ import annotations

import numpy as np

from params.physics import GRAVITY

from .commander import Mode
from .control.quad_pid import QuadCascade, QuadSetpoint, QuadState
from .frames import wrap_pi
from .params_store import LOOP_HZ, ParamStore
from .quad_uplink import setpoint_of
from .uplink_firmware import UplinkFirmware
from .vt_uplink import PREDICT_MAX_S, VtLimits

NO_CLIMB_THRUST = 0.9     # failsafe without a climb rate: this share of the hover thrust


class QuadFirmware(UplinkFirmware):
    """The onboard program of a fixed-rotor quadcopter (see the module docstring)."""

    def __init__(self, vehicle, gains, store: ParamStore, devices, with_manipulator: bool = False, signing=None):
        if with_manipulator:
            raise ValueError(f"vehicle '{vehicle.name}' is a quadcopter: it has no manipulator")
        super().__init__(vehicle, gains, store, devices, signing=signing)
        self.wrench = (0.0,) * 4

    # ------------------------------------------------------------------ set-up and parameters
    def _init_control(self, vehicle, gains, store: ParamStore, with_manipulator: bool) -> None:
        self.cascade = QuadCascade(gains, vehicle)
        self.hover_thrust = float(vehicle.mass) * GRAVITY

    def _apply_params(self) -> None:
        """Parameter changes take effect at the next cycle (failsafe limits, the reference's tilt limit)."""
        s = self.store
        if s.version == self._params_version:
            return
        self._params_version = s.version
        self.commander.limits = self._limits()
        self.uplink.limits = VtLimits(tilt_max=float(s.get("FS_ATT_MAX")))

    def _estimates(self):
        return ()

    # ------------------------------------------------------------------ one cycle
    def _control(self, now: float, fc: bytes, radio: bytes) -> None:
        st, ref, a, eta, omega, mode = self._cycle_inputs(now, fc, radio)
        dt = 1.0 / LOOP_HZ
        if mode == Mode.ARMED and st is not None and ref is not None and self.ahrs.age(now) < 0.1:
            age = min(max(now - st.t, 0.0), PREDICT_MAX_S)
            state = QuadState(st.position + st.velocity * age, st.velocity, eta, omega)
            setpoint = setpoint_of(*ref.at(now), ref.attitude)
        elif mode == Mode.FAILSAFE and a is not None:
            state, setpoint = self._failsafe(now, eta, omega)
        else:
            self.cascade.reset()
            self.thrusts = [0.0] * 4
            self.saturated = False
            self.wrench = (0.0,) * 4
            self._error_inf = 0.0
            return
        out = self.cascade.step(dt, state, setpoint)
        self._error_inf = max(abs(wrap_pi(x - y)) for x, y in zip(out.eta_d, eta))
        self.thrusts = out.thrusts.tolist()
        self.saturated = out.saturated
        self.wrench = (out.collective, *(float(x) for x in out.torque))

    def _failsafe(self, now: float, eta, omega) -> tuple[QuadState, QuadSetpoint]:
        """(state, setpoint) of the uplink-loss failsafe: level at the held yaw, descending (module docstring)."""
        descent = float(self.store.get("FS_DESC_RATE"))
        climb = self.ahrs.climb_fresh(now)
        # the position is unknown without the uplink: the altitude error is held at zero, the
        # velocity loop alone flies the descent on the flight controller's climb rate
        velocity = np.array([0.0, 0.0, -descent if climb is None else climb])
        state = QuadState(np.zeros(3), velocity, eta, omega)
        under_thrust = -(1.0 - NO_CLIMB_THRUST) * GRAVITY if climb is None else 0.0
        return state, QuadSetpoint(z=0.0, yaw=self._yaw_hold, vz=-descent, az=under_thrust)
