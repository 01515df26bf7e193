"""The Pixhawk's attitude stream to the onboard computer: MAVLink 2 bytes, as PX4 sends them.

ATTITUDE (#30) at ``ahrs.rate``, HEARTBEAT (#0) at ``ahrs.heartbeat_rate`` and
VFR_HUD (#74: altitude and the vertical speed ``climb``, m/s up) at ``ahrs.climb_rate``
(MAV_TYPE_QUADROTOR, MAV_AUTOPILOT_PX4), framed byte for byte as pymavlink's MAVLink 2
``common`` dialect frames them (sitl/sensors/mavlink2.py).  Frames are MAVLink's (FRD
w.r.t. NED, sitl/frames.py and docs/bus.md); the firmware converts at its edge.

Measurement model, per sample at true time t (state in the seed's frames):

    eta_m   = attitude_ned(q) + n_eta,                 n_eta ~ N(0, angle_noise^2 I)
    omega_m = T (omega^b + b0 + b_w(t) + n_omega),     n_omega ~ N(0, rate_noise^2 I)
    b_w(t_k) = b_w(t_{k-1}) + rate_bias_walk sqrt(t_k - t_{k-1}) N(0, I),   b_w(0) = 0

with b0 = ``rate_bias`` (in {b}); the message is stamped time_boot_ms = floor(t / 1 ms)
(the Pixhawk boots at sim time 0) and its bytes are released at t + ``delay``.
Roll and yaw are wrapped to [-pi, pi), pitch clipped to [-pi/2, pi/2].

Bytes on the UART: ATTITUDE is 28 payload + 12 (MAVLink 2 header 10, CRC 2) = 40 bytes,
12 000 B/s at 300 Hz; HEARTBEAT 9 + 12 = 21 B/s.  At 10 bits a byte that is
120 210 bit/s, more than a 115 200 baud UART carries: the link needs >= 230 400 baud
(PX4's TELEM2 to a companion computer is customarily 921 600).
"""
from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from params.loader import Tree
from sitl.frames import attitude_ned, rates_frd, wrap_pi
from sitl.state import VehicleState

from .mavlink2 import Mavlink2Packer
from .px4_link import Px4Port
from .timing import NEVER, DelayLine, Sampled, Schedule, to_ns

#: PX4 custom_mode of MANUAL (main mode 1 in bits 16..23), as a Pixhawk at rest reports it.
PX4_CUSTOM_MODE_MANUAL = 1 << 16
_HALF_PI = math.pi / 2
#: normals drawn from the sensor's generator at a time (the same sequence as one draw per use)
_NORMALS_BLOCK = 900


def _attitude_ned(quat: np.ndarray) -> tuple[float, float, float]:
    """:func:`sitl.frames.attitude_ned` in scalar arithmetic, equal to it bit for bit.

    The quaternion is normalised by the same dot product as numpy's norm.  The entries
    of T R T used are sums of R[i][j] T_ii T_jj and of products with 0 (T = diag(1, -1, -1)),
    all exact: so +-R[i][j] when it is not zero, and +0.0 when it is (the matrix product
    accumulates from +0.0).  A quaternion of zero or non-finite norm takes the reference path.
    """
    q = np.asarray(quat, dtype=float)
    norm = math.sqrt(q.dot(q))
    if not 0.0 < norm < math.inf:
        return tuple(attitude_ned(quat).tolist())
    w, x, y, z = q.tolist()
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    m00 = (1 - 2 * (y * y + z * z)) or 0.0
    m10 = -(2 * (x * y + w * z)) or 0.0
    m20 = -(2 * (x * z - w * y)) or 0.0
    m21 = (2 * (y * z + w * x)) or 0.0
    m22 = (1 - 2 * (x * x + y * y)) or 0.0
    return math.atan2(m21, m22), -math.asin(max(-1.0, min(1.0, m20))), math.atan2(m10, m00)


def _rates_frd(p: float, q: float, r: float) -> tuple[float, float, float]:
    """:func:`sitl.frames.rates_frd` in scalar arithmetic, bit for bit: T v is (p, -q, -r) with
    a zero as +0.0 (see :func:`_attitude_ned`); a non-finite rate (0 * inf is NaN in the
    matrix product) takes the reference path."""
    s = p + q + r
    if not s - s == 0.0:
        return tuple(rates_frd(np.array([p, q, r])).tolist())
    return p or 0.0, -q or 0.0, -r or 0.0


class Ahrs(Sampled):
    """Pixhawk AHRS: :meth:`sample` the true state, :meth:`emit` the bytes due by a time,
    :meth:`receive` what the program wrote to the Pixhawk (commands, parameters: sitl/sensors/px4_link.py).

    ``cfg`` is the ``ahrs`` section of :func:`params.sensor_schema.load_sensors` (its rates are the
    streams' rates at boot); ``rng`` is this sensor's own Generator (the world spawns one per sensor
    from a SeedSequence); ``baud`` the UART's (PX4's default data-rate cap is baud / 20).
    Each stream keeps its own schedule of instants k * interval; a SET_MESSAGE_INTERVAL restarts it.
    """

    #: sim time of the next instant of any stream (or of the end of a reboot)
    next_sample_ns: int = NEVER

    def __init__(self, cfg: Tree, rng: np.random.Generator, baud: int = 921600):
        self._rng = rng
        self._delay_ns = to_ns(cfg.delay)
        self._angle_noise, self._rate_noise = float(cfg.angle_noise), float(cfg.rate_noise)
        self._climb_noise, self._bias_walk_std = float(cfg.climb_noise), float(cfg.rate_bias_walk)
        self._bias0 = np.asarray(cfg.rate_bias, dtype=float).tolist()
        self._bias_walk = [0.0, 0.0, 0.0]
        self._last_ns: int | None = None
        self._mav = Mavlink2Packer(cfg.sysid, cfg.compid)
        self._line: DelayLine[bytes] = DelayLine()
        self.port = Px4Port(cfg.sysid, cfg.compid, {_HB: float(cfg.heartbeat_rate), _ATT: float(cfg.rate),
                                                    _VFR: float(cfg.climb_rate)}, baud)
        self._streams: dict[int, tuple[float | None, Schedule | None]] = {}
        self._pushed_ns = 0
        self._normals: list[float] = []    # drawn, not used yet: from _normals[_used:]
        self._used = 0
        self._refresh(0)

    def _refresh(self, t_ns: int) -> None:
        """Each stream's schedule for its interval now (a changed interval starts a new schedule)."""
        for msgid in (_HB, _ATT, _VFR):
            rate = self.port.rate_hz(msgid, t_ns)
            if msgid not in self._streams or self._streams[msgid][0] != rate:
                self._streams[msgid] = (rate, None if rate is None else Schedule(rate))
        reboot = self.port.rebooting_until_ns
        self._wake_ns = reboot if t_ns < reboot else NEVER
        self._find_next_sample()

    def _find_next_sample(self) -> None:
        """:attr:`next_sample_ns` after a change of the schedules."""
        self.next_sample_ns = min([self._wake_ns] + [sch.next_ns for _, sch in self._streams.values()
                                                     if sch is not None])

    def _standard_normals(self, n: int) -> list[float]:
        """The generator's next ``n`` standard normals, in the order single draws would give them
        (numpy fills a block one normal after another), drawn in blocks: a numpy call per sample
        costs more than the sample's own arithmetic."""
        i = self._used
        if i + n > len(self._normals):
            self._normals = self._normals[i:] + self._rng.standard_normal(_NORMALS_BLOCK).tolist()
            i = 0
        self._used = i + n
        return self._normals[i:i + n]

    @property
    def next_event_ns(self) -> int:
        return min(self.next_sample_ns, self._line.next_due_ns)

    @property
    def rate_bias(self) -> np.ndarray:
        """The rate bias now, in {b} (rad/s): constant plus random walk."""
        return np.array(self._bias0) + np.array(self._bias_walk)

    def receive(self, t_ns: int, data: bytes) -> None:
        """Bytes the program wrote to the Pixhawk, arrived at ``t_ns``: commands and parameters are
        answered (released ``delay`` later, like the stream) and new intervals take effect."""
        self.port.seq = self._mav.seq              # one sequence counter on the link, as PX4's
        replies = self.port.feed(data, t_ns)
        self._mav.seq = self.port.seq
        if replies:
            self._push(t_ns + self._delay_ns, b"".join(replies))
        self._refresh(t_ns)

    def _push(self, due_ns: int, data: bytes) -> None:
        self._pushed_ns = max(self._pushed_ns, due_ns)
        self._line.push(self._pushed_ns, data)

    def sample(self, state: VehicleState) -> bool:
        """Measure ``state`` for every stream whose instant has come by ``state.t``; True if any did."""
        t_ns = to_ns(state.t)
        if t_ns >= self._wake_ns:
            self._refresh(t_ns)
        streams = self._streams
        hb_s, att_s, vfr_s = streams[_HB][1], streams[_ATT][1], streams[_VFR][1]
        att = att_s is not None and att_s.due(t_ns)
        hb = hb_s is not None and hb_s.due(t_ns)
        climb_due = vfr_s is not None and vfr_s.due(t_ns)
        if not (att or hb or climb_due):
            return False
        self._find_next_sample()
        if att:
            n = self._standard_normals(9)
            walk = self._bias_walk
            if self._last_ns is not None:
                k = self._bias_walk_std * math.sqrt((t_ns - self._last_ns) * 1e-9)
                walk[0] += k * n[6]
                walk[1] += k * n[7]
                walk[2] += k * n[8]
            self._last_ns = t_ns
        roll, pitch, yaw = _attitude_ned(state.quat)
        if att:
            a = self._angle_noise
            roll, pitch, yaw = roll + a * n[0], pitch + a * n[1], yaw + a * n[2]
            p, q, r = np.asarray(state.body_rates, dtype=float).tolist()
            b0, rn = self._bias0, self._rate_noise
            rates = _rates_frd(p + (b0[0] + walk[0]) + rn * n[3], q + (b0[1] + walk[1]) + rn * n[4],
                               r + (b0[2] + walk[2]) + rn * n[5])
        packets = []
        if hb:
            packets.append(self._mav.heartbeat(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                               mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                               PX4_CUSTOM_MODE_MANUAL, mavlink2.MAV_STATE_STANDBY))
        if climb_due:
            v, z = np.asarray(state.velocity, dtype=float).tolist(), float(state.position[2])
            climb = v[2] + self._climb_noise * self._standard_normals(1)[0]
            heading = round(math.degrees(yaw)) % 360    # yaw is NED here: heading in degrees
            packets.append(self._mav.vfr_hud(0.0, math.hypot(v[0], v[1]), heading, 0, z, climb))
        if att:
            packets.append(self._mav.attitude(((t_ns - self.port.boot_ns) // 1_000_000) % (1 << 32),
                                              wrap_pi(roll), min(max(pitch, -_HALF_PI), _HALF_PI), wrap_pi(yaw),
                                              *rates))
        self._push(t_ns + self._delay_ns, b"".join(packets))
        return True

    def emit(self, t_ns: int) -> bytes:
        """The bytes of every message due by sim time ``t_ns`` (inclusive), in order."""
        if t_ns < self._line.next_due_ns:
            return b""
        return b"".join(self._line.pop_due(t_ns))


_HB, _ATT, _VFR = (mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                   mavlink2.MAVLINK_MSG_ID_VFR_HUD)

