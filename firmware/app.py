"""The onboard 300 Hz loop: attitude in, ARC and allocation, actuators and telemetry out.

One cycle (every 1/300 s of the :class:`firmware.hal.clock.Clock`)::

    read the flight controller's bytes   -> AhrsInput (roll, pitch, yaw, rates, climb)
    read the radio's bytes               -> GroundLink (setpoint, commands, params)
    relayed mocap yaw                    -> AttitudeEstimate (4.5.1)
    Commander.update                     -> mode (failsafes: uplink loss, attitude, runaway, kill)
    SpindleGate                          -> the tool's spindle: the setpoint's while ARMED, else off
    AHRS angles and rates                -> ComplementaryAttitude (attitude_filter.py): the attitude used
    ARMED:    tau = AttitudeArc(eta, omega, eta_d...)  (4.13)-(4.18), through the rotor-lag
              compensation (control/rotor_lag.py); B = [F_py, F_pz, tau]
    FAILSAFE: level (eta_d = [0, 0, psi_hold]), F_pz for the descent rate, F_py = 0
    otherwise (or ARMED on a zero-thrust setpoint: the ground's idle) motors off, arms held, the ARC reset
    Allocator(B) -> F_i, alpha, beta (4.30)-(4.33); servo slew limit; ESC/servo pulses
    GroundLink.poll -> telemetry within the radio budget

Nothing in a cycle may raise out of it, whatever arrives from outside: an exception
is counted and reported (STATUSTEXT at most once a second), a failure of the control
path turns the motors off for that cycle, a failing device or downlink only loses its
own part of the cycle, and the loop goes on.
"""
from __future__ import annotations

import gc
import math
import os
import sys
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from firmware.frames import euler_flip_yz, flip_yz
from params.physics import GRAVITY, hover_thrust

from .ahrs_input import AhrsInput
from .allocation import Allocator, slew_limit
from .attitude_estimate import AttitudeEstimate
from .commander import Commander, Inputs, Limits, Mode
from .attitude_filter import ComplementaryAttitude
from .control.attitude_arc import AttitudeArc
from .control.rotor_lag import RotorLagCompensation
from .ground_link import GroundLink
from .hal.notify import notify
from .mavlink_codec import Signing
from .notice import STAMPS_AFTER, STAMPS_EVERY_S, Tally
from .outputs import ActuatorOutput
from .params_store import LOOP_HZ, ParamStore, attitude_gains, attitude_variant
from .setpoint import SetpointLimits
from .spindle import SpindleGate
from .telemetry import TelemetrySnapshot, mavlink

_MAV_STATE = {Mode.DISARMED: mavlink.MAV_STATE_STANDBY, Mode.ARMED: mavlink.MAV_STATE_ACTIVE,
              Mode.FAILSAFE: mavlink.MAV_STATE_CRITICAL, Mode.TERMINATED: mavlink.MAV_STATE_FLIGHT_TERMINATION}


class CycleStats:
    """Compute time of the last ``window`` cycles: median, p99 (nearest rank), max (us); overruns counted.

    An overrun is a cycle whose compute time exceeded its period ``period_s`` (1/300 s): the next
    cycle then starts late.  The window is a numpy ring buffer, so the percentiles are one partition
    (~30 us for 3000 cycles) instead of a copy and a sort."""

    def __init__(self, period_s: float, window: int = 3000):
        self.period_s = period_s
        self._times = np.zeros(window)
        self._n = 0                      # cycles recorded so far
        self.overruns = 0
        self.late = 0
        self.skipped = 0
        self.max_us = 0.0
        self.errors = 0

    def add(self, seconds: float) -> None:
        self._times[self._n % len(self._times)] = seconds
        self._n += 1
        self.max_us = max(self.max_us, seconds * 1e6)
        if seconds > self.period_s:
            self.overruns += 1

    def percentiles(self) -> tuple[float, float]:
        n = min(self._n, len(self._times))
        if n == 0:
            return 0.0, 0.0
        k50, k99 = (n - 1) // 2, max(0, math.ceil(0.99 * n) - 1)
        a = np.partition(self._times[:n], (k50, k99))
        return float(a[k50]) * 1e6, float(a[k99]) * 1e6


@dataclass
class Devices:
    """The firmware's hardware: the flight controller UART, the radio, the actuator output."""
    fc: object            # read_available() / read_exact(n, timeout)
    radio: object         # read_available() / read_exact(n, timeout) / write(bytes)
    actuators: ActuatorOutput


class Firmware:
    def __init__(self, vehicle, gains, store: ParamStore, devices: Devices, with_manipulator: bool = False,
                 signing: Signing | None = None):
        """``signing``: the radio's MAVLink 2 signing (firmware/__main__.py loads the key; None: unsigned)."""
        self.v = vehicle
        self.store = store
        self.dev = devices
        self.ahrs = AhrsInput()
        self.estimate = AttitudeEstimate()
        self.commander = Commander(self._limits())
        self._init_control(vehicle, gains, store, with_manipulator)
        limits = SetpointLimits.for_vehicle(vehicle, tilt_max=float(store.get("FS_ATT_MAX")))
        self.link = GroundLink(store, self.commander, self, limits, signing=signing)
        self.stats = CycleStats(period_s=1.0 / LOOP_HZ)
        self.now = 0.0
        self.mode = Mode.DISARMED
        self.arms = [0.0, 0.0]
        self.thrusts = [0.0] * 4
        self.saturated = False
        self.wrench = (0.0,) * 5
        self._hover_samples: deque[float] = deque(maxlen=LOOP_HZ)
        self._climb_integral = 0.0
        self._yaw_hold = 0.0
        self._last_setpoint_seq = None
        self._params_version = store.version         # the ARC and the limits are the store's as of now
        self._percentiles, self._percentiles_due = (0.0, 0.0), 0.0
        self._faults = Tally(every=1.0)
        self._yaw_stamps = Tally(every=STAMPS_EVERY_S, after=STAMPS_AFTER)
        self.with_manipulator = with_manipulator
        self.manipulator = m.stow if (m := vehicle.get("manipulator")) is not None else 0.0
        self.spindle = SpindleGate()

    def _init_control(self, vehicle, gains, store: ParamStore, with_manipulator: bool) -> None:
        """The family's controller: here the H-quad's attitude ARC and closed-form allocation (a vector-thrust
        vehicle's is firmware/vt_firmware.py's).  The live gains come from the store (its defaults are the
        gains file's, a saved change wins); the rest of the controller (Gamma_L, bounds, theta_L0) is the
        gains file's: one road each."""
        self.arc = AttitudeArc.from_gains(gains, variant=attitude_variant(store), **attitude_gains(store))
        self.allocator = Allocator.from_vehicle(vehicle)
        self.attitude = ComplementaryAttitude(gains.attitude.ahrs_crossover)
        self.rotor_lag = RotorLagCompensation(vehicle.rotors.time_constant, gains.attitude.torque_lag, 1.0 / LOOP_HZ)
        self.hover_thrust = hover_thrust(vehicle, with_manipulator)   # until the flight's own samples
        self._slew_rate = float(vehicle.arms.servo.slew_rate)

    def _limits(self) -> Limits:
        s = self.store
        return Limits(uplink_timeout=float(s.get("FS_UPLINK_TO")), attitude_max=float(s.get("FS_ATT_MAX")),
                      error_max=float(s.get("FS_ERR_MAX")), error_time=float(s.get("FS_ERR_TIME")),
                      descent_rate=float(s.get("FS_DESC_RATE")), resume=bool(s.get("FS_RESUME")),
                      arm_max_tilt=float(s.get("ARM_MAX_TILT")), ahrs_timeout=float(s.get("ARM_AHRS_TO")))

    def _apply_params(self) -> None:
        """Parameter changes take effect at the next cycle (gains, failsafe limits)."""
        s = self.store
        if s.version == self._params_version:
            return
        self._params_version = s.version
        self.arc.set_gains(**attitude_gains(s))
        self.commander.limits = self._limits()

    # ------------------------------------------------------------------ telemetry source
    def snapshot(self) -> TelemetrySnapshot:
        a = self.ahrs.latest
        eta = self.estimate.eta(a.eta) if a is not None else np.zeros(3)
        omega = a.omega if a is not None else np.zeros(3)
        e_mav, w_mav = euler_flip_yz(eta), flip_yz(omega)
        if self.now >= self._percentiles_due:
            # twice a second, not for every telemetry message (30+ Hz): the downlink reports them at
            # TEL_SYS_HZ (2 Hz), and each evaluation partitions the 3000-cycle window
            self._percentiles, self._percentiles_due = self.stats.percentiles(), self.now + 0.5
        p50, p99 = self._percentiles
        pulses = [round(p) for p in self.dev.actuators.pulses()]
        return TelemetrySnapshot(
            time=self.now, armed=self.mode in (Mode.ARMED, Mode.FAILSAFE), custom_mode=int(self.mode),
            system_status=_MAV_STATE[self.mode], roll=float(e_mav[0]), pitch=float(e_mav[1]), yaw=float(e_mav[2]),
            rollspeed=float(w_mav[0]), pitchspeed=float(w_mav[1]), yawspeed=float(w_mav[2]), servo_us=pulses,
            cycle_p50_us=p50, cycle_p99_us=p99, cycle_max_us=self.stats.max_us, load=p50 * 1e-6 * LOOP_HZ,
            overruns=self.stats.overruns, saturated=self.saturated, theta_hat_L=self._estimates(),
            wrench=self.wrench)

    def _estimates(self):
        """The onboard ARC's estimates for DEBUG_FLOAT_ARRAY "THETA_L" (here Theta_hat_L of (4.8))."""
        return self.arc.theta_hat_L

    # ------------------------------------------------------------------ one cycle
    def cycle(self, now: float, reads: dict | None) -> dict[str, int]:
        """Run one cycle at time ``now``; ``reads``: exact byte counts per device (lockstep) or None.
        Returns the bytes written into each device (the lockstep DONE).

        Nothing raises out of it: a device that fails, input that makes a parser raise, a bug in the
        control path or in the downlink is counted and reported (:meth:`_fault`) and the cycle goes on
        with what it has; only a failure of the control path itself turns the motors off."""
        t0 = time.perf_counter()
        self.now = now
        fc = self._read("fc", self.dev.fc, reads)
        radio = self._read("radio", self.dev.radio, reads)
        try:
            self._control(now, fc, radio)
        except Exception as exc:
            self._fault("cycle", exc)
            self.thrusts = [0.0] * len(self.thrusts)      # motors off; the arms hold where they are
            self.spindle.stop()
        try:
            n_act = self.dev.actuators.write(self.thrusts, self.arms,
                                             self.manipulator if self.with_manipulator else None,
                                             self.spindle.output)
        except Exception as exc:             # the Maestro's serial timeout then turns the motors off
            self._fault("actuator write", exc)
            n_act = 0
        n_radio = self._poll(now)
        self.stats.add(time.perf_counter() - t0)
        return {"actuators": n_act, "radio": n_radio}

    def _read(self, name: str, port, reads: dict | None) -> bytes:
        try:
            return port.read_exact(reads[name], 2.0) if reads is not None else port.read_available()
        except Exception as exc:             # a vanished device: its input stops (the failsafes see that)
            self._fault(f"{name} read", exc)
            return b""

    def _poll(self, now: float) -> int:
        """The downlink's bytes to the radio; the bytes written."""
        try:
            out = self.link.poll(now)
        except Exception as exc:             # whatever state made it raise is dropped
            self.link.downlink.reset()
            self._fault("radio poll", exc)
            return 0
        if not out:
            return 0
        try:
            return self.dev.radio.write(out)
        except Exception as exc:
            self._fault("radio write", exc)
            return 0

    def _fault(self, what: str, exc: Exception) -> None:
        """Count an error caught in the cycle; say it on the radio at most once a second (with the count)."""
        self.stats.errors += 1
        if n := self._faults.count(self.now):
            self.link.statustext(f"{what} error ({n}x): {type(exc).__name__}: {exc}",
                                 severity=mavlink.MAV_SEVERITY_CRITICAL)

    def _read_inputs(self, now: float, fc: bytes, radio: bytes) -> None:
        """The flight controller's and the radio's bytes of this cycle; parameter changes."""
        self._ahrs_new = False
        try:
            if self.ahrs.feed(fc, now):
                self._ahrs_new = True
                self.estimate.ahrs(now, self.ahrs.latest.eta)
        except Exception as exc:             # this cycle's attitude is lost, the rest of the cycle is not
            self._fault("fc input", exc)
        try:
            self.link.feed(radio, now)
        except Exception as exc:
            self._fault("radio input", exc)
        self._apply_params()

    def _relay_mocap_yaw(self, now: float, time_us: int, yaw: float | None) -> None:
        """The motion-capture yaw relayed by the ground, captured at ``time_us`` (our clock), into the estimate;
        one whose stamp is older than 1 s or in the future (the ground's clock is not synchronised) is not
        used, and a run of them is said on the radio."""
        if yaw is not None:
            age = ((round(now * 1e6) - time_us) & 0xFFFFFFFF) * 1e-6
            if age < 1.0:
                self.estimate.mocap_yaw(now - age, yaw, now)
            elif n := self._yaw_stamps.count(now):
                self.link.statustext(f"mocap yaw stamp not believed ({n}x): yaw from the AHRS alone",
                                     mavlink.MAV_SEVERITY_WARNING)

    def _update_mode(self, now: float, uplink_age: float, eta: np.ndarray, error_inf: float) -> Mode:
        """The commander's mode for this cycle (failsafes), its events said on the radio."""
        mode = self.commander.update(Inputs(now=now, ahrs_age=self.ahrs.age(now), uplink_age=uplink_age,
                                            roll=float(eta[0]), pitch=float(eta[1]), error_inf=error_inf,
                                            climb=self.ahrs.climb_fresh(now)))
        for text in self.commander.take_events():
            self.link.statustext(text[:50], severity=mavlink.MAV_SEVERITY_WARNING if mode != Mode.TERMINATED
                                 else mavlink.MAV_SEVERITY_ALERT)
        if mode != self.mode and mode == Mode.FAILSAFE:
            self._yaw_hold, self._climb_integral = float(eta[2]), 0.0
        self.mode = mode
        return mode

    def _control(self, now: float, fc: bytes, radio: bytes) -> None:
        self._read_inputs(now, fc, radio)
        sp = self.link.setpoint
        uplink_age = math.inf if sp is None else now - sp.t_rx
        if sp is not None and sp.seq != self._last_setpoint_seq:
            self._last_setpoint_seq = sp.seq
            self.manipulator = sp.manipulator
            self._relay_mocap_yaw(now, sp.time_us, sp.yaw_mocap)
        a = self.ahrs.latest
        eta = self.estimate.eta(a.eta) if a is not None else np.zeros(3)
        if self._ahrs_new:
            eta = self.attitude.update(a.time_boot_ms, eta, a.omega)
        elif self.attitude.eta is not None:
            eta = self.attitude.eta
        omega = a.omega if a is not None else np.zeros(3)
        mode = self._update_mode(now, uplink_age, eta, self.arc.e_eta_inf)
        self.spindle.command(mode, sp.spindle if sp is not None else 0.0)
        for text in self.spindle.take_events():
            self.link.statustext(text, severity=mavlink.MAV_SEVERITY_WARNING)
        dt = 1.0 / LOOP_HZ
        # a zero-thrust setpoint is the ground's armed idle on the ground (ground/interactive.py): no
        # thrust, no attitude authority, so the ARC is held reset there (as PX4 resets its rate
        # integrators while landed); stepped, it wound its disturbance estimates up before the take-off
        idle = sp is not None and sp.f_py == 0.0 and sp.f_pz == 0.0
        if mode == Mode.ARMED and sp is not None and not idle and self.ahrs.age(now) < 0.1:
            tau = self.rotor_lag.command(self.arc.step(eta, omega, sp.eta_d, sp.eta_d_dot, sp.eta_d_ddot, dt))
            wrench = (sp.f_py, sp.f_pz, float(tau[0]), float(tau[1]), float(tau[2]))
            self._hover_samples.append(math.hypot(sp.f_py, sp.f_pz))
        elif mode == Mode.FAILSAFE and a is not None:
            eta_d = np.array([0.0, 0.0, self._yaw_hold])
            tau = self.rotor_lag.command(self.arc.step(eta, omega, eta_d, np.zeros(3), np.zeros(3), dt))
            wrench = (0.0, self._descent_thrust(now, eta), float(tau[0]), float(tau[1]), float(tau[2]))
        else:
            self.arc.reset()
            self.rotor_lag.reset()
            self.attitude.reset()          # on the ground the attitude is the measurement
            self.thrusts = [0.0] * 4
            self.saturated = False
            self.wrench = (0.0,) * 5
            return
        self.wrench = wrench
        alloc = self.allocator.allocate(wrench)
        self.rotor_lag.realised(alloc.wrench[2:])
        rate = self._slew_rate
        self.arms = [slew_limit(alloc.alpha, self.arms[0], rate, dt), slew_limit(alloc.beta, self.arms[1], rate, dt)]
        self.thrusts = alloc.F.tolist()
        self.saturated = alloc.saturated

    def _descent_thrust(self, now: float, eta: np.ndarray) -> float:
        """F_pz for the failsafe's controlled descent: hover thrust scaled by a PI loop on the climb rate."""
        hover = float(np.median(self._hover_samples)) if self._hover_samples else self.hover_thrust
        climb = self.ahrs.climb_fresh(now)
        target = -float(self.store.get("FS_DESC_RATE"))
        if climb is None:   # no vertical speed: a gentle fixed under-thrust
            return 0.9 * hover
        err = target - climb
        self._climb_integral = max(-3.0, min(3.0, self._climb_integral + err / LOOP_HZ))
        scale = 1.0 + (1.5 * err + 1.0 * self._climb_integral) / GRAVITY
        tilt = math.cos(eta[0]) * math.cos(eta[1])
        return max(0.0, hover * scale / max(tilt, 0.5))


def _warn(firmware: Firmware, text: str) -> None:
    """A start-up warning on the radio (the operator's STATUSTEXT) and on stderr (the service's journal)."""
    print(f"firmware: warning: {text}", file=sys.stderr, flush=True)
    firmware.link.statustext(text[:50], severity=mavlink.MAV_SEVERITY_WARNING)


def run(firmware: Firmware, clock, rt_priority: int | None = None, cpu: int | None = None) -> None:
    """The fixed-rate loop on ``clock`` until the clock ends it (SimulationEnded) or Ctrl-C."""
    if rt_priority is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        except (PermissionError, AttributeError, OSError) as exc:
            _warn(firmware, f"no real-time priority: {exc}")
    if cpu is not None:
        try:
            os.sched_setaffinity(0, {cpu})
        except (AttributeError, OSError) as exc:
            _warn(firmware, f"no CPU pinning: {exc}")
    gc.collect()
    gc.freeze()      # start-up objects never scanned again
    gc.disable()     # collections run between cycles, not inside them
    period = 1.0 / LOOP_HZ
    ready = False
    try:
        while True:
            cycle = clock.next_cycle(period)
            firmware.stats.skipped += cycle.skipped
            if cycle.late > period:
                firmware.stats.late += 1
            clock.end_cycle(firmware.cycle(cycle.t, cycle.reads))
            if not ready:       # the loop runs: the service manager may call the unit active
                ready = notify("READY=1\nSTATUS=300 Hz loop running")
            if cycle.index % 30 == 0:
                gc.collect(0)
    finally:
        gc.enable()
