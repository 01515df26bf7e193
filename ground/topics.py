"""The ground bus's topics and their binary layouts (docs/bus.md), as the ground programs read and write them.

Every payload is little-endian: ``u8 version`` first, then the fields of its
layout in order.  A :class:`Layout` packs a dict of field values and unpacks
bytes into one; fields are scalars (``d`` f64, ``q`` i64, ``I`` u32, ``B`` u8)
or fixed arrays of f64.  The ground's own topics are defined here; the topics
SITL publishes (``mocap/pose``, ``sim/truth``) have their layouts in
docs/bus.md and are decoded here too, by the ground's own code.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Sequence

import numpy as np


@dataclass(frozen=True)
class Field:
    name: str
    kind: str          # struct code of one element
    count: int = 1     # > 1: a fixed array


class Layout:
    """A versioned binary payload layout."""

    def __init__(self, topic: str, version: int, fields: Sequence[Field], header: str = "<B"):
        self.topic, self.version, self.fields = topic, version, tuple(fields)
        self._struct = struct.Struct(header + "".join(f"{f.count}{f.kind}" if f.count > 1 else f.kind
                                                      for f in self.fields))
        self.size = self._struct.size
        self._plan = tuple((f.name, f.count) for f in self.fields)

    def pack(self, values: dict) -> bytes:
        flat: list = [self.version]
        for name, count in self._plan:
            v = values[name]
            if count > 1:
                flat += v.tolist() if isinstance(v, np.ndarray) else map(float, v)
            else:
                flat.append(v)
        return self._struct.pack(*flat)

    def unpack(self, payload: bytes) -> dict:
        if len(payload) != self.size:
            raise ValueError(f"{self.topic}: {len(payload)} bytes, layout v{self.version} has {self.size}")
        flat = self._struct.unpack(payload)
        if flat[0] != self.version:
            raise ValueError(f"{self.topic}: version {flat[0]}, this reader knows v{self.version}")
        out: dict = {}
        i = 1
        for f in self.fields:
            if f.count > 1:
                out[f.name] = np.array(flat[i:i + f.count])
                i += f.count
            else:
                out[f.name] = flat[i]
                i += 1
        return out


def _vec(name: str, n: int = 3) -> Field:
    return Field(name, "d", n)


# SITL's topics (docs/bus.md): the ground's decoders
MOCAP_POSE = Layout("mocap/pose", 1, [Field("flags", "B"), Field("reserved", "H"), Field("seq", "I"),
                                      Field("t_ns", "q"), _vec("position"), _vec("quat", 4)])
SIM_TRUTH_HEAD = struct.Struct("<BBBBIq")  # version, n_arm, n_rotor, reserved, seq, t_ns (then doubles)

# The ground's own topics
SETPOINT = Layout("ground/setpoint", 1, [
    Field("seq", "I"), Field("t_ns", "q"), _vec("pos_d"), _vec("vel_d"), _vec("acc_d"),
    _vec("eta_d"), _vec("eta_d_dot"), _vec("eta_d_ddot"), Field("f_py", "d"), Field("f_pz", "d"),
    _vec("mu"), Field("theta_r", "d"), Field("mode", "B")])
ESTIMATE = Layout("ground/estimate", 1, [
    Field("t_ns", "q"), _vec("theta_hat_H", 4), Field("mass_estimate", "d"), _vec("position"),
    _vec("velocity"), _vec("eta"), _vec("s_lambda")])
TIMING = Layout("ground/timing", 2, [
    Field("t_ns", "q"), Field("cycle_us", "d"), Field("mocap_age_ms", "d"), Field("late", "I"),
    Field("missing_mocap", "I"), Field("rejected_mocap", "I"), Field("loop_restarts", "I")])
TELEMETRY = Layout("telemetry", 3, [
    Field("t_ns", "q"), Field("armed", "B"), Field("mode", "B"), _vec("eta"), _vec("omega"),
    _vec("servo_us", 7), _vec("theta_hat_L", 9), _vec("wrench", 5), Field("radio_messages", "I"),
    Field("radio_parse_errors", "I"), Field("cycle_p50_us", "d"), Field("cycle_p99_us", "d"),
    Field("cycle_max_us", "d"), Field("overruns", "I"), Field("saturated", "B"),
    # v3: the radio's signature check, the uplink as the firmware counts it, the downlink as the ground does
    Field("uplink_unsigned", "I"), Field("uplink_bad_signature", "I"), Field("uplink_replayed", "I"),
    Field("downlink_unsigned", "I"), Field("downlink_bad_signature", "I"), Field("downlink_replayed", "I")])
#: the vector-thrust vehicle's onboard ARC (seed 2.4), from its DEBUG_FLOAT_ARRAY "THETA_L" (ground/vt_flight.py):
#: Theta_hat = [m, m r_gx, m r_gy, m r_gz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz], the wrench B = [F; tau about O] in {b}
VT_ESTIMATE = Layout("vt/estimate", 1, [
    Field("t_ns", "q"), _vec("theta_hat", 10), _vec("wrench", 6), Field("saturated", "B")])
WORK = Layout("ground/work", 1, [   # chapter 5's mode (ground/work/mission.py), per cycle of a work scenario
    Field("t_ns", "q"), Field("flight", "B"), Field("phase", "B"), Field("law", "B"), Field("touch", "B"),
    _vec("tip_t"), _vec("tip_vel_t"), _vec("tip_d_t"), Field("force_cmd", "d"), Field("force_law", "d"),
    _vec("thrust_t"), Field("spindle_cmd", "d"), Field("spindle_fw", "d"), Field("manipulator", "d"),
    Field("roll_d", "d"), Field("yaw_d", "d"), Field("mass", "d"), _vec("f_delta_e")])
EVENT_MAX = 200   # STATUSTEXT and ground events go as UTF-8 text on ground/events, at most this long
EVENTS = "ground/events"
#: the ground's topics that only the logger and people watch: batched publishers (params/bus.py's
#: ``record``); ground/work stays express (the vision process reads it)
RECORDS = frozenset({SETPOINT.topic, ESTIMATE.topic, VT_ESTIMATE.topic, TIMING.topic, TELEMETRY.topic, EVENTS})


def decode_truth(payload: bytes) -> dict:
    """sim/truth v1 (docs/bus.md) into arrays: t, position, quat, velocity, body_rates, arm_angles, thrusts;
    ValueError for a payload that is not one."""
    if len(payload) < SIM_TRUTH_HEAD.size:
        raise ValueError(f"sim/truth: {len(payload)} bytes, shorter than the {SIM_TRUTH_HEAD.size}-byte header")
    version, n_arm, n_rotor, _, seq, t_ns = SIM_TRUTH_HEAD.unpack_from(payload)
    if version != 1:
        raise ValueError(f"sim/truth: version {version}, this reader knows v1")
    n = 14 + n_arm + n_rotor
    if len(payload) != SIM_TRUTH_HEAD.size + 8 * n:
        raise ValueError(f"sim/truth: {len(payload)} bytes, v1 with {n_arm} arms and {n_rotor} rotors "
                         f"has {SIM_TRUTH_HEAD.size + 8 * n}")
    vals = struct.unpack_from(f"<{n}d", payload, SIM_TRUTH_HEAD.size)
    return {"seq": seq, "t_ns": t_ns, "position": np.array(vals[0:3]), "quat": np.array(vals[3:7]),
            "velocity": np.array(vals[7:10]), "body_rates": np.array(vals[10:13]),
            "manipulator_angle": vals[13], "arm_angles": np.array(vals[14:14 + n_arm]),
            "thrusts": np.array(vals[14 + n_arm:])}
