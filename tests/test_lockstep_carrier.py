"""Devices carried in the lockstep frames (sitl/carrier.py, params/lockstep_port.py, protocol v2).

The same world and the same stand-in programs run twice, once on ptys and once with the devices'
bytes inside the TICKs and DONEs: every tick's bytes (AHRS and radio into the firmware, radio
into the ground) and the plant's truth must be the same, byte for byte and tick for tick.  The
firmware steers the plant with the AHRS roll rate it reads, so a byte that came a tick late
would show in the truth too.  Then: a participant and a world that disagree on carriage, and a
participant of protocol v1, are refused with a reason naming both sides; what the carrier ports
do with more than a cycle's bytes.
"""
from __future__ import annotations

import socket
import subprocess
import sys
import threading

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware.hal.maestro import set_multiple_targets
from params import lockstep_port
from params import lockstep_wire as wire
from params.lockstep_client import LockstepClient, LockstepRefused
from params.lockstep_port import CarriedPort, carried, open_port
from params.serial_port import SerialPortError
from sitl import lockstep as sl
from sitl.carrier import MAX_TICK_BYTES, CarriedEndpoint
from sitl.world import FIRMWARE_READS, FIRMWARE_WRITES
from tests.test_world import (FW_HZ, GROUND_HZ, PHYSICS_HZ, SERVO_MID_US, instant_ns, TruthRecorder, _Participant, esc_pulse_us,
                              hover_thrust, make_world)

ROLL_DAMPING = 2.0        # N per rad/s of the measured roll rate: the AHRS bytes steer the plant


class TalkingFirmware(_Participant):
    """Reads exactly what each TICK announces, records it, damps roll with the AHRS roll rate
    (a Maestro frame on the actuators) and says something on the radio every third tick."""

    def __init__(self, address, devices: dict, vehicle):
        super().__init__(address, "firmware", FW_HZ, FIRMWARE_READS, FIRMWARE_WRITES)
        self.vehicle = vehicle
        self.fc = open_port(devices["fc"], 921600, "fc")
        self.radio = open_port(devices["radio-firmware"], 115200, "radio")
        self.act = open_port(devices["actuators"], 115200, "actuators")
        self.carried = carried(self.fc, self.radio, self.act)
        self.records: list[tuple] = []
        self._mav = mavlink2.MAVLink(None)
        self._rollspeed = 0.0

    def cycle(self, tick) -> dict:
        fc, radio = self.fc.read_exact(tick.reads["fc"]), self.radio.read_exact(tick.reads["radio"])
        self.records.append((tick.seq, tick.t_ns, fc, radio))
        for msg in self._mav.parse_buffer(fc) or []:
            if msg.get_type() == "ATTITUDE":
                self._rollspeed = msg.rollspeed
        hover, dF = hover_thrust(self.vehicle), ROLL_DAMPING * self._rollspeed
        pulses = [esc_pulse_us(self.vehicle, f) for f in (hover - dF, hover + dF, hover + dF, hover - dF)]
        n_act = self.act.write(set_multiple_targets(0, pulses + [SERVO_MID_US] * 2, 500.0, 2500.0))
        n_radio = self.radio.write(b"fw %05d|" % tick.seq) if tick.seq % 3 == 0 else 0
        return {"actuators": n_act, "radio": n_radio}


class TalkingGround(_Participant):
    """Reads and records the radio bytes each TICK announces; says something every other tick."""

    def __init__(self, address, devices: dict):
        super().__init__(address, "ground", GROUND_HZ, ("radio", "mocap"), ("radio",))
        self.radio = open_port(devices["radio-ground"], 115200, "radio")
        self.carried = carried(self.radio)
        self.records: list[tuple] = []

    def cycle(self, tick) -> dict:
        self.records.append((tick.seq, tick.t_ns, self.radio.read_exact(tick.reads["radio"])))
        return {"radio": self.radio.write(b"gnd %04d|" % tick.seq) if tick.seq % 2 == 0 else 0}


def fly(vehicle, tmp_path, carry: bool, duration_s: float = 1.0):
    world = make_world(vehicle, tmp_path, carry=carry)
    fw = TalkingFirmware(world.lockstep_address, world.device_paths, vehicle)
    gd = TalkingGround(world.lockstep_address, world.device_paths)
    recorder = TruthRecorder(world, "ground/alive")
    try:
        fw.start()
        gd.start()
        world.wait_for_participants(["firmware", "ground"], timeout_s=10.0)
        world.run(duration_s)
        truth = recorder.wait_for(1 + instant_ns(world.plant.step_index - 1, PHYSICS_HZ) * 120 // 10**9)
        links, paths = world.link_stats(), world.device_paths
    finally:
        recorder.close()
        world.close()
        fw.join(5.0)
        gd.join(5.0)
    assert fw.error is None and gd.error is None, (fw.error, gd.error)
    return fw, gd, truth, links, paths


def test_carried_devices_give_the_programs_the_bytes_and_ticks_of_the_ptys(vehicle, tmp_path):
    pty = fly(vehicle, tmp_path / "pty", carry=False)
    car = fly(vehicle, tmp_path / "carry", carry=True)
    assert all(p.startswith("/dev/") for p in pty[4].values())
    assert car[4] == {"fc": "lockstep:fc", "actuators": "lockstep:actuators",
                      "radio-ground": "lockstep:radio", "radio-firmware": "lockstep:radio"}
    (fw_p, gd_p, truth_p, links_p, _), (fw_c, gd_c, truth_c, links_c, _) = pty, car
    assert len(fw_p.records) == FW_HZ and len(gd_p.records) == GROUND_HZ
    assert fw_c.records == fw_p.records                 # AHRS and radio bytes, tick for tick
    assert gd_c.records == gd_p.records
    assert sum(len(r[2]) for r in fw_p.records) > 1000  # the AHRS stream
    assert sum(len(r[3]) for r in fw_p.records) > 100   # the ground's words reached the firmware
    assert sum(len(r[2]) for r in gd_p.records) > 100   # and the firmware's the ground
    assert links_c == links_p
    assert truth_c == truth_p                           # the same flight, bit for bit


def _hello_reply(server, hello: bytes):
    """Send a raw HELLO to ``server`` while it waits for a firmware; (refusal raised, frame back)."""
    with socket.create_connection(server.address, timeout=5.0) as raw:
        raw.sendall(hello)
        with pytest.raises(sl.ParticipantRefused) as refused:
            server.wait_for_participants(["firmware"], timeout_s=5.0)
        frame, _ = wire.decode_frame(raw.recv(4096))
    return str(refused.value), frame


def test_carriage_and_version_mismatches_are_refused_naming_both_sides():
    endpoints = {"fc": CarriedEndpoint("fc"), "radio": CarriedEndpoint("radio"),
                 "actuators": CarriedEndpoint("actuators")}
    with sl.LockstepServer(0, timeout_s=5.0) as server:
        server.carry("firmware", endpoints)
        # a program on ptys meets a world that carries its devices
        reason, frame = _hello_reply(server, wire.encode_hello("firmware", 300, FIRMWARE_READS, FIRMWARE_WRITES))
        assert "carries no devices in its lockstep frames" in reason
        assert "['actuators', 'fc', 'radio']" in reason and "--carry" in reason
        assert isinstance(frame, wire.RefuseFrame) and frame.version == 2
        # a program of protocol v1 (no carriage in its HELLO)
        reason, frame = _hello_reply(server, wire.encode_hello("firmware", 300, FIRMWARE_READS, FIRMWARE_WRITES,
                                                               version=1))
        assert "it speaks lockstep protocol v1, this SITL speaks v2" in reason
    with sl.LockstepServer(0, timeout_s=5.0) as server:   # a carried program meets a world on ptys
        ports = {d: CarriedPort(d) for d in ("fc", "radio", "actuators")}
        host, port = server.address
        err = []
        t = threading.Thread(target=lambda: err.append(_refused_client(f"{host}:{port}", ports)))
        t.start()
        with pytest.raises(sl.ParticipantRefused, match="this SITL carries none for it"):
            server.wait_for_participants(["firmware"], timeout_s=5.0)
        t.join(5.0)
    assert err and "this SITL carries none for it" in err[0]


def _refused_client(address, ports) -> str:
    try:
        LockstepClient(address, "firmware", 300, FIRMWARE_READS, FIRMWARE_WRITES, timeout_s=5.0, carried=ports)
    except LockstepRefused as exc:
        return str(exc)
    return "not refused"


def test_carried_ports_hold_a_cycle_and_refuse_what_did_not_come():
    port = open_port("lockstep:radio", 115200, "radio")
    assert isinstance(port, CarriedPort)
    with pytest.raises(SerialPortError):
        open_port("lockstep:fc", 115200, "radio")            # a carried path names its device
    port.deliver(b"abcdef")
    assert port.read_exact(4) == b"abcd" and port.read_available() == b"ef"
    with pytest.raises(SerialPortError):
        port.read_exact(1)                                  # nothing came with the tick: no waiting
    big = bytes(range(256)) * 40
    assert port.write(big) == lockstep_port.MAX_CYCLE_BYTES   # a full buffer drops and counts
    assert port.bytes_dropped == len(big) - lockstep_port.MAX_CYCLE_BYTES
    assert port.take() == big[:lockstep_port.MAX_CYCLE_BYTES] and port.take() == b""
    ep = CarriedEndpoint("fc")                               # the world keeps what a TICK cannot carry
    assert ep.write(big) == MAX_TICK_BYTES and ep.pending == len(big) - MAX_TICK_BYTES
    assert ep.take() == big[:MAX_TICK_BYTES]
    assert ep.write(b"") == len(big) - MAX_TICK_BYTES and ep.take() == big[MAX_TICK_BYTES:]
    ep.put(b"xy")
    with pytest.raises(TimeoutError):
        ep.read_exact(3)


def test_the_firmware_refuses_a_carried_device_without_lockstep(tmp_path):
    p = subprocess.run([sys.executable, "-m", "firmware", "--vehicle", "hquad", "--fc", "lockstep:fc",
                        "--radio", "lockstep:radio", "--actuators", "lockstep:actuators", "--unsigned",
                        "--params-file", str(tmp_path / "p.json")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    assert "need --lockstep" in p.stderr
