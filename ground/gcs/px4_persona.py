"""PX4's MAVLink persona: what MAVSDK, MAVProxy and QGroundControl expect an autopilot to say.

Pure logic, no sockets: :class:`Px4Persona` turns a received MAVLink message into replies
(:class:`Reply`) and builds the telemetry messages the endpoint streams, from a
:class:`~ground.gcs.backend.VehicleBackend`.  The conventions are PX4's (v1.14/1.15):

- HEARTBEAT: MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4, base_mode = CUSTOM_MODE_ENABLED (+ SAFETY_ARMED,
  + PX4's MANUAL_INPUT/STABILIZE/GUIDED/AUTO flags per mode), custom_mode = main << 16 | sub << 24.
- Frames: MAVLink's NED (position, velocity) and FRD (body rates); the backend already gives NED.
- Global position = local NED + a configured geodetic origin (the fixed fake home), as PX4 does
  with a vision-only EKF and a set origin; there is no GNSS receiver.
- Commands get a COMMAND_ACK each; every refusal also gets a STATUSTEXT and a log line.
- Offboard: a switch needs the switching client's own SET_POSITION_TARGET_LOCAL_NED stream
  (> offboard_min_rate_hz, for offboard_warmup_s); when it stops for COM_OF_LOSS_T the
  vehicle holds (AUTO_LOITER) and says so.
- Control ownership (several GCS at once): the client whose flight command was last accepted
  owns the vehicle until it disarms.  Flight commands (arm, takeoff, mode changes, offboard,
  its setpoints) from anyone else are DENIED with the owner's id.  Safety commands -- HOLD
  (AUTO_LOITER), LAND, disarm, kill, flight termination -- are accepted from anyone and make
  the sender the owner: that is how a second GCS takes the vehicle over.
- arcflight's extensions, each on a standard message: the independent roll as the roll of
  SET_ATTITUDE_TARGET in OFFBOARD; the manipulator and the drilling force as actuators 1 and 2
  of MAV_CMD_DO_SET_ACTUATOR; the loops' timing and the allocation's saturation as
  NAMED_VALUE_FLOATs (docs/gcs.md).
"""
from __future__ import annotations

import logging
import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from firmware.frames import quat_from_rot, rot_be

if TYPE_CHECKING:
    from ground.gcs.backend import VehicleBackend, VehicleStatus

log = logging.getLogger("ground.gcs")

M = mavlink


class MainMode(IntEnum):
    """PX4_CUSTOM_MAIN_MODE (px4_custom_mode.h)."""
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7
    RATTITUDE = 8


class AutoSubMode(IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO (px4_custom_mode.h)."""
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6
    RTGS = 7
    FOLLOW_TARGET = 8
    PRECLAND = 9


AUTO_LOITER = (MainMode.AUTO, AutoSubMode.LOITER)
AUTO_TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
AUTO_LAND = (MainMode.AUTO, AutoSubMode.LAND)
OFFBOARD = (MainMode.OFFBOARD, 0)

#: every (main, sub) pair PX4 defines; anything else is an unknown mode and refused.
KNOWN_MODES = frozenset(
    [(int(m), 0) for m in MainMode if m is not MainMode.AUTO]
    + [(int(MainMode.POSCTL), 1)]                                  # POSCTL_ORBIT
    + [(int(MainMode.AUTO), int(s)) for s in AutoSubMode])

#: PX4 arms/kills with COMPONENT_ARM_DISARM param2 = 21196 ("force").
FORCE_MAGIC = 21196.0

_MODE_FLAGS = {   # PX4's get_mavlink_mode_state: base_mode flags besides CUSTOM_MODE_ENABLED
    MainMode.MANUAL: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
    MainMode.ALTCTL: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
    MainMode.POSCTL: (M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                      | M.MAV_MODE_FLAG_GUIDED_ENABLED),
    MainMode.AUTO: M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED,
    MainMode.OFFBOARD: (M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
                        | M.MAV_MODE_FLAG_GUIDED_ENABLED),
    MainMode.ACRO: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MainMode.STABILIZED: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
    MainMode.RATTITUDE: M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED,
}

#: AUTOPILOT_VERSION.capabilities: what a MAVSDK/QGC client may rely on.
CAPABILITIES = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)

#: default stream rates per link, Hz (PX4 SITL's are similar; SET_MESSAGE_INTERVAL changes them).
DEFAULT_RATES_HZ = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 30.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 30.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 30.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    M.MAVLINK_MSG_ID_ALTITUDE: 10.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,      # the set in NAMED_VALUES, all at once
}

#: NAMED_VALUE_FLOAT names (<= 10 chars) -> what of VehicleStatus they carry.
NAMED_VALUES = {
    "FW_CYC_P50": lambda st: st.loops.firmware_cycle_p50_us,     # us, the 300 Hz onboard cycle
    "FW_CYC_P99": lambda st: st.loops.firmware_cycle_p99_us,
    "FW_CYC_MAX": lambda st: st.loops.firmware_cycle_max_us,
    "FW_OVERRUN": lambda st: float(st.loops.firmware_overruns),   # cycles over budget since boot
    "GND_CYC_US": lambda st: st.loops.ground_cycle_us,            # us, the 120 Hz ground cycle
    "ALLOC_SAT": lambda st: float(st.loops.saturated),            # 1: wrench not achievable
    "TOOL_ARM": lambda st: math.degrees(st.tool.arm_angle_rad) if st.tool else math.nan,   # deg
    "TOOL_F": lambda st: st.tool.force_n if st.tool else math.nan,                         # N
    "RADIO_UP": lambda st: st.radio.uplink_drop_pct if st.radio else math.nan,    # % frames lost
    "RADIO_DOWN": lambda st: st.radio.downlink_drop_pct if st.radio else math.nan,
}
FIRMWARE_PERIOD_US = 1e6 / 300.0     # SYS_STATUS.load = the onboard cycle's median share of it
MAX_STREAM_RATE_HZ = 100.0
#: SET_POSITION_TARGET_LOCAL_NED frames PX4's offboard takes (positions)
SETPOINT_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED,
                   M.MAV_FRAME_BODY_OFFSET_NED)

EARTH_RADIUS_M = 6371000.0     # PX4's CONSTANTS_RADIUS_OF_EARTH
_FLIGHT_COMMANDS_SAFE = "HOLD, LAND, disarm or kill take over"


def custom_mode(main: int, sub: int) -> int:
    """PX4's custom_mode word: main mode in byte 2, sub mode in byte 3."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def decode_custom_mode(word: int) -> tuple[int, int]:
    """(main, sub) of a PX4 custom_mode word (inverse of :func:`custom_mode`)."""
    return (int(word) >> 16) & 0xFF, (int(word) >> 24) & 0xFF


def mode_name(main: int, sub: int) -> str:
    """Readable PX4 mode name, e.g. 'AUTO_LOITER', 'OFFBOARD', 'unknown 9/0'."""
    if (main, sub) not in KNOWN_MODES:
        return f"unknown {main}/{sub}"
    if main == MainMode.AUTO:
        return f"AUTO_{AutoSubMode(sub).name}"
    return MainMode(main).name + ("_ORBIT" if sub else "")


class _ProtocolVersionMessage(M.MAVLink_message):
    """PROTOCOL_VERSION (#300): in the MAVLink spec, missing from pymavlink's generated dialects."""
    id = 300
    msgname = "PROTOCOL_VERSION"
    fieldnames = ["version", "min_version", "max_version", "spec_version_hash", "library_version_hash"]
    crc_extra = 217
    unpacker = struct.Struct("<HHH8s8s")

    def __init__(self, version: int = 200, min_version: int = 100, max_version: int = 200):
        M.MAVLink_message.__init__(self, self.id, self.msgname)
        self._fieldnames = self.fieldnames
        self.version, self.min_version, self.max_version = version, min_version, max_version
        self.spec_version_hash = self.library_version_hash = bytes(8)

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        return self._pack(mav, self.crc_extra, self.unpacker.pack(
            self.version, self.min_version, self.max_version, self.spec_version_hash,
            self.library_version_hash), force_mavlink1=force_mavlink1)


@dataclass(frozen=True)
class PersonaConfig:
    """What the persona says about itself; the defaults are PX4 SITL's where PX4 has one."""
    sysid: int = 1
    compid: int = M.MAV_COMP_ID_AUTOPILOT1
    origin_lat_deg: float = 47.397742     # geodetic origin of local NED = the fixed home (PX4 SITL's)
    origin_lon_deg: float = 8.545594
    origin_alt_m: float = 488.0           # AMSL
    takeoff_alt_range_m: tuple[float, float] = (0.3, 3.0)   # relative to home; the mocap volume's ceiling
    mis_takeoff_alt_m: float = 1.0        # MIS_TAKEOFF_ALT default
    com_of_loss_t_s: float = 1.0          # COM_OF_LOSS_T default (PX4's)
    offboard_min_rate_hz: float = 2.0     # a setpoint stream slower than this is "not streaming"
    offboard_warmup_s: float = 0.5        # stream age required before the OFFBOARD switch (0: PX4's one-setpoint rule)
    text_interval_s: float = 1.0          # a repeated refusal of one kind is re-announced at most this often


@dataclass
class Reply:
    """What one received message causes: messages back to its sender, to every link, and
    stream-rate changes for the sender's link (msg id -> Hz; 0 stops; None restores default)."""
    to_sender: list = field(default_factory=list)
    to_all: list = field(default_factory=list)
    rates: dict = field(default_factory=dict)

    def extend(self, other: "Reply") -> "Reply":
        self.to_sender += other.to_sender
        self.to_all += other.to_all
        self.rates.update(other.rates)
        return self


@dataclass(frozen=True)
class _PersonaParam:
    value: float | int
    lo: float
    hi: float
    writable: bool = True


class OffboardStream:
    """One client's SET_POSITION_TARGET_LOCAL_NED stream, timed by arrival (`now`)."""

    def __init__(self, min_rate_hz: float):
        self.max_gap_s = 1.0 / min_rate_hz
        self.first_t: float | None = None
        self.last_t: float | None = None
        self.position_ned: tuple[float, float, float] | None = None
        self.yaw: float | None = None

    def add(self, t: float, position_ned, yaw: float | None) -> None:
        if self.last_t is None or t - self.last_t > self.max_gap_s:
            self.first_t = t                       # a gap: the stream starts over
        self.last_t = t
        self.position_ned, self.yaw = tuple(position_ned), yaw

    def ready(self, now: float, warmup_s: float) -> tuple[bool, str]:
        """(ok, reason): streaming now and for at least warmup_s."""
        if self.last_t is None or now - self.last_t > self.max_gap_s:
            return False, f"no setpoint stream (>{1.0 / self.max_gap_s:.0f} Hz)"
        age = self.last_t - self.first_t
        if age < warmup_s:
            return False, f"setpoints for {age:.2f}s, need {warmup_s:.2f}s"
        return True, ""

    def silent_for(self, now: float) -> float:
        return math.inf if self.last_t is None else now - self.last_t


def _source(msg) -> tuple[int, int]:
    return msg.get_srcSystem(), msg.get_srcComponent()


def _finite(*xs: float) -> bool:
    return all(math.isfinite(x) for x in xs)


class Px4Persona:
    """PX4's MAVLink behaviour over a vehicle backend (see the module docstring for the rules)."""

    def __init__(self, backend: "VehicleBackend", config: PersonaConfig = PersonaConfig()):
        self.backend = backend
        self.config = config
        lo, hi = config.takeoff_alt_range_m
        self._params: dict[str, _PersonaParam] = {
            "MIS_TAKEOFF_ALT": _PersonaParam(float(config.mis_takeoff_alt_m), lo, hi),
            "COM_OF_LOSS_T": _PersonaParam(float(config.com_of_loss_t_s), 0.1, 60.0),
            "MAV_SYS_ID": _PersonaParam(int(config.sysid), 1, 255, writable=False),
            "SYS_HITL": _PersonaParam(0, 0, 0, writable=False),
        }
        clash = set(self._params) & set(backend.list_params())
        if clash:
            raise ValueError(f"backend params {sorted(clash)} clash with the persona's own")
        self.owner: tuple[int, int] | None = None         # who flies the vehicle (see module doc)
        self.failsafe = False                             # offboard loss latched until a new mode command
        self._streams: dict[tuple[int, int], OffboardStream] = {}
        self._last_text: dict[tuple, float] = {}
        self._t0: float | None = None
        self._commands: dict[int, Callable] = {
            M.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            M.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            M.MAV_CMD_NAV_LAND: self._cmd_land,
            M.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            M.MAV_CMD_DO_FLIGHTTERMINATION: self._cmd_terminate,
            M.MAV_CMD_DO_SET_ACTUATOR: self._cmd_set_actuator,
            M.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            M.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_message_interval,
            M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_capabilities,
            M.MAV_CMD_REQUEST_PROTOCOL_VERSION: self._cmd_protocol_version,
        }
        self._builders: dict[int, Callable] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position,
            M.MAVLINK_MSG_ID_ALTITUDE: self._altitude,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: self._autopilot_version,
            M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: self._named_values,
            300: lambda now, st: _ProtocolVersionMessage(),
        }

    # ------------------------------------------------------------------ inbound
    def is_for_vehicle(self, msg) -> bool:
        """True if the message addresses this vehicle (or everyone)."""
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        return ts in (0, self.config.sysid) and tc in (0, self.config.compid)

    def handle(self, msg, now: float) -> Reply:
        """Replies to one received message (already known to be for this vehicle)."""
        self._clock(now)
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            return self._command(msg, now, [msg.param1, msg.param2, msg.param3, msg.param4,
                                            msg.param5, msg.param6, msg.param7], frame=None)
        if kind == "COMMAND_INT":
            return self._command(msg, now, [msg.param1, msg.param2, msg.param3, msg.param4,
                                            float(msg.x), float(msg.y), msg.z], frame=msg.frame)
        if kind == "SET_MODE":
            main, sub = decode_custom_mode(msg.custom_mode)
            result, text, reply = self._set_mode(_source(msg), msg.base_mode, main, sub, now)
            return reply.extend(self._ack(msg, M.MAV_CMD_DO_SET_MODE, result, text))
        if kind == "SET_POSITION_TARGET_LOCAL_NED":
            return self._setpoint(msg, now)
        if kind == "SET_ATTITUDE_TARGET":
            return self._roll_target(msg, now)
        if kind == "TIMESYNC":
            if msg.tc1 != 0:
                return Reply()                        # a reply to someone's request, not a request
            return Reply(to_sender=[M.MAVLink_timesync_message(tc1=int(now * 1e9), ts1=msg.ts1)])
        if kind == "PARAM_REQUEST_LIST":
            table = self._param_table()
            return Reply(to_sender=[self._param_value(n, v, i, len(table))
                                    for i, (n, v) in enumerate(table.items())])
        if kind == "PARAM_REQUEST_READ":
            return self._param_read(msg)
        if kind == "PARAM_SET":
            return self._param_set(msg)
        if kind == "MISSION_REQUEST_LIST":              # no missions: say so, as PX4 does when empty
            return Reply(to_sender=[M.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type)])
        return Reply()

    def tick(self, now: float) -> Reply:
        """Time-driven rules: offboard loss -> hold; ownership ends when disarmed."""
        self._clock(now)
        take_texts = getattr(self.backend, "take_texts", None)
        relayed = Reply(to_all=[self._statustext(sev, text) for sev, text in take_texts()] if take_texts else [])
        st = self.backend.status()
        if not st.armed:
            self.owner, self.failsafe = None, False
            return relayed
        if (st.main_mode, st.sub_mode) == OFFBOARD and self.owner is not None:
            stream = self._streams.get(self.owner)
            silent = stream.silent_for(now) if stream else math.inf
            loss_t = float(self._params["COM_OF_LOSS_T"].value)
            if silent > loss_t:
                ok, reason = self.backend.hold()
                st = self.backend.status()
                self.failsafe = True
                text = "Offboard lost: holding" if ok else f"Offboard lost, hold failed: {reason}"
                log.warning("offboard setpoints silent %.2fs > COM_OF_LOSS_T %.2fs: %s", silent, loss_t, text)
                return relayed.extend(Reply(to_all=[self._statustext(M.MAV_SEVERITY_CRITICAL, text),
                                                    self._heartbeat(None, st)]))
        return relayed

    # ------------------------------------------------------------------ telemetry
    def can_build(self, msg_id: int) -> bool:
        return msg_id in self._builders

    def build(self, msg_id: int, now: float, status: "VehicleStatus | None" = None) -> list:
        """The messages of `msg_id` as the vehicle would send them now (one, or a set of named values)."""
        self._clock(now)
        out = self._builders[msg_id](now, status if status is not None else self.backend.status())
        return out if isinstance(out, list) else [out]

    def _clock(self, now: float) -> None:
        if self._t0 is None:
            self._t0 = now

    def _boot_ms(self, now: float) -> int:
        return int((now - self._t0) * 1000) & 0xFFFFFFFF

    def _heartbeat(self, now, st):
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | _MODE_FLAGS.get(st.main_mode, 0)
        if st.armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        return M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                           custom_mode(st.main_mode, st.sub_mode),
                                           self._system_status(st), 3)

    def _system_status(self, st) -> int:
        if st.armed and (self.failsafe or not st.health.all_ok()):
            return M.MAV_STATE_CRITICAL
        return M.MAV_STATE_ACTIVE if st.armed else M.MAV_STATE_STANDBY

    def _sys_status(self, now, st):
        """Sensor bits as MAVSDK's telemetry reads them (telemetry_impl.cpp process_sys_status):
        gyro/accel/mag health -> calibration ok; VISION_POSITION (mocap) -> local position ok;
        GPS -> global position ok, which here means "local position + configured origin"
        (MAVSDK keys is_global_position_ok on that bit only); PREARM_CHECK -> armable."""
        h = st.health
        global_ok = h.local_position_ok      # origin is always configured
        bits = [(M.MAV_SYS_STATUS_SENSOR_3D_GYRO, h.gyro_ok), (M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, h.accel_ok),
                (M.MAV_SYS_STATUS_SENSOR_3D_MAG, h.mag_ok),
                (M.MAV_SYS_STATUS_SENSOR_VISION_POSITION, h.local_position_ok),
                (M.MAV_SYS_STATUS_SENSOR_GPS, global_ok),
                (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, h.gyro_ok and h.accel_ok),
                (M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, True),
                (M.MAV_SYS_STATUS_SENSOR_BATTERY, h.battery_ok),
                (M.MAV_SYS_STATUS_PREARM_CHECK, h.prearm_ok and not st.armed)]
        present = 0
        healthy = 0
        for bit, ok in bits:
            present |= bit
            healthy |= bit if ok else 0
        b = st.battery
        mv = int(b.voltage_v * 1000) if math.isfinite(b.voltage_v) else 0xFFFF
        ca = int(b.current_a * 100) if math.isfinite(b.current_a) else -1
        pct = int(round(b.remaining * 100)) if math.isfinite(b.remaining) else -1
        p50 = st.loops.firmware_cycle_p50_us
        load = min(1000, round(1000 * p50 / FIRMWARE_PERIOD_US)) if math.isfinite(p50) else 0
        up = st.radio.uplink_drop_pct if st.radio is not None else math.nan
        drop = min(10000, round(100 * up)) if math.isfinite(up) else 0     # the autopilot's receive side
        return M.MAVLink_sys_status_message(present, present, healthy, load, mv, ca, pct, drop, 0, 0, 0, 0, 0)

    def _named_values(self, now, st) -> list:
        boot = self._boot_ms(now)
        return [M.MAVLink_named_value_float_message(boot, name.encode(), float(get(st)))
                for name, get in NAMED_VALUES.items()]

    def _extended_sys_state(self, now, st):
        return M.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, st.landed_state)

    def _attitude(self, now, st):
        (r, p, y), (wr, wp, wy) = st.attitude_rpy, st.rates_frd
        return M.MAVLink_attitude_message(self._boot_ms(now), r, p, y, wr, wp, wy)

    def _attitude_quaternion(self, now, st):
        q = quat_from_rot(rot_be(*st.attitude_rpy))       # ZYX Euler -> [w, x, y, z], NED/FRD
        wr, wp, wy = st.rates_frd
        return M.MAVLink_attitude_quaternion_message(self._boot_ms(now), *(float(c) for c in q),
                                                     wr, wp, wy, [0.0, 0.0, 0.0, 0.0])

    def _local_position(self, now, st):
        return M.MAVLink_local_position_ned_message(self._boot_ms(now), *st.position_ned, *st.velocity_ned)

    def geodetic(self, position_ned) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a local NED point: equirectangular projection about
        the origin (within 1 mm of PX4's azimuthal-equidistant one inside a 100 m room)."""
        n, e, d = position_ned
        c = self.config
        lat = c.origin_lat_deg + math.degrees(n / EARTH_RADIUS_M)
        lon = c.origin_lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(c.origin_lat_deg))))
        return lat, lon, c.origin_alt_m - d

    def _global_position(self, now, st):
        lat, lon, alt = self.geodetic(st.position_ned)
        vn, ve, vd = st.velocity_ned
        hdg = int(round(math.degrees(st.attitude_rpy[2]) * 100)) % 36000
        return M.MAVLink_global_position_int_message(
            self._boot_ms(now), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(-st.position_ned[2] * 1000)), int(vn * 100), int(ve * 100), int(vd * 100), hdg)

    def _altitude(self, now, st):
        up = -st.position_ned[2]
        amsl = self.config.origin_alt_m + up
        return M.MAVLink_altitude_message(int((now - self._t0) * 1e6), amsl, amsl, up, up,
                                          float("nan"), up)

    def _home_position(self, now, st):
        c = self.config
        return M.MAVLink_home_position_message(
            int(round(c.origin_lat_deg * 1e7)), int(round(c.origin_lon_deg * 1e7)), int(round(c.origin_alt_m * 1000)),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, int((now - self._t0) * 1e6))

    def _autopilot_version(self, now, st):
        sw = (1 << 24) | (15 << 16) | (0 << 8) | 255          # reports "1.15.0 release" to version checks
        return M.MAVLink_autopilot_version_message(CAPABILITIES, sw, sw, 0, 0, [0] * 8, [0] * 8, [0] * 8,
                                                   0, 0, self.config.sysid, [0] * 18)

    # ------------------------------------------------------------------ commands
    def _command(self, msg, now, p: list[float], frame) -> Reply:
        handler = self._commands.get(msg.command)
        if handler is None:
            name = M.enums["MAV_CMD"][msg.command].name if msg.command in M.enums["MAV_CMD"] else str(msg.command)
            return self._ack(msg, msg.command, M.MAV_RESULT_UNSUPPORTED, f"Unsupported: {name[8:] or name}")
        result, text, reply = handler(_source(msg), p, frame, now)
        return reply.extend(self._ack(msg, msg.command, result, text))

    def _ack(self, msg, command: int, result: int, text: str) -> Reply:
        src = _source(msg)
        reply = Reply(to_sender=[M.MAVLink_command_ack_message(command, result, 0, 0, *src)])
        if result != M.MAV_RESULT_ACCEPTED:
            log.warning("refused command %d from %d/%d: %s", command, *src, text)
            reply.to_all.append(self._statustext(M.MAV_SEVERITY_WARNING, text))
        return reply

    def _authorize(self, src, safety: bool) -> str:
        """'' if src may fly the vehicle now, else the reason it may not."""
        if safety or self.owner is None or self.owner == src:
            return ""
        return f"denied: {self.owner[0]}/{self.owner[1]} in control"

    def _accepted(self, src) -> tuple[int, str, Reply]:
        """A flight command went through: src owns the vehicle; everyone hears the new state now
        (a heartbeat at once, not at the next 1 Hz tick)."""
        self.owner, self.failsafe = src, False
        return M.MAV_RESULT_ACCEPTED, "", Reply(to_all=[self._heartbeat(None, self.backend.status())])

    def _backend_result(self, src, ok: bool, reason: str):
        return self._accepted(src) if ok else (M.MAV_RESULT_DENIED, reason, Reply())

    def _cmd_arm_disarm(self, src, p, frame, now):
        force = abs(p[1] - FORCE_MAGIC) < 0.5
        if p[0] > 0.5:
            denied = self._authorize(src, safety=False)
            if denied:
                return M.MAV_RESULT_DENIED, f"Arm {denied}", Reply()
            return self._backend_result(src, *self.backend.arm(force))
        return self._backend_result(src, *self.backend.disarm(force))

    def _cmd_takeoff(self, src, p, frame, now):
        alt = p[6]
        if not math.isfinite(alt):
            rel = float(self._params["MIS_TAKEOFF_ALT"].value)
        elif frame in (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            rel = alt
        elif frame in (None, M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            rel = alt - self.config.origin_alt_m                  # PX4: param7 is AMSL
        else:
            return M.MAV_RESULT_DENIED, f"Takeoff frame {frame} unsupported", Reply()
        return self._takeoff(src, rel)

    def _takeoff(self, src, rel: float):
        lo, hi = self.config.takeoff_alt_range_m
        if not lo <= rel <= hi:
            return M.MAV_RESULT_DENIED, f"Takeoff alt {rel:.2f}m outside [{lo:g}, {hi:g}]m", Reply()
        denied = self._authorize(src, safety=False)
        if denied:
            return M.MAV_RESULT_DENIED, f"Takeoff {denied}", Reply()
        return self._backend_result(src, *self.backend.takeoff(rel))

    def _cmd_land(self, src, p, frame, now):
        return self._backend_result(src, *self.backend.land())

    def _cmd_terminate(self, src, p, frame, now):
        if p[0] <= 0.5:
            return M.MAV_RESULT_ACCEPTED, "", Reply()
        self.backend.kill()
        log.warning("flight termination by %d/%d", *src)
        return (M.MAV_RESULT_ACCEPTED, "", Reply(to_all=[self._statustext(M.MAV_SEVERITY_EMERGENCY,
                                                                          "Flight termination active")]))

    def _cmd_set_actuator(self, src, p, frame, now):
        """MAV_CMD_DO_SET_ACTUATOR as PX4 reads it: p1..p6 normalized -1..1 (NaN: unchanged), p7 the
        index of the set of six.  arcflight maps set 0: actuator 1 = the manipulator (-1..1 over its
        angle range), actuator 2 = the drilling force (0..1 of the vehicle's maximum push).  Setting
        the force to 0 is a safety command (anyone may); the rest are flight commands."""
        if not math.isfinite(p[6]) or round(p[6]) != 0:
            return M.MAV_RESULT_DENIED, f"Actuator set {p[6]:g} not mapped (only 0)", Reply()
        for i, x in enumerate(p[2:6], start=3):
            if not math.isnan(x):
                return M.MAV_RESULT_DENIED, f"Actuator {i} not mapped (1 arm, 2 force)", Reply()
        arm, force = (None if math.isnan(x) else x for x in p[:2])
        if arm is not None and not -1.0 <= arm <= 1.0:
            return M.MAV_RESULT_DENIED, f"Arm {arm:g} outside [-1, 1]", Reply()
        if force is not None and not 0.0 <= force <= 1.0:
            return M.MAV_RESULT_DENIED, f"Tool force {force:g} outside [0, 1]", Reply()
        if arm is None and force is None:
            return M.MAV_RESULT_ACCEPTED, "", Reply()
        denied = self._authorize(src, safety=arm is None and force == 0.0)
        if denied:
            return M.MAV_RESULT_DENIED, f"Actuators {denied}", Reply()
        set_tool = getattr(self.backend, "set_tool", None)
        if set_tool is None:
            return M.MAV_RESULT_UNSUPPORTED, "No actuators on this vehicle", Reply()
        return self._backend_result(src, *set_tool(arm, force))

    def _cmd_set_mode(self, src, p, frame, now):
        return self._set_mode(src, int(p[0]), int(p[1]), int(p[2]), now)

    def _set_mode(self, src, base_mode: int, main: int, sub: int, now: float):
        if not base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return M.MAV_RESULT_DENIED, "Mode: set CUSTOM_MODE_ENABLED", Reply()
        if (main, sub) not in KNOWN_MODES:
            return M.MAV_RESULT_DENIED, f"Unknown PX4 mode {main}/{sub}", Reply()
        if (main, sub) == AUTO_LOITER:
            return self._backend_result(src, *self.backend.hold())
        if (main, sub) == AUTO_LAND:
            return self._backend_result(src, *self.backend.land())
        if (main, sub) == AUTO_TAKEOFF:
            return self._takeoff(src, float(self._params["MIS_TAKEOFF_ALT"].value))
        denied = self._authorize(src, safety=False)
        if denied:
            return M.MAV_RESULT_DENIED, f"{mode_name(main, sub)} {denied}", Reply()
        if (main, sub) == OFFBOARD:
            stream = self._streams.get(src)
            ok, reason = (stream.ready(now, self.config.offboard_warmup_s) if stream
                          else (False, "no setpoints from you"))
            if not ok:
                return M.MAV_RESULT_DENIED, f"Offboard: {reason}", Reply()
            self.backend.offboard_setpoint(now, stream.position_ned, stream.yaw)
        return self._backend_result(src, *self.backend.set_mode(main, sub))

    def _cmd_request_message(self, src, p, frame, now):
        msg_id = int(p[0])
        if msg_id not in self._builders:
            return M.MAV_RESULT_UNSUPPORTED, f"Cannot send message {msg_id}", Reply()
        return M.MAV_RESULT_ACCEPTED, "", Reply(to_sender=self.build(msg_id, now))

    def _cmd_capabilities(self, src, p, frame, now):
        return M.MAV_RESULT_ACCEPTED, "", Reply(to_sender=self.build(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, now))

    def _cmd_protocol_version(self, src, p, frame, now):
        return M.MAV_RESULT_ACCEPTED, "", Reply(to_sender=self.build(300, now))

    def _cmd_message_interval(self, src, p, frame, now):
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id not in DEFAULT_RATES_HZ:
            return M.MAV_RESULT_UNSUPPORTED, f"Cannot stream message {msg_id}", Reply()
        if interval_us == 0:
            rate = None
        elif interval_us < 0:
            rate = 0.0
        elif interval_us < 1e6 / MAX_STREAM_RATE_HZ:
            return M.MAV_RESULT_DENIED, f"Rate above {MAX_STREAM_RATE_HZ:g} Hz", Reply()
        else:
            rate = 1e6 / interval_us
        return M.MAV_RESULT_ACCEPTED, "", Reply(rates={msg_id: rate})

    # ------------------------------------------------------------------ offboard setpoints
    def _setpoint(self, msg, now) -> Reply:
        """SET_POSITION_TARGET_LOCAL_NED in PX4's four frames, made absolute local NED: LOCAL_NED and
        BODY_NED (the same for positions, as the MAVLink spec says), LOCAL_OFFSET_NED (from the
        vehicle's position now), BODY_OFFSET_NED (from it, x forward / y right along the current yaw).
        Yaw is absolute in every frame."""
        src = _source(msg)
        frame = msg.coordinate_frame
        if frame not in SETPOINT_FRAMES:
            name = M.enums["MAV_FRAME"][frame].name[10:] if frame in M.enums["MAV_FRAME"] else str(frame)
            return self._refuse_setpoint(src, now, "frame", f"Setpoint frame {name} ignored: use LOCAL_NED")
        if msg.type_mask & 0b111:
            return self._refuse_setpoint(src, now, "mask", "Setpoint ignored: position required")
        yaw = None if msg.type_mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else msg.yaw
        if not _finite(msg.x, msg.y, msg.z) or (yaw is not None and not math.isfinite(yaw)):
            return self._refuse_setpoint(src, now, "nan", "Setpoint ignored: not finite")
        st = self.backend.status()
        pos = (msg.x, msg.y, msg.z)
        if frame in (M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED):
            dx, dy = pos[:2]
            if frame == M.MAV_FRAME_BODY_OFFSET_NED:
                c, s_ = math.cos(st.attitude_rpy[2]), math.sin(st.attitude_rpy[2])
                dx, dy = c * dx - s_ * dy, s_ * dx + c * dy
            pos = (st.position_ned[0] + dx, st.position_ned[1] + dy, st.position_ned[2] + pos[2])
        hi = self.config.takeoff_alt_range_m[1]
        if not -hi <= pos[2] <= 0.0:
            return self._refuse_setpoint(src, now, "alt", f"Setpoint alt {-pos[2]:.2f}m outside [0, {hi:g}]m")
        self._streams.setdefault(src, OffboardStream(self.config.offboard_min_rate_hz)).add(now, pos, yaw)
        if (st.main_mode, st.sub_mode) == OFFBOARD:
            if src != self.owner:
                return self._refuse_setpoint(src, now, "owner", f"Setpoints {self._authorize(src, False)}")
            self.backend.offboard_setpoint(now, pos, yaw)
        return Reply()

    def _roll_target(self, msg, now) -> Reply:
        """arcflight's extension for its independent roll: in OFFBOARD, the roll of a
        SET_ATTITUDE_TARGET quaternion (FRD in NED) is the vehicle's roll target while its
        position setpoints go on; pitch, yaw, rates and thrust of the message are ignored."""
        src = _source(msg)
        if msg.type_mask & 0x80:                       # ATTITUDE_IGNORE: nothing for us
            return Reply()
        w, x, y, z = msg.q
        roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
        if not _finite(w, x, y, z):
            return self._refuse_setpoint(src, now, "nan", "Roll target ignored: not finite")
        st = self.backend.status()
        if (st.main_mode, st.sub_mode) != OFFBOARD:
            return self._refuse_setpoint(src, now, "roll-mode", "Roll target ignored: not in OFFBOARD")
        if src != self.owner:
            return self._refuse_setpoint(src, now, "owner", f"Roll target {self._authorize(src, False)}")
        set_roll = getattr(self.backend, "set_roll", None)
        if set_roll is None:
            return self._refuse_setpoint(src, now, "roll", "Roll target ignored: this vehicle has no free roll")
        ok, reason = set_roll(roll)
        return Reply() if ok else self._refuse_setpoint(src, now, "roll-limit", reason)

    def _refuse_setpoint(self, src, now, kind: str, text: str) -> Reply:
        """Setpoints come at 20-50 Hz: announce a refusal once per text_interval_s per kind."""
        key = (src, kind)
        if now - self._last_text.get(key, -math.inf) < self.config.text_interval_s:
            return Reply()
        self._last_text[key] = now
        log.warning("refused setpoint from %d/%d: %s", *src, text)
        return Reply(to_all=[self._statustext(M.MAV_SEVERITY_WARNING, text)])

    # ------------------------------------------------------------------ parameters
    def _param_table(self) -> dict[str, float | int]:
        table = {n: p.value for n, p in self._params.items()}
        table.update(self.backend.list_params())
        return dict(sorted(table.items()))

    def _param_value(self, name: str, value, index: int, count: int):
        if isinstance(value, float):
            wire, ptype = value, M.MAV_PARAM_TYPE_REAL32
        else:    # PX4 encodes int32 params bytewise in the float field
            wire, ptype = struct.unpack("<f", struct.pack("<i", int(value)))[0], M.MAV_PARAM_TYPE_INT32
        return M.MAVLink_param_value_message(name.encode(), wire, ptype, count, index)

    def _param_reply(self, name: str) -> list:
        table = self._param_table()
        return [self._param_value(name, table[name], list(table).index(name), len(table))]

    def _param_read(self, msg) -> Reply:
        table = self._param_table()
        if msg.param_index >= 0:
            if msg.param_index >= len(table):
                return Reply(to_all=[self._refusal_text(msg, f"No param index {msg.param_index}")])
            name = list(table)[msg.param_index]
        else:
            name = msg.param_id
        if name not in table:
            return Reply(to_all=[self._refusal_text(msg, f"No param {name}")])
        return Reply(to_sender=self._param_reply(name))

    def _param_set(self, msg) -> Reply:
        name = msg.param_id
        if msg.param_type == M.MAV_PARAM_TYPE_REAL32:
            value: float | int = float(msg.param_value)
        else:
            value = struct.unpack("<i", struct.pack("<f", msg.param_value))[0]
        if name in self._params:
            ok, reason = self._set_persona_param(name, value)
        else:
            ok, reason, _ = self.backend.set_param(name, value)
        if name not in self._param_table():
            return Reply(to_all=[self._refusal_text(msg, reason or f"No param {name}")])
        reply = Reply(to_all=self._param_reply(name))    # the (new or unchanged) value, to every GCS
        if not ok:
            reply.to_all.append(self._refusal_text(msg, reason))
        return reply

    def _set_persona_param(self, name: str, value) -> tuple[bool, str]:
        p = self._params[name]
        if not p.writable:
            return False, f"{name} is read-only"
        if not (math.isfinite(value) and p.lo <= value <= p.hi):
            return False, f"{name} {value:g} outside [{p.lo:g}, {p.hi:g}]"
        self._params[name] = _PersonaParam(type(p.value)(value), p.lo, p.hi)
        return True, ""

    def _refusal_text(self, msg, text: str):
        log.warning("refused %s from %d/%d: %s", msg.get_type(), *_source(msg), text)
        return self._statustext(M.MAV_SEVERITY_WARNING, text)

    @staticmethod
    def _statustext(severity: int, text: str):
        return M.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0)
