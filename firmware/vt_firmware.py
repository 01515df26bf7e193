"""The vector-thrust vehicle's 300 Hz loop (seed chapter 2): the 6-DOF ARC and the minimum-power allocation onboard.

The cycle is :class:`firmware.app.Firmware`'s (devices, commander, downlink, fault handling);
its middle is this family's (docs/vector_thrust.md says why the ARC runs here)::

    flight controller, radio   -> AHRS eta, omega (300 Hz); VtUplink: mocap state (120 Hz), reference (20 Hz)
    Commander.update           -> mode (uplink loss, attitude limit, runaway error, kill), as the H-quad's
    ARMED:    lambda, lambda' predicted from the newest mocap state to this cycle with the accelerations
              commanded since its capture (firmware/vt_predict.py),
              chi_d, chi_d', chi_d'' from the reference (constant acceleration since its time),
              B = VectorThrustARC (2.19)-(2.28); it adapts only while the ground says airborne and the
              allocation did not saturate in the previous cycle (the wrench applied was then not B);
              the wrench realised goes back to the ARC (its composite law models the torque applied)
    FAILSAFE: level at the yaw held when the uplink was lost, descending at FS_DESC_RATE, reached at
              FS_DESC_ACCEL from the climb rate at the loss (a step asked 2.1 N of vt3's 5.0 N hover for
              40 ms in the real-time stack): the same ARC with
              the position error held at zero and lambda' = (0, 0, climb) from the flight controller (the
              vehicle knows no position without the uplink); no climb rate: the vertical force in {e}
              at 0.9 of the ARC's (the H-quad's gentle fixed under-thrust); no adaptation; on the ground (the
              descent stopped at its full rate, firmware/ground_contact.py) the wrench ramped to zero
    otherwise motors off, servos held; disarmed, Theta_hat starts again from the gains file's theta0
    |tau_z| capped at what the tilt servos can follow at the thrust asked for (firmware/control/yaw_authority.py;
              past it the yaw loop limit-cycles), a capped cycle counted as saturated
    VectorThrustAllocator(B) -> U_i -> F_i, alpha_i, beta_i (2.32); ESC and servo pulses (firmware/vt_outputs.py);
                                a wrench it cannot make is degraded and flagged (SYS_STATUS errors_count4), never NaN.
                                The angles go to the servos as allocated: they slew themselves (300 deg/s), and a
                                software slew limit on top (the H-quad's) adds the servo's lag to every slew -- in
                                SITL the spiral's start then diverges in yaw (docs/vector_thrust.md)

Telemetry: DEBUG_FLOAT_ARRAY "THETA_L" carries Theta_hat = [m, m r_g, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]
(10) then B = [F; tau] (6); SERVO_OUTPUT_RAW the 3n pulses.
"""
from __future__ import annotations

import math

import numpy as np

from params.physics import GRAVITY

from .allocation.vector_thrust import VectorThrustAllocator
from .commander import Limits, Mode
from .control.vt_arc import VectorThrustARC
from .control.yaw_authority import yaw_torque_per_thrust
from .frames import rot_be, wrap_pi
from .ground_contact import GroundContact
from .params_store import LOOP_HZ, ParamStore
from .vt_params import vt_gains
from .vt_predict import StatePredictor
from .uplink_firmware import UplinkFirmware
from .vt_uplink import PREDICT_MAX_S, VtLimits

NO_CLIMB_THRUST = 0.9     # failsafe without a climb rate: this share of the ARC's vertical force
FS_DESC_ACCEL = 1.0       # m/s^2: the failsafe's descent rate reached at this (0.5 s for FS_DESC_RATE 0.5)


class VectorThrustFirmware(UplinkFirmware):
    """The onboard program of a vector-thrust vehicle (see the module docstring)."""

    def __init__(self, vehicle, gains, store: ParamStore, devices, with_manipulator: bool = False, signing=None):
        if with_manipulator:
            raise ValueError(f"vehicle '{vehicle.name}' is a vector-thrust vehicle: it has no manipulator")
        super().__init__(vehicle, gains, store, devices, signing=signing)
        self.n = n = vehicle.geometry.arms
        self.thrusts = [0.0] * n
        self.arms = [0.0] * (2 * n)          # [alpha_1..alpha_n, beta_1..beta_n]
        self.wrench = (0.0,) * 6
        self.predictor = StatePredictor(PREDICT_MAX_S, LOOP_HZ)

    # ------------------------------------------------------------------ set-up and parameters
    def _init_control(self, vehicle, gains, store: ParamStore, with_manipulator: bool) -> None:
        self.gains = gains.arc
        self.wrench_lag_s = float(vehicle.rotors.time_constant)
        self.arc = self._new_arc()
        self._flown = False
        self._descent_since: float | None = None     # the failsafe descent: when it began, from which climb
        self._descent_from = 0.0
        self.allocator = VectorThrustAllocator.from_vehicle(vehicle)
        self.hover_thrust = float(vehicle.mass) * GRAVITY
        self.yaw_per_thrust = self._yaw_per_thrust()
        self.contact = GroundContact(speed=Limits.landed_speed)

    def _yaw_per_thrust(self) -> float:
        return yaw_torque_per_thrust(self.v, float(self.arc.k1[5]), float(self.arc.k2[5]), float(self.arc.k_s2_max[5]))

    def _new_arc(self) -> VectorThrustARC:
        """The ARC from the gains file, Theta_hat at its theta0, the live gains from the store."""
        arc = VectorThrustARC.from_gains(self.gains, self.gains.theta0, self.wrench_lag_s, 1.0 / LOOP_HZ)
        g = vt_gains(self.store)
        arc.k1, arc.k2, arc.eps = np.asarray(g["k1"]), np.asarray(g["k2"]), g["eps"]
        return arc

    def _apply_params(self) -> None:
        """Parameter changes take effect at the next cycle (gains, failsafe limits, the reference's tilt limit)."""
        s = self.store
        if s.version == self._params_version:
            return
        self._params_version = s.version
        g = vt_gains(s)
        self.arc.k1, self.arc.k2, self.arc.eps = np.asarray(g["k1"]), np.asarray(g["k2"]), g["eps"]
        self.yaw_per_thrust = self._yaw_per_thrust()
        self.commander.limits = self._limits()
        self.uplink.limits = VtLimits(tilt_max=float(s.get("FS_ATT_MAX")))

    def _estimates(self):
        return self.arc.theta_hat

    # ------------------------------------------------------------------ one cycle
    def _control(self, now: float, fc: bytes, radio: bytes) -> None:
        st, ref, a, eta, omega, mode = self._cycle_inputs(now, fc, radio)
        if mode != Mode.FAILSAFE:
            self._descent_since = None
            self.contact.reset()
        dt = 1.0 / LOOP_HZ
        if mode == Mode.ARMED and st is not None and ref is not None and self.ahrs.age(now) < 0.1:
            position, velocity = self.predictor.predict(st.t, st.position, st.velocity, now)
            chi_d, chi_d_dot, chi_d_ddot = ref.at(now)
            B = self.arc.step(position, eta, velocity, omega, chi_d, chi_d_dot, chi_d_ddot, dt,
                              adapt_on=st.adapt and not self.saturated)
        elif mode == Mode.FAILSAFE and a is not None:
            chi_d, B = self._failsafe_wrench(now, eta, omega, dt)
        else:
            if mode == Mode.DISARMED and self._flown:      # the next flight starts from theta0 again
                self.arc, self._flown = self._new_arc(), False
            self.thrusts = [0.0] * self.n
            self.predictor.clear()
            self.saturated = False
            self.wrench = (0.0,) * 6
            self._error_inf = 0.0
            return
        self._flown = True
        self._error_inf = max(abs(wrap_pi(x - y)) for x, y in zip(eta, chi_d[3:]))
        tau_z_max = self.yaw_per_thrust * float(np.linalg.norm(B[:3]))
        capped = abs(B[5]) > tau_z_max
        if capped:
            B = np.concatenate([B[:5], [math.copysign(tau_z_max, B[5])]])
        self.wrench = tuple(float(x) for x in B)
        alloc = self.allocator.allocate(B)
        self.arms = np.concatenate([alloc.alpha, alloc.beta]).tolist()     # the servos slew themselves
        self.thrusts = alloc.thrust.tolist()
        self.saturated = alloc.saturated or capped
        self.arc.realised(alloc.wrench)
        self.predictor.record(now, rot_be(*eta), alloc.wrench[:3], float(self.arc.theta_hat[0]))

    def _failsafe_wrench(self, now: float, eta, omega, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(chi_d, B) of the uplink-loss failsafe: level at the held yaw, descending (see the module docstring)."""
        climb = self.ahrs.climb_fresh(now)
        if self._descent_since is None:                   # the failsafe's first cycle
            self._descent_since, self._descent_from = now, 0.0 if climb is None else climb
        ramp = self._descent_from - FS_DESC_ACCEL * (now - self._descent_since)
        rate = float(self.store.get("FS_DESC_RATE"))
        descent = max(-rate, ramp)
        chi_d = np.array([0.0, 0.0, 0.0, 0.0, 0.0, self._yaw_hold])
        chi_d_dot = np.array([0.0, 0.0, descent, 0.0, 0.0, 0.0])
        chi_d_ddot = np.array([0.0, 0.0, -FS_DESC_ACCEL if descent == ramp else 0.0, 0.0, 0.0, 0.0])
        velocity = np.array([0.0, 0.0, descent if climb is None else climb])
        B = self.arc.step(chi_d[:3], eta, velocity, omega, chi_d, chi_d_dot, chi_d_ddot, dt, adapt_on=False)
        if climb is None:
            R = rot_be(*eta)
            f_e = R @ B[:3]
            f_e[2] *= NO_CLIMB_THRUST
            B = np.concatenate([R.T @ f_e, B[3:]])
        return chi_d, B * self.contact.scale(now, climb, descent != ramp, rate)
