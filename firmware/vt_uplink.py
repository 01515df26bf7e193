"""The vector-thrust vehicle's uplink: ARCFLIGHT_VT_STATE and ARCFLIGHT_VT_REFERENCE decoded, checked, predicted.

The onboard 6-DOF ARC (seed 2.19-2.28, docs/vector_thrust.md) needs the motion-capture state
and the reference chi_d with its first two derivatives.  Both arrive as scaled integers
(params/mavlink/arcflight.xml), so NaN and inf cannot; what can arrive is a value outside what
the vehicle may be asked to do, a field the ground had to clamp (flag SATURATED), or a time stamp
on an unsynchronised clock.  :func:`decode_state` and :func:`decode_reference` return the
sample in SI units or ``(None, reason)``.

Times: ``time_us`` is the sample's time on the vehicle's clock (the ground converts with its
TIMESYNC offset).  A stamp more than ``MAX_STAMP_AGE`` s old, or in the future (the ground
has no offset yet), is not believed: the arrival time less the median age of the last believed
samples of its kind stands in for it (counted in ``stamp_fallbacks``; before any, the arrival
time, which loses the latency compensation); a run of them is said on the
radio ("uplink stamp not believed"), since the 6-DOF ARC is marginal without it.

Between samples the firmware predicts to its own 300 Hz cycle:

* the state: with the accelerations it commanded since the capture, for at most ``PREDICT_MAX_S``
  (firmware/vt_predict.py: the capture is 20-30 ms old when it is used);
* :meth:`VtReference.at`: constant acceleration from the reference's time, for at most
  ``REFERENCE_HOLD_S``; a reference older than that is held where it ended, at rest.

:class:`VtUplink` registers both handlers on a :class:`firmware.ground_link.GroundLink`,
keeps the newest accepted sample of each, counts accepted, rejected and lost (sequence gaps)
in the link's counters, and says a rejection on the radio at most once a second.
"""
from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass

import numpy as np

from firmware.notice import STAMPS_AFTER, STAMPS_EVERY_S, Tally
from firmware.telemetry import mavlink

POSITION_SCALE = 2e-4        # m
VELOCITY_SCALE = 1e-3        # m/s
ACCEL_SCALE = 1e-3           # m/s^2
ETA_SCALE = 1e-4             # rad
ETA_DOT_SCALE = 1e-3         # rad/s
ETA_DDOT_SCALE = 1e-3        # rad/s^2
YAW_SCALE = 1e-4             # rad

FLAG_YAW_VALID = mavlink.ARCFLIGHT_VT_YAW_VALID
FLAG_SATURATED = mavlink.ARCFLIGHT_VT_SATURATED
FLAG_ADAPT = mavlink.ARCFLIGHT_VT_ADAPT
FLAG_ATTITUDE = mavlink.ARCFLIGHT_VT_ATTITUDE     # a quadcopter's reference: roll, pitch held (firmware/quad_uplink.py)

MAX_STAMP_AGE = 0.5          # s: an older (or future) sample time is not believed
PREDICT_MAX_S = 0.1          # s: the state is predicted at most this far (firmware/vt_predict.py)
AGE_WINDOW = 120             # believed samples whose median age stands in for a stamp not believed
REFERENCE_HOLD_S = 0.25      # s: the reference is extrapolated at most this far, then held


@dataclass(frozen=True)
class VtLimits:
    """What the uplink may ask: speeds (m/s), accelerations (m/s^2), roll/pitch (rad), rates (rad/s) and
    angular accelerations (rad/s^2) of the reference; ``tilt_max`` is normally the store's FS_ATT_MAX."""
    tilt_max: float
    speed_max: float = 20.0
    accel_max: float = 30.0
    rate_max: float = 20.0
    angular_accel_max: float = 30.0


@dataclass(frozen=True)
class VtState:
    """One accepted motion-capture state (SI, {e} Z up); ``t`` its time on the firmware's clock."""
    t_rx: float
    t: float
    seq: int
    position: np.ndarray
    velocity: np.ndarray
    yaw: float | None
    adapt: bool


@dataclass(frozen=True)
class VtReference:
    """One accepted 6-DOF reference: chi_d = [lambda_d; eta_d] and its derivatives at time ``t``."""
    t_rx: float
    t: float
    seq: int
    chi: np.ndarray
    chi_dot: np.ndarray
    chi_ddot: np.ndarray
    attitude: bool = False       # flag ATTITUDE (a quadcopter's attitude mode; a vector-thrust vehicle ignores it)

    def at(self, now: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(chi_d, chi_d', chi_d'') at ``now``, constant acceleration from ``t``; beyond REFERENCE_HOLD_S
        the pose reached then, at rest (a stream that stopped leaves the vehicle holding a pose)."""
        dt = max(now - self.t, 0.0)
        if dt > REFERENCE_HOLD_S:
            h = REFERENCE_HOLD_S
            return self.chi + self.chi_dot * h + 0.5 * self.chi_ddot * h * h, np.zeros(6), np.zeros(6)
        return self.chi + self.chi_dot * dt + 0.5 * self.chi_ddot * dt * dt, self.chi_dot + self.chi_ddot * dt, \
            self.chi_ddot


def _no_age() -> float:
    return 0.0


def sample_time(time_us: int, t_rx: float, typical_age=_no_age) -> tuple[float, bool]:
    """(the sample's time on the firmware's clock, True) from its 32-bit stamp, or (t_rx - typical_age(),
    False) when the stamp is not believable (older than MAX_STAMP_AGE or ahead of the arrival); the
    callable is evaluated only then."""
    age = ((round(t_rx * 1e6) - int(time_us)) & 0xFFFFFFFF) * 1e-6
    if age > MAX_STAMP_AGE:
        return t_rx - typical_age(), False
    return t_rx - age, True


def _scaled(values, scale: float) -> np.ndarray:
    return np.asarray(values, dtype=float) * scale


def decode_state(msg, t_rx: float, limits: VtLimits, typical_age=_no_age) -> tuple[VtState | None, str, bool]:
    """(VtState, "", stamp_ok) for an acceptable ARCFLIGHT_VT_STATE, else (None, reason, stamp_ok);
    ``typical_age()``: the age taken for a stamp that is not believed."""
    t, stamp_ok = sample_time(msg.time_us, t_rx, typical_age)
    if msg.flags & FLAG_SATURATED:
        return None, "mocap state clamped by the ground (position beyond +-6.55 m?)", stamp_ok
    velocity = _scaled(msg.velocity, VELOCITY_SCALE)
    speed = float(np.max(np.abs(velocity)))
    if speed > limits.speed_max:
        return None, f"mocap velocity {speed:.2f} m/s beyond {limits.speed_max:g}", stamp_ok
    yaw = msg.yaw_mocap * YAW_SCALE if msg.flags & FLAG_YAW_VALID else None
    if yaw is not None and abs(yaw) > math.pi + YAW_SCALE:
        return None, f"mocap yaw {yaw:.4f} rad outside [-pi, pi]", stamp_ok
    return VtState(t_rx=t_rx, t=t, seq=msg.seq, position=_scaled(msg.position, POSITION_SCALE), velocity=velocity,
                   yaw=yaw, adapt=bool(msg.flags & FLAG_ADAPT)), "", stamp_ok


def decode_reference(msg, t_rx: float, limits: VtLimits,
                     typical_age=_no_age) -> tuple[VtReference | None, str, bool]:
    """(VtReference, "", stamp_ok) for an acceptable ARCFLIGHT_VT_REFERENCE, else (None, reason, stamp_ok)."""
    t, stamp_ok = sample_time(msg.time_us, t_rx, typical_age)
    if msg.flags & FLAG_SATURATED:
        return None, "reference clamped by the ground (a field beyond its range)", stamp_ok
    eta = _scaled(msg.eta_d, ETA_SCALE)
    tilt = max(abs(eta[0]), abs(eta[1]))
    if tilt > limits.tilt_max:
        return None, (f"roll/pitch reference {math.degrees(tilt):.1f} deg beyond the limit "
                      f"{math.degrees(limits.tilt_max):.1f} deg"), stamp_ok
    if abs(eta[2]) > math.pi + ETA_SCALE:
        return None, f"yaw reference {eta[2]:.4f} rad outside [-pi, pi]", stamp_ok
    checks = ((msg.lambda_d_dot, VELOCITY_SCALE, limits.speed_max, "velocity", "m/s"),
              (msg.lambda_d_ddot, ACCEL_SCALE, limits.accel_max, "acceleration", "m/s^2"),
              (msg.eta_d_dot, ETA_DOT_SCALE, limits.rate_max, "attitude rate", "rad/s"),
              (msg.eta_d_ddot, ETA_DDOT_SCALE, limits.angular_accel_max, "attitude acceleration", "rad/s^2"))
    for counts, scale, top, what, unit in checks:
        x = max(abs(c) for c in counts) * scale
        if x > top:
            return None, f"reference {what} {x:.2f} {unit} beyond {top:g}", stamp_ok
    chi = np.concatenate([_scaled(msg.lambda_d, POSITION_SCALE), eta])
    chi_dot = np.concatenate([_scaled(msg.lambda_d_dot, VELOCITY_SCALE), _scaled(msg.eta_d_dot, ETA_DOT_SCALE)])
    chi_ddot = np.concatenate([_scaled(msg.lambda_d_ddot, ACCEL_SCALE), _scaled(msg.eta_d_ddot, ETA_DDOT_SCALE)])
    return VtReference(t_rx=t_rx, t=t, seq=msg.seq, chi=chi, chi_dot=chi_dot, chi_ddot=chi_ddot,
                       attitude=bool(msg.flags & FLAG_ATTITUDE)), "", stamp_ok


class VtUplink:
    """The newest accepted state and reference of a :class:`~firmware.ground_link.GroundLink` (see the module
    docstring).  ``limits``: replace it when FS_ATT_MAX changes."""

    def __init__(self, link, limits: VtLimits):
        self.link = link
        self.limits = limits
        self.state: VtState | None = None
        self.reference: VtReference | None = None
        self.last_rejection = ""
        self._rejections = Tally(every=1.0)                   # at most one text a second at 120 Hz
        self._stamps = Tally(every=STAMPS_EVERY_S, after=STAMPS_AFTER)
        self._ages = {"state": deque(maxlen=AGE_WINDOW), "reference": deque(maxlen=AGE_WINDOW)}
        link.on_message(mavlink.MAVLINK_MSG_ID_ARCFLIGHT_VT_STATE, self._on_state)
        link.on_message(mavlink.MAVLINK_MSG_ID_ARCFLIGHT_VT_REFERENCE, self._on_reference)

    def _on_state(self, msg, now: float) -> None:
        state, reason, stamp_ok = decode_state(msg, now, self.limits, lambda: self._typical_age("state"))
        if self._count(state, self.state, reason, stamp_ok, now):
            self.state = state
            self._believed("state", stamp_ok, now - state.t)

    def _on_reference(self, msg, now: float) -> None:
        ref, reason, stamp_ok = decode_reference(msg, now, self.limits, lambda: self._typical_age("reference"))
        if self._count(ref, self.reference, reason, stamp_ok, now):
            self.reference = ref
            self._believed("reference", stamp_ok, now - ref.t)

    def _believed(self, kind: str, stamp_ok: bool, age: float) -> None:
        if stamp_ok:
            self._ages[kind].append(age)

    def _typical_age(self, kind: str) -> float:
        """The median age of the last AGE_WINDOW believed samples of ``kind`` (0 before any): what a sample
        whose stamp is not believed is taken to be, so that a few such samples (a clock re-synchronising)
        keep most of their latency compensation."""
        ages = self._ages[kind]
        return statistics.median(ages) if ages else 0.0

    @property
    def stamp_fallbacks(self) -> int:
        """Samples whose stamp was not believed (their arrival time stood in)."""
        return self._stamps.total

    def _count(self, new, old, reason: str, stamp_ok: bool, now: float) -> bool:
        """Count the sample in the link's counters; True if it is accepted."""
        c = self.link.counters
        if not stamp_ok and (n := self._stamps.count(now)):
            self.link.statustext(f"uplink stamp not believed ({n}x): latency not compensated",
                                 mavlink.MAV_SEVERITY_WARNING)
        if new is None:
            c.setpoints_rejected += 1
            self.last_rejection = reason
            if n := self._rejections.count(now):
                self.link.statustext(f"setpoint rejected ({n}x): {reason}", mavlink.MAV_SEVERITY_WARNING)
            return False
        if old is not None:
            c.setpoints_lost += (new.seq - old.seq - 1) % 256
        c.setpoints_accepted += 1
        return True
