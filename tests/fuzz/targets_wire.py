"""Fuzz targets of the other parsers of outside bytes: the Maestro's compact protocol in SITL, NatNet
(the ground's mocap bridge), the lockstep wire (both halves), the parameter-file loader and the GCS
endpoint's PX4 persona.

"A valid sender could have sent it" is checked by the sender's own encoder where there is one: a
lockstep frame either half accepts is byte for byte what the other half's encoder writes.
"""
from __future__ import annotations

import functools
import math
import os
import random
import struct
import tempfile

from pymavlink.dialects.v20 import common as M

import params
from firmware.hal.maestro import set_multiple_targets
from firmware.mavlink_codec import FrameEncoder
from ground import natnet
from ground.gcs.px4_persona import Px4Persona
from params import lockstep_wire
from params.gain_schema import load_gains
from params.loader import PARAMS_DIR, ListOf, Num, Optional_, ParamError, Qty, Str
from params.loader import load as load_file
from sitl import lockstep_codec
from sitl.devices.maestro import ERROR_SERIAL_PROTOCOL, GET_ERRORS, GO_HOME, SET_TARGET, Maestro
from sitl.devices.maestro_settings import load_settings
from sitl.devices.motive import MotiveServer
from tests.fakes.gcs_backend import FakeBackend

from .harness import Target, mutate_bytes
from .mavlink_inputs import MavlinkMutator

# ============================================================================ the Maestro
@functools.lru_cache(maxsize=None)
def _maestro_settings():
    return load_settings(PARAMS_DIR / "maestro" / "hquad.xml")


def _maestro_seeds() -> list[bytes]:
    seeds = [set_multiple_targets(0, [1000 + 100 * k + 10 * c for c in range(6)], 900.0, 2100.0) for k in range(4)]
    seeds += [set_multiple_targets(6, [1500.0], 500.0, 2500.0), bytes((SET_TARGET, 3, 0x70, 0x2E)),
              bytes((GO_HOME,)), bytes((GET_ERRORS,)), seeds[0] + bytes((GET_ERRORS,)) + seeds[1]]
    return seeds


def _check_maestro(data: bytes) -> None:
    settings = _maestro_settings()
    whole = Maestro(12, settings)
    updates = whole.feed(data, 1.0)
    chans = settings.channels
    for ch, target in updates:
        assert 0 <= ch < 12
        assert target == 0 or chans[ch].minimum <= target <= chans[ch].maximum or \
            (target == chans[ch].home and chans[ch].home_mode), f"channel {ch}: target {target} outside its range"
    pieces = Maestro(12, settings)
    piece_updates = []
    for i in range(0, len(data), 3):
        piece_updates += pieces.feed(data[i:i + 3], 1.0)
    assert piece_updates == updates and pieces.targets == whole.targets and \
        pieces.error_register == whole.error_register, "the same bytes in pieces moved the servos otherwise"
    if whole.decoder.errors and GET_ERRORS not in data:
        assert whole.error_register & ERROR_SERIAL_PROTOCOL, "a protocol error not flagged"


# ============================================================================ NatNet (the ground's mocap bridge)
class _CapturingMotive(MotiveServer):
    """SITL's Motive, keeping the packets it sends instead of sending them."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.sent: list[bytes] = []
        self.clients[("127.0.0.1", 9)] = 0.0

    def _send(self, packet: bytes, to) -> None:
        self.sent.append(packet)


def _natnet_seeds() -> list[bytes]:
    out = []
    for version in ((4, 1, 0, 0), (3, 1, 0, 0)):
        motive = _CapturingMotive({3: "hquad", 9: "board"}, version=version)
        try:
            for k in range(3):
                motive.send_frame(k, 10 ** 9 + k * 8_333_333, {3: ((0.1 * k, 0.2, 1.0), (0.9, 0.1, 0.2, 0.37), True),
                                                              9: ((1.0, 0.0, 0.5), (1.0, 0.0, 0.0, 0.0), k != 1)})
            out += [bytes([version[0]]) + p for p in (*motive.sent, motive._server_info(), motive._model_def())]
        finally:
            motive.close()
    return out + [bytes([4]) + natnet.pack(natnet.NAT_ECHORESPONSE, bytes(range(16)))]


def _length_fixed(at: int, header: int):
    """A mutation that mostly makes the u16 byte count at ``at`` right again (it counts what follows
    a ``header``-byte head), so that the mutations reach the body's checks."""
    def mutate(rng: random.Random, data: bytes, seeds) -> bytes:
        out = bytearray(mutate_bytes(rng, data, seeds))
        if len(out) >= header and rng.random() < 0.8:
            out[at:at + 2] = struct.pack("<H", (len(out) - header) & 0xFFFF)
        return bytes(out)
    return mutate


def _check_natnet(data: bytes) -> None:
    """What the bridge reads of a datagram (the first byte here: the NatNet major version it agreed):
    only NatNetError, for anything malformed."""
    if not data:
        return
    version = (data[0], 1, 0, 0)
    try:
        msg_id, payload = natnet.split(data[1:])
        if msg_id == natnet.NAT_FRAMEOFDATA:
            f = natnet.frame(payload, version)
            assert math.isfinite(f.timestamp) and f.mid_exposure <= f.data_received <= f.transmit
        elif msg_id == natnet.NAT_MODELDEF:
            natnet.model_def(payload, version)
        elif msg_id == natnet.NAT_SERVERINFO:
            assert natnet.server_info(payload).clock_hz > 0
        elif msg_id == natnet.NAT_ECHORESPONSE:
            natnet.echo_response(payload)
    except natnet.NatNetError:
        pass


# ============================================================================ the lockstep wire
def _lockstep_participant_seeds() -> list[bytes]:
    tick = lockstep_codec.tick_struct(2)
    return [lockstep_codec.encode_welcome(), lockstep_codec.encode_refuse("not an expected participant"),
            tick.pack(tick.size - 2, lockstep_codec.TICK, 7, 10 ** 9, 2, 12, 0),
            tick.pack(tick.size - 2 + 3, lockstep_codec.TICK, 7, 10 ** 9, 2, 3, 0) + b"\xfd\x09\x00",  # carried bytes
            lockstep_codec.encode_shutdown("the simulation ended"),
            lockstep_codec.tick_struct(0).pack(lockstep_codec.tick_struct(0).size - 2, lockstep_codec.TICK, 0, 0, 0)]


def _check_lockstep_participant(data: bytes) -> None:
    """What SITL sends: every frame decoded is one SITL's own encoder writes, byte for byte."""
    at = 0
    while at < len(data):
        try:
            frame, end = lockstep_wire.decode_frame(data, at)
        except lockstep_wire.WireError:
            return
        if frame is None:
            return
        raw = data[at:end]
        if isinstance(frame, lockstep_wire.TickFrame):
            n = len(frame.counts)
            again = lockstep_codec.tick_struct(n).pack(len(raw) - 2, lockstep_codec.TICK, frame.seq, frame.t_ns, n,
                                                       *frame.counts) + frame.data
        elif isinstance(frame, lockstep_wire.WelcomeFrame):
            again = lockstep_codec._frame(lockstep_codec.WELCOME, frame.version.to_bytes(2, "little"))
        elif isinstance(frame, lockstep_wire.RefuseFrame):
            again = lockstep_codec._frame(lockstep_codec.REFUSE, frame.version.to_bytes(2, "little")
                                          + lockstep_codec._text16(frame.reason))
        else:
            again = lockstep_codec.encode_shutdown(frame.reason)
        assert again == raw or len(frame.reason if hasattr(frame, "reason") else "") > 1000, \
            f"{frame} accepted from {raw!r}, SITL sends it as {again!r}"
        at = end


def _lockstep_server_seeds() -> list[bytes]:
    return [lockstep_wire.encode_hello("firmware", 300, ["radio", "fc"], ["radio", "actuators"]),
            lockstep_wire.encode_hello("ground", 120, ["radio", "mocap"], ["radio"]),
            lockstep_wire.encode_hello("logger", 1, [], []),
            lockstep_wire.encode_hello("firmware", 300, ["fc", "radio"], ["actuators", "radio"],
                                       carried=["fc", "radio", "actuators"]),
            lockstep_wire.encode_done(5, 10 ** 9, [17, 0]), lockstep_wire.encode_done(0, 0, []),
            lockstep_wire.encode_done(5, 10 ** 9, [2, 1], b"\x84\x00\xfd")]


def _check_lockstep_server(data: bytes) -> None:
    """What a participant sends: a HELLO SITL accepts, or a DONE, is one the participants' encoder writes."""
    try:
        kind, body, end = lockstep_codec.split_frame(bytearray(data))
        if kind == lockstep_codec.HELLO:
            h = lockstep_codec.decode_hello(body)
            if h.version == lockstep_codec.PROTOCOL_VERSION and h.rate_hz > 0 and \
                    all(len(set(names)) == len(names) for names in (h.reads, h.writes, h.carried)) and \
                    set(h.carried) <= set(h.reads) | set(h.writes):
                assert lockstep_wire.encode_hello(h.name, h.rate_hz, h.reads, h.writes, h.carried) == data[:end], h
        elif kind == lockstep_codec.DONE:
            seq, t_ns, counts, carried = lockstep_codec.decode_done(body)
            assert lockstep_wire.encode_done(seq, t_ns, counts, carried) == data[:end]
    except lockstep_codec.Malformed:
        pass


# ============================================================================ the parameter files
_YAML_TOKENS = (".nan", ".inf", "-.inf", "1e999", "[1, 2, 3]", "{value: 1}", "~", "''", "'x'", "&a 1", "*a",
                "!!python/object:os.system", "!!binary aGk=", "0x10", "1_000", "yes", "-", "? a", "[" * 40 + "]" * 40,
                "{a: &x [*x]}", "\t", "\x00", "\ufeff", "'" + "x" * 300 + "'", "2001-12-14", "{unit: kg}")


def _yaml_mutate(rng: random.Random, text: bytes, seeds) -> bytes:
    """Line-level YAML mutations (a value replaced by a hostile token, a line deleted, doubled, re-indented),
    sometimes with byte-level damage on top."""
    lines = text.decode("utf-8", errors="replace").split("\n")
    for _ in range(rng.choice((1, 1, 2, 3))):
        i = rng.randrange(len(lines))
        op = rng.randrange(5)
        line = lines[i]
        if op == 0 and ":" in line:
            key = line.split(":", 1)[0]
            lines[i] = f"{key}: {rng.choice(_YAML_TOKENS)}"
        elif op == 1 and "value:" in line:
            lines[i] = line.replace("value:", f"value: {rng.choice(_YAML_TOKENS)} #", 1)
        elif op == 2:
            del lines[i]
            lines = lines or [""]
        elif op == 3:
            lines.insert(i, line)
        else:
            lines[i] = " " * rng.randrange(5) + line.lstrip()
    out = "\n".join(lines).encode("utf-8", errors="surrogatepass")
    return mutate_bytes(rng, out, seeds) if rng.random() < 0.2 else out


_SMALL_SCHEMA = {"name": Str(), "mass": Qty("kg", 0.0, 10.0), "count": Num(lo=0, hi=9, integer=True),
                 "arms": ListOf(Qty("m", -1.0, 1.0, shape=(3,)), 1, 8),
                 "mode": Str(choices=("a", "b"), default="a"), "extra": Optional_({"k": Num(), "t": Qty("s")})}
_SMALL_FILE = b"""name: hquad
mass: {value: 1.6, unit: kg, source: "scale"}
count: 4
arms:
  - {value: [0.1, 0.2, 0.0], unit: m, source: cad}
  - {value: [-100, 0, 5], unit: mm, source: cad}
mode: b
extra:
  k: 2.5
  t: {value: 20, unit: ms, source: datasheet}
"""


def _params_check(load, path: str, data: bytes) -> None:
    """The file loads, or the loader refuses it with a ParamError naming the file (and line)."""
    with open(path, "wb") as f:
        f.write(data)
    try:
        load(path)
    except ParamError as exc:
        assert str(exc).startswith(path), f"the error does not name the file: {exc}"


def _params_targets() -> list[Target]:
    """The loader on a small file of every construct it reads (fast: PyYAML's pure-Python parser takes
    ~150 ms for a vehicle or gains file), and on the shipped vehicle and gains files with their schemas
    (1 % of the inputs)."""
    folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
    out = []
    for name, load, seed, scale in (
            ("params_loader", lambda p: load_file(p, _SMALL_SCHEMA), _SMALL_FILE, 1.0),
            ("params_vehicle_file", params.load_vehicle, (PARAMS_DIR / "vehicles" / "hquad.yaml").read_bytes(), 0.01),
            ("params_gains_file", load_gains, (PARAMS_DIR / "gains" / "hquad.yaml").read_bytes(), 0.01)):
        fd, path = tempfile.mkstemp(prefix=f"arcflight-fuzz-{name}-", suffix=".yaml", dir=folder)
        os.close(fd)
        out.append(Target(name, [seed], functools.partial(_params_check, load, path), _yaml_mutate, scale=scale))
    return out


# ============================================================================ the GCS endpoint's persona
def _gcs_seeds() -> list[bytes]:
    mav = M.MAVLink(None, srcSystem=245, srcComponent=190)
    msgs = [
        M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, math.nan, 0, 0, 2.5),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 30, 20000, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_SET_ACTUATOR, 0, 0.5, 0.2, 0, 0, 0, 0, 0),
        M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0, 0, 0, 0),
        M.MAVLink_command_int_message(1, 1, 0, M.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0, 0, 0, 0, 10.0),
        M.MAVLink_set_mode_message(1, 1, 6 << 16),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0xDF8, 1.0, 0.5, -2.0, 0, 0, 0, 0, 0, 0, 0.3, 0),
        M.MAVLink_set_attitude_target_message(0, 1, 1, 0x47, [0.99, 0.1, 0, 0], 0, 0, 0, 0.5),
        M.MAVLink_timesync_message(0, 123456789),
        M.MAVLink_param_request_list_message(1, 1),
        M.MAVLink_param_request_read_message(1, 1, b"MPC_XY_CRUISE", -1),
        M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 2.0, M.MAV_PARAM_TYPE_REAL32),
        M.MAVLink_mission_request_list_message(1, 1, 0),
    ]
    frames = [bytes(m.pack(mav)) for m in msgs]
    return frames + [frames[1] + frames[10] + frames[3], frames[13] + frames[15]]


def _check_gcs(data: bytes) -> None:
    """The endpoint's path without sockets: parse as it does, hand what is for the vehicle to the persona,
    pack every reply; then a tick and the telemetry streams."""
    persona = Px4Persona(FakeBackend())
    rx = M.MAVLink(None)
    rx.robust_parsing = True
    tx = M.MAVLink(None, srcSystem=1, srcComponent=1)
    now = 5.0
    for msg in rx.parse_buffer(data) or ():
        if msg.get_type() == "BAD_DATA" or not persona.is_for_vehicle(msg):
            continue
        reply = persona.handle(msg, now)
        for m in (*reply.to_sender, *reply.to_all):
            m.pack(tx)
    for m in persona.tick(now + 0.1).to_all:
        m.pack(tx)
    for msg_id in (M.MAVLINK_MSG_ID_HEARTBEAT, M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_ATTITUDE):
        for m in persona.build(msg_id, now + 0.2):
            m.pack(tx)


def targets() -> list[Target]:
    return [
        Target("maestro_sitl", _maestro_seeds(), _check_maestro),
        Target("natnet_mocap", _natnet_seeds(), _check_natnet, _length_fixed(3, 5)),   # version byte, id, size
        Target("lockstep_participant", _lockstep_participant_seeds(), _check_lockstep_participant,
               _length_fixed(0, 2)),
        Target("lockstep_sitl", _lockstep_server_seeds(), _check_lockstep_server, _length_fixed(0, 2)),
        *_params_targets(),
        Target("gcs_persona", _gcs_seeds(), _check_gcs, MavlinkMutator(M, FrameEncoder(245, 190)), regressions=[
            bytes.fromhex("fd20000000f5be4c00000000c07f0000c04000000000000000000098a5460000000000000000b0000101d2bb"),
            bytes.fromhex("fd20000000f5be4c00000000807f0000c0400000000000000000000000000000000000000000b000010186ff"),
            bytes.fromhex("fd20000000f5be4c00000000803f0000807f0000000002f06048000000cf0000000000000000b0000101ed42")]),
        # DO_SET_MODE with param1 NaN / inf, param2 inf: raised out of ground/gcs/commands.py before rel-ground's fix
    ]
