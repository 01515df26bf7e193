"""The ground's end of the radio: MAVLink 2 to the vehicle's firmware over the XBee serial link.

Sends the 120 Hz ARCFLIGHT_TILT_SETPOINT (scaled as params/mavlink/arcflight.xml
documents: F in 0.01 N, eta_d 1e-4 rad, rates 1e-3 rad/s, accelerations
0.05 rad/s^2; values beyond the int16 range are clamped and flagged
SATURATED), a HEARTBEAT at 1 Hz and commands (arm, disarm, kill, parameter sets: each
retried until the firmware answers, ground/vehicle_commands.py), and parses
what the firmware sends back (heartbeat, attitude, status, acks, texts,
parameters, debug arrays) into :class:`VehicleView`.

Framing both ways is the firmware's codec (firmware/mavlink_codec.py: pure code the ground may
import): the frames the ground sends are numbered by one sequence counter, and the 120 Hz
setpoint's payload is packed straight from the quantised counts (the message class's own
struct layout), the same bytes as pymavlink's ``pack`` (tests/test_cycle_speedups.py) in less
time (tools/bench_codec.py).  The setpoint's scales and flags are the firmware decoder's (firmware/setpoint.py,
as params/mavlink/arcflight.xml documents them).

On a signed radio (``signing``: the codec's MAVLink 2 signing, ground/flight.py loads the key)
every frame sent is signed, and a frame from the vehicle that is unsigned, wrongly signed or
replayed is dropped before it is read, counted in ``view.rejected`` and logged (logger
``ground.radio``, at most every 5 s); the firmware's own counts of the uplink arrive in its
DEBUG_VECT "SIGN_DROP" (``view.uplink_rejected``).
"""
from __future__ import annotations

import logging
import math
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from firmware.frames import euler_flip_yz, flip_yz
from firmware.mavlink_codec import REJECTIONS, FrameDecoder, FrameEncoder, FrameScanner, Signing
from firmware.setpoint import (ETA_DDOT_SCALE, ETA_DOT_SCALE, ETA_SCALE, F_SCALE, FLAG_HOLD, FLAG_SATURATED,
                               FLAG_YAW_VALID, YAW_SCALE)
from params.mavlink_dialect import ARM_DISARM_FORCE, dialect

from params.radio_timing import RadioTiming

from .clock_sync import TIMESYNC_WINDOW, ClockSync
from .position_loop import VehicleSetpoint
from .vehicle_commands import CommandSender, VehicleCommand

_I16 = 32767
GROUND_SYSID, GROUND_COMPID = 255, 190
VEHICLE_SYSID = 1
log = logging.getLogger("ground.radio")
VEHICLE_LOST_S = 5.0
"""No HEARTBEAT from the firmware (1 Hz) for this long: the vehicle is lost.  MAVLink's heartbeat
protocol: on RF telemetry links a system is considered disconnected when four or five of its 1 Hz
heartbeats are not received (one lost at random on a lossy radio is no loss of the vehicle)."""


def _name(m) -> str:
    n = m.name
    return (n.decode(errors="replace") if isinstance(n, (bytes, bytearray)) else str(n)).rstrip("\x00")


def _q(x: float, scale: float) -> tuple[int, bool]:
    """(count, clamped) of a finite value: beyond int16 (or overflowing the division) it is clamped."""
    q = x / scale
    n = round(q) if math.isfinite(q) else (_I16 + 1 if q > 0 else -_I16 - 1)
    clamped = max(-_I16, min(_I16, n))
    return clamped, clamped != n


#: the scale of each quantised setpoint field, in send order: F_py, F_pz, eta_d, eta_d_dot, eta_d_ddot, yaw, manipulator
_SETPOINT_SCALES = (2 * [F_SCALE] + 3 * [ETA_SCALE] + 3 * [ETA_DOT_SCALE] + 3 * [ETA_DDOT_SCALE]
                    + [YAW_SCALE, ETA_SCALE])


@dataclass
class VehicleView:
    """The ground's picture of the vehicle from its telemetry (seed frames)."""
    t: float | None = None              # ground time of the last message
    heartbeat_t: float | None = None
    armed: bool = False
    custom_mode: int = 0
    system_status: int = 0
    eta: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    servo_us: list = field(default_factory=lambda: [0] * 7)
    spindle_us: int = 0                 # the 8th output: the tool's spindle ESC (0: the vehicle has none)
    theta_hat_L: np.ndarray = field(default_factory=lambda: np.zeros(9))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(5))   # the firmware's B of (4.30)
    cycle: dict = field(default_factory=dict)
    saturated: bool = False
    uplink_drop_pct: float = math.nan   # the firmware's SYS_STATUS drop_rate_comm
    texts: deque = field(default_factory=lambda: deque(maxlen=200))
    acks: deque = field(default_factory=lambda: deque(maxlen=50))
    params: dict = field(default_factory=dict)
    messages: int = 0
    parse_errors: int = 0
    rejected: Counter = field(default_factory=Counter)          # downlink frames dropped, by verdict (ours)
    uplink_rejected: dict = field(default_factory=dict)        # uplink frames the firmware dropped (SIGN_DROP)
    lost: bool = True                   # no firmware HEARTBEAT for VEHICLE_LOST_S (or none yet)


class VehicleLink:
    """MAVLink framing on top of a byte port with ``write(bytes)`` (a serial port, a pty, a test double)."""

    def __init__(self, port, signing: Signing | None = None, thrust_total: float | None = None,
                 radio_timing: RadioTiming | None = None):
        """``signing``: the radio's MAVLink 2 signing (None: an unsigned radio, every frame taken);
        ``thrust_total``: the rotors' total thrust (N), beyond which the firmware refuses a setpoint's
        forces (firmware/setpoint.SetpointLimits): they are saturated to it here, flagged SATURATED;
        ``radio_timing``: the radio's configuration, with which the TIMESYNC offset models the uplink's
        delay (ground/clock_sync.py; None: Cristian's symmetric estimate)."""
        self.port = port
        self.thrust_total = thrust_total
        d = dialect()
        self.d = d
        self.signing = signing
        self.encoder = FrameEncoder(GROUND_SYSID, GROUND_COMPID, signing)
        self._scanner = FrameScanner(d.mavlink_map)
        self._decoder = FrameDecoder(d)
        self._rx = bytearray()
        self.view = VehicleView()
        self._seq = 0
        self._next_heartbeat = self._next_timesync = 0.0
        self.sync = ClockSync(radio_timing)         # firmware clock minus the local clock, from TIMESYNC
        self._burst = 0                             # bytes written since the last heartbeat(): this cycle's
        # the caller's times are on the bus clock; TIMESYNC is measured on this host's clock: the same
        # clock but in a real-time SITL run, where run_realtime gives ground/bus_clock.py's
        self.clock = SameClock()
        self.bytes_out = 0
        self._now = 0.0                             # the newest time the caller gave (feed, heartbeat)
        self.commands = CommandSender(self._transmit_command, self._transmit_param_set)
        self.setpoints_saturated = 0
        self._t_drop_log, self._drops_logged = -math.inf, 0
        self._t_first_check: float | None = None
        self._lost_since: float | None = None       # the last heartbeat before the vehicle was lost
        self._said_never = False
        self.setpoints_not_finite = 0
        cls = d.MAVLink_arcflight_tilt_setpoint_message
        if cls.orders != list(range(len(cls.orders))):
            raise RuntimeError("ARCFLIGHT_TILT_SETPOINT: the wire order differs from the field order; "
                               "VehicleLink.send_setpoint packs in field order")
        self._setpoint_cls, self._setpoint_pack = cls, cls.unpacker.pack

    # ------------------------------------------------------------------ out
    def _send(self, cls, *values) -> int:
        """Frame and send one message of ``cls`` with its field values (constructor order)."""
        return self._write(self.encoder.frame(cls, values))

    def send_setpoint(self, sp: VehicleSetpoint, hold: bool = False, manipulator: float = 0.0,
                      spindle: float = 0.0) -> int:
        """Encode and send one setpoint (and the manipulator angle, rad, and the tool's spindle command,
        -1..1, sent in whole percent; not finite: 0); returns the bytes written.
        A setpoint with a value that is not finite is not sent (0 bytes; counted in
        ``setpoints_not_finite``): its int16 encoding would turn a NaN thrust into 0 N."""
        values = [float(sp.f_py), float(sp.f_pz)]
        for v in (sp.eta_d, sp.eta_d_dot, sp.eta_d_ddot):
            values += v.tolist() if isinstance(v, np.ndarray) else map(float, v)
        values += (float(sp.yaw_mocap), float(manipulator))
        if not all(map(math.isfinite, values)):
            self.setpoints_not_finite += 1
            return 0
        clipped = False
        if self.thrust_total is not None:     # what the rotors can give, as PX4 saturates: never a refused setpoint
            f_py = max(-self.thrust_total, min(self.thrust_total, values[0]))
            f_pz = max(0.0, min(self.thrust_total, values[1]))
            clipped = (f_py, f_pz) != (values[0], values[1])
            values[0], values[1] = f_py, f_pz
        try:                             # all finite and in range: the common case, in one pass
            counts = [round(x / scale) for x, scale in zip(values, _SETPOINT_SCALES)]
            sat = not -_I16 <= min(counts) <= max(counts) <= _I16
        except (ValueError, OverflowError):
            sat = True
        if sat:
            counts, flagged = zip(*(_q(x, scale) for x, scale in zip(values, _SETPOINT_SCALES)))
            sat = any(flagged)
        sat = sat or clipped
        flags = FLAG_YAW_VALID | (FLAG_SATURATED if sat else 0) | (FLAG_HOLD if hold else 0)
        self.setpoints_saturated += sat
        # the capture time on the firmware's clock, so that it can match the relayed yaw to its own
        # AHRS history (4.5.1); in SITL lockstep both clocks are the sim's and the offset is ~0
        time_us = self.vehicle_us(sp.t)
        # wire order = field order (checked in __init__): time_us, F_py, F_pz, eta_d[3], eta_d_dot[3],
        # eta_d_ddot[3], yaw_mocap, flags, seq, manipulator, spindle
        pct = max(-100, min(100, round(100.0 * spindle))) if math.isfinite(spindle) else 0
        payload = self._setpoint_pack(time_us, *counts[:12], flags, self._seq & 0xFF, counts[12], pct)
        self._seq += 1
        return self._write(self.encoder.frame_payload(self._setpoint_cls, payload))

    def _write(self, frame: bytes) -> int:
        n = self.port.write(frame)    # what the radio's buffer took (the lockstep DONE counts exactly that)
        self.encoder.seq = (self.encoder.seq + 1) % 256
        self.bytes_out += n
        self._burst += n
        return n

    def heartbeat(self, now: float) -> int:
        """Call every cycle, after its setpoint: commands that timed out are resent; a GCS heartbeat at 1 Hz;
        a TIMESYNC request at 10 Hz until TIMESYNC_WINDOW answers are in (the offset settles within a
        second of the start), then at 1 Hz.  The request is the last write of the cycle's burst (whose
        transit the offset models)."""
        self._now = max(self._now, now)
        self.commands.poll(now)
        n = 0
        d = self.d
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            n += self._send(d.MAVLink_heartbeat_message, d.MAV_TYPE_GCS, d.MAV_AUTOPILOT_INVALID, 0, 0,
                            d.MAV_STATE_ACTIVE, 3)
        if now >= self._next_timesync:
            self._next_timesync = now + (1.0 if self.sync.answers == TIMESYNC_WINDOW else 0.1)
            ts1 = max(1, round(self.clock.local_now(now) * 1e9))
            n += self._send(d.MAVLink_timesync_message, 0, ts1)
            self.sync.sent(ts1, self.clock.local_now(now), self._burst)
        self.sync.wrote(self.clock.local_now(now), self._burst)
        self._burst = 0
        return n

    @property
    def clock_offset_s(self) -> float | None:
        """The firmware's clock minus this host's (s), from TIMESYNC; None before the first answer."""
        return self.sync.offset_s

    def vehicle_us(self, t: float) -> int:
        """Bus-clock time ``t`` (a capture time) on the vehicle's clock, us, low 32 bits."""
        return round((self.clock.to_local(t) + (self.clock_offset_s or 0.0)) * 1e6) & 0xFFFFFFFF

    def _transmit_command(self, command: int, confirmation: int, params: tuple) -> None:
        self._send(self.d.MAVLink_command_long_message, VEHICLE_SYSID, 1, command, confirmation, *params)

    def _transmit_param_set(self, name: str, value: float) -> None:
        self._send(self.d.MAVLink_param_set_message, VEHICLE_SYSID, 1, name.encode(), float(value),
                   self.d.MAV_PARAM_TYPE_REAL32)

    def command(self, command: int, *params: float, what: str = "") -> VehicleCommand:
        """COMMAND_LONG to the firmware, resent until it answers (its outcome() says how it ended)."""
        return self.commands.send(command, params, self._now, what)

    def arm(self, force: bool = False) -> VehicleCommand:
        return self.command(self.d.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, float(ARM_DISARM_FORCE) if force else 0.0,
                            what="Arm")

    def disarm(self, force: bool = False) -> VehicleCommand:
        return self.command(self.d.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, float(ARM_DISARM_FORCE) if force else 0.0,
                            what="Disarm")

    def kill(self) -> VehicleCommand:
        return self.command(self.d.MAV_CMD_DO_FLIGHTTERMINATION, 1.0, what="Flight termination")

    def request_params(self) -> int:
        return self._send(self.d.MAVLink_param_request_list_message, VEHICLE_SYSID, 1)

    def param_set(self, name: str, value: float) -> VehicleCommand:
        """PARAM_SET to the firmware, resent until its PARAM_VALUE of ``name`` comes back."""
        return self.commands.param_set(name, float(value), self._now)

    def check_lost(self, now: float) -> str | None:
        """Update ``view.lost`` at ``now`` (call every cycle): lost when the firmware's last HEARTBEAT
        is older than VEHICLE_LOST_S, or none has come yet.  Returns a sentence when the vehicle is lost
        or found again, and once if none has come within VEHICLE_LOST_S of the first call; else None."""
        v = self.view
        if self._t_first_check is None:
            self._t_first_check = now
        heard = v.heartbeat_t
        if heard is not None and now - heard <= VEHICLE_LOST_S:
            if not v.lost:
                return None
            v.lost = False
            since, self._lost_since = self._lost_since, None
            return None if since is None else f"vehicle link regained: firmware heartbeat after {now - since:.1f} s"
        if not v.lost:
            v.lost, self._lost_since = True, heard
            return (f"vehicle lost: no heartbeat from the firmware for {now - heard:.1f} s "
                    f"({'armed' if v.armed else 'disarmed'} when last heard)")
        if heard is None and not self._said_never and now - self._t_first_check > VEHICLE_LOST_S:
            self._said_never = True
            return f"vehicle lost: no heartbeat from the firmware within {VEHICLE_LOST_S:.0f} s of start"
        return None

    # ------------------------------------------------------------------ in
    def feed(self, data: bytes, now: float) -> list:
        """Parse bytes from the vehicle; returns the messages.  Junk runs, bad CRCs, unknown
        message ids and values no firmware sends (a non-finite attitude or count) are counted in
        ``view.parse_errors`` (the scanner resynchronises after each),
        frames that fail the signature check in ``view.rejected``."""
        if not data:
            return []
        self._now = max(self._now, now)
        v = self.view
        self._rx += data
        scan = self._scanner
        before = scan.errors + scan.unknown
        frames = scan.scan(self._rx)
        v.parse_errors += scan.errors + scan.unknown - before
        if self.signing is not None and frames:
            frames = self._authentic(frames, now)
        msgs = [self._decoder.decode(f) for f in frames]
        for m in msgs:
            kind = m.get_type()
            if m.get_srcSystem() != VEHICLE_SYSID:
                continue
            v.messages += 1
            v.t = now
            if kind == "TIMESYNC":
                self.sync.answer(m.ts1, m.tc1, self.clock.local_now(now))
            elif kind == "HEARTBEAT":
                v.heartbeat_t = now
                v.armed = bool(m.base_mode & self.d.MAV_MODE_FLAG_SAFETY_ARMED)
                v.custom_mode, v.system_status = m.custom_mode, m.system_status
                self.commands.on_armed(v.armed)
            elif kind == "ATTITUDE":
                if not all(map(math.isfinite, (m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed))):
                    v.parse_errors += 1         # no firmware sends one (its estimate is checked): dropped, counted
                    continue
                v.eta = euler_flip_yz((m.roll, m.pitch, m.yaw))
                v.omega = flip_yz((m.rollspeed, m.pitchspeed, m.yawspeed))
            elif kind == "SERVO_OUTPUT_RAW":
                v.servo_us = [m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw, m.servo5_raw,
                              m.servo6_raw, m.servo7_raw]
                v.spindle_us = m.servo8_raw
            elif kind == "STATUSTEXT":
                v.texts.append((now, m.severity, m.text))
            elif kind == "COMMAND_ACK":
                v.acks.append((now, m.command, m.result))
                self.commands.on_ack(m.command, m.result, now)
            elif kind == "PARAM_VALUE":
                v.params[m.param_id] = m.param_value
                self.commands.on_param(m.param_id, m.param_value)
            elif kind == "DEBUG_FLOAT_ARRAY" and _name(m) == "THETA_L":
                v.theta_hat_L = np.array(m.data[:9])
                v.wrench = np.array(m.data[9:14])
            elif kind == "DEBUG_VECT" and _name(m) == "CYCLE_US":
                v.cycle.update(p50_us=m.x, p99_us=m.y, max_us=m.z)
            elif kind == "DEBUG_VECT" and _name(m) == "SIGN_DROP":
                counts = (m.x, m.y, m.z)
                if all(math.isfinite(c) and c >= 0 for c in counts):
                    v.uplink_rejected = dict(zip(REJECTIONS, map(int, counts)))
                else:                           # a NaN count raised out of feed: dropped, counted
                    v.parse_errors += 1
            elif kind == "SYS_STATUS":
                v.saturated = bool(m.errors_count4)
                v.uplink_drop_pct = m.drop_rate_comm / 100.0
                v.cycle["overruns"] = m.errors_count1
        return msgs

    def _authentic(self, frames: list, now: float) -> list:
        """The frames that pass the signature check; the others counted (and logged, at most every 5 s)."""
        rejected = self.view.rejected
        kept = self.signing.authentic(frames, rejected)
        dropped = sum(rejected.values())
        if dropped > self._drops_logged and now - self._t_drop_log >= 5.0:
            self._t_drop_log, self._drops_logged = now, dropped
            log.warning("dropped %d frames from the radio: %s (a wrong key on one end shows as bad_signature)",
                        dropped, ", ".join(f"{rejected[r]} {r}" for r in REJECTIONS))
        return kept


class SameClock:
    """The bus clock is this host's clock (lockstep SITL: both are simulation time; hardware: both the
    monotonic clock); ground/bus_clock.py's BusClock has the same two methods."""

    @staticmethod
    def to_local(t_bus: float) -> float:
        return t_bus

    @staticmethod
    def local_now(now_bus: float) -> float:
        return now_bus
