"""The assembled SITL world (sitl/world.py) with stand-in participants: no firmware, no ground.

:class:`FakeFirmware` is a participant as docs/lockstep.md describes one: it registers
as ``firmware`` (300 Hz, reads fc and radio, writes actuators and radio), reads exactly
the bytes each TICK announces from the fc and radio ptys, parses them as MAVLink 2
(pymavlink ``common``), and answers with one Pololu Maestro Set Multiple Targets frame
(firmware/hal/maestro.py) on the actuator pty: ESC pulses for the hover thrust,
inverting the ESC curve of sitl/devices/actuator_board.py, and the arm servos at
1500 us.  :class:`FakeGround` only answers its 120 Hz ticks, so that the schedule is the
real one (300/120 Hz ticks that coincide every 1/60 s only).

The expected AHRS timing is computed here from the documented models, not from the
world's code: a message sampled at t_s (k/300 s) is released at t_s + delay, goes on
the UART at the first 1200 Hz physics step at or after that, each byte takes 10 bits at
the baud rate, and a participant gets the bytes at its first tick at or after their
arrival.  Zenoh runs on free loopback ports; every socket is on 127.0.0.1.
"""
from __future__ import annotations

import math
import os
import select
import socket
import stat
import threading
import time
from bisect import bisect_left
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from firmware.hal.maestro import set_multiple_targets
from params import GRAVITY, bus, load_links, load_scene, load_sensors
from params.lockstep_client import LockstepClient, LockstepError, SimulationEnded
from params.serial_port import SerialPort
from sitl.lockstep import ParticipantLost
from sitl.sensors import decode_truth
from sitl.world import FIRMWARE_READS, FIRMWARE_WRITES, World, WorldConfig
from tests.netutil import free_tcp_port, wait_until  # noqa: E402

G = GRAVITY
PHYSICS_HZ = 1200
FW_HZ = 300
GROUND_HZ = 120
SERVO_MID_US = 1500.0      # arm servos at 0 rad (pulse range 500..2500 us <-> -90..+90 deg)
ONE_S = 10**9


def port_is_free(port: int) -> bool:
    """Can a new server listen on 127.0.0.1:port (no listener left behind)?"""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("127.0.0.1", port))
            s.listen(1)
        except OSError:
            return False
        return True


def instant_ns(k: int, rate_hz: int) -> int:
    """k / rate in ns, exactly rounded (none of the rates used here has halves)."""
    return round(Fraction(k * ONE_S, rate_hz))


# --- the ESC curve of sitl/devices/actuator_board.py, both ways --------------------

def esc_thrust(vehicle, pulse_us: float) -> float:
    """F = F_max (a u + (1 - a) u^2), u = (pulse - pwm_min) / (pwm_max - pwm_min)."""
    esc = vehicle.rotors.esc
    u = (pulse_us * 1e-6 - esc.pwm_min) / (esc.pwm_max - esc.pwm_min)
    a = esc.curve_linear_fraction
    return vehicle.rotors.thrust_max * (a * u + (1.0 - a) * u * u)


def esc_pulse_us(vehicle, thrust: float) -> float:
    """The inverse: the positive root of (1 - a) u^2 + a u - F / F_max = 0."""
    esc = vehicle.rotors.esc
    a = esc.curve_linear_fraction
    f = thrust / vehicle.rotors.thrust_max
    u = (-a + math.sqrt(a * a + 4.0 * (1.0 - a) * f)) / (2.0 * (1.0 - a))
    return 1e6 * (esc.pwm_min + u * (esc.pwm_max - esc.pwm_min))


def quantized(pulse_us: float) -> float:
    """The pulse the Maestro frame carries: quarter microseconds."""
    return round(4.0 * pulse_us) / 4.0


def hover_thrust(vehicle) -> float:
    return vehicle.mass * G / 4.0


# --- stand-in participants ----------------------------------------------------------

@dataclass
class TickRecord:
    seq: int
    t_ns: int
    fc: bytes
    radio: int
    messages: list          # (message type, time_boot_ms or None, wire length)
    leftover: int           # bytes of an unfinished MAVLink frame after this tick's bytes
    frame: bytes            # the Maestro frame answered


class _Participant(threading.Thread):
    def __init__(self, address, name: str, rate_hz: int, reads, writes):
        super().__init__(name=f"fake-{name}", daemon=True)
        self.address, self.pname, self.rate_hz = address, name, rate_hz
        self.reads, self.writes = reads, writes
        self.carried: dict = {}    # {device: params.lockstep_port.CarriedPort} of a world that carries them
        self.registered = threading.Event()
        self.error: BaseException | None = None
        self.ended: str | None = None
        self.ticks = 0

    def run(self) -> None:
        try:
            client = LockstepClient(self.address, self.pname, self.rate_hz, self.reads, self.writes,
                                    timeout_s=20.0, carried=self.carried)
        except BaseException as exc:   # noqa: BLE001 - handed to the test
            self.error = exc
            return
        self.registered.set()
        try:
            while True:
                tick = client.wait_tick()
                client.done(self.cycle(tick))
                self.ticks += 1
        except SimulationEnded as exc:
            self.ended = exc.reason
        except BaseException as exc:   # noqa: BLE001
            self.error = exc
        finally:
            client.close()
            self.finish()

    def cycle(self, tick) -> dict:
        return {}

    def finish(self) -> None:
        pass


class FakeGround(_Participant):
    """Answers its 120 Hz ticks and writes nothing (its bus token: :class:`TruthRecorder`)."""

    def __init__(self, address):
        super().__init__(address, "ground", GROUND_HZ, ("radio", "mocap"), ("radio",))


class FakeFirmware(_Participant):
    """See the module docstring.  ``roll_damping`` (N per rad/s of measured roll rate) moves
    thrust between the arms, so that the AHRS bytes steer the plant; ``stop_at``: the tick
    at which it stops answering (until :attr:`release` is set)."""

    def __init__(self, address, devices: dict, vehicle, roll_damping: float = 0.0,
                 stop_at: int | None = None):
        super().__init__(address, "firmware", FW_HZ, FIRMWARE_READS, FIRMWARE_WRITES)
        self.vehicle, self.roll_damping, self.stop_at = vehicle, roll_damping, stop_at
        self.release = threading.Event()
        self.stopped_at_wall: float | None = None
        self.records: list[TickRecord] = []
        self.bad_data = 0
        self._fc = SerialPort(devices["fc"], 921600)           # the programs' own byte port
        self._act = SerialPort(devices["actuators"], 115200)
        self._radio = SerialPort(devices["radio-firmware"], 115200)
        self._mav = mavlink2.MAVLink(None)
        self._rollspeed = 0.0

    def cycle(self, tick) -> dict:
        if tick.seq == self.stop_at:
            self.stopped_at_wall = time.monotonic()
            self.release.wait(30.0)
        fc = self._fc.read_exact(tick.reads["fc"])
        radio = self._radio.read_exact(tick.reads["radio"])
        messages = []
        for msg in self._mav.parse_buffer(fc) or []:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.bad_data += 1
                continue
            messages.append((kind, getattr(msg, "time_boot_ms", None), len(msg.get_msgbuf())))
            if kind == "ATTITUDE":
                self._rollspeed = msg.rollspeed      # FRD: p
        hover = hover_thrust(self.vehicle)
        dF = self.roll_damping * self._rollspeed
        thrusts = (hover - dF, hover + dF, hover + dF, hover - dF)   # rotors 1, 4 on arm alpha (y = +l2)
        pulses = [esc_pulse_us(self.vehicle, f) for f in thrusts] + [SERVO_MID_US, SERVO_MID_US]
        frame = set_multiple_targets(0, pulses, 500.0, 2500.0)
        self._act.write(frame)
        self.records.append(TickRecord(tick.seq, tick.t_ns, fc, len(radio), messages,
                                       self._mav.buf_len(), frame))
        return {"actuators": len(frame), "radio": 0}

    def finish(self) -> None:
        for port in (self._fc, self._act, self._radio):
            port.close()


# --- a world and a truth recorder ---------------------------------------------------

def make_world(vehicle, tmp_path, *, seed: int = 1, lockstep: bool = True, gust: float = 0.3,
               timeout_s: float = 5.0, carry: bool = False) -> World:
    cfg = WorldConfig(vehicle=vehicle, sensors=load_sensors("default"), links=load_links("default"),
                      scene=load_scene("open"), seed=seed, physics_hz=PHYSICS_HZ, lockstep=lockstep,
                      realtime_factor=1.0, lockstep_timeout_s=timeout_s,
                      bus_listen=f"tcp/127.0.0.1:{free_tcp_port()}", dev_dir=tmp_path / "dev",
                      start_position=(0.0, 0.0, 1.0), wind_mean=(0.3, 0.0, 0.0), wind_gust_std=gust, carry=carry)
    return World(cfg)


class TruthRecorder:
    """A second Zenoh session, a client of the world's bus endpoint, collecting sim/truth."""

    def __init__(self, world: World, token: str = "test/alive"):
        self.payloads: list[bytes] = []
        self._lock = threading.Lock()
        name = world.cfg.vehicle.name
        self.session = bus.open_session(connect=[world.cfg.bus_listen])
        self._sub = self.session.declare_subscriber(bus.key_expr(name, bus.SIM_TRUTH), self._on)
        # a publication with no known subscriber is dropped: wait until the world sees us
        key = bus.key_expr(name, token)
        self._token = self.session.liveliness().declare_token(key)
        wait_until(lambda: list(world.session.liveliness().get(key, timeout=0.2)), 10.0,
                   what="the world to see the test's bus session")

    def _on(self, sample) -> None:
        with self._lock:
            self.payloads.append(bytes(sample.payload))

    def wait_for(self, n: int, timeout_s: float = 5.0) -> list[bytes]:
        """The payloads once ``n`` have arrived (fails the test after ``timeout_s``)."""
        def arrived():
            with self._lock:
                return len(self.payloads) >= n
        wait_until(arrived, timeout_s, what=f"{n} sim/truth samples")
        with self._lock:
            return list(self.payloads)

    def close(self) -> None:
        self._token.undeclare()
        self._sub.undeclare()
        self.session.close()


@dataclass
class Run:
    world: World
    firmware: FakeFirmware
    ground: FakeGround | None
    truth: list = field(default_factory=list)
    wall_s: float = 0.0
    final_state: object = None
    thrusts: list = field(default_factory=list)


def fly(vehicle, tmp_path, duration_s: float, *, seed: int = 1, roll_damping: float = 0.0,
        with_ground: bool = True) -> Run:
    """One lockstep run with the fake firmware (and ground); returns what the test needs."""
    world = make_world(vehicle, tmp_path, seed=seed)
    names = ["firmware"] + (["ground"] if with_ground else [])
    fw = FakeFirmware(world.lockstep_address, world.device_paths, vehicle, roll_damping=roll_damping)
    gd = FakeGround(world.lockstep_address) if with_ground else None
    recorder = None
    try:
        # with a ground, this session stands in for its bus side too (its liveliness token)
        recorder = TruthRecorder(world, "ground/alive" if with_ground else "test/alive")
        for p in (fw, gd):
            if p is not None:
                p.start()
        world.wait_for_participants(names, timeout_s=10.0)
        t0 = time.perf_counter()
        world.run(duration_s)
        run = Run(world, fw, gd, wall_s=time.perf_counter() - t0, final_state=world.plant.state(),
                  thrusts=list(world.plant.rotors.thrust))
        last_step_ns = instant_ns(world.plant.step_index - 1, PHYSICS_HZ)
        expected = 1 + last_step_ns * 120 // ONE_S          # truth samples k/120 s up to the last step
        run.truth = recorder.wait_for(expected)
    finally:
        if recorder is not None:
            recorder.close()
        world.close()
        for p in (fw, gd):
            if p is not None and p.is_alive():
                p.join(5.0)
    return run


@pytest.fixture(scope="module")
def hover_run(vehicle, tmp_path_factory):
    """1 s of sim time, firmware (constant hover command) + ground in lockstep."""
    return fly(vehicle, tmp_path_factory.mktemp("hover"), 1.0)


# --- lockstep: ticks and AHRS bytes -------------------------------------------------

def test_firmware_gets_300_ticks_per_sim_second_at_the_scheduled_times(hover_run):
    fw, gd, world = hover_run.firmware, hover_run.ground, hover_run.world
    assert fw.error is None and gd.error is None, (fw.error, gd.error)
    assert fw.ended == "world closed" and gd.ended == "world closed"
    assert world.stats.ticks == {"firmware": 300, "ground": 120}
    assert [r.seq for r in fw.records] == list(range(300))
    assert [r.t_ns for r in fw.records] == [instant_ns(n, FW_HZ) for n in range(300)]
    assert gd.ticks == 120
    assert world.stats.sim_s == 1.0


def test_each_tick_carries_whole_ahrs_messages_only(hover_run):
    """The announced count is exactly the bytes of whole MAVLink frames: none left over."""
    fw = hover_run.firmware
    assert fw.bad_data == 0
    assert [r.leftover for r in fw.records] == [0] * len(fw.records)
    assert all(r.radio == 0 for r in fw.records)     # nobody writes into the radio here
    total = sum(len(r.fc) for r in fw.records)
    assert total == sum(n for r in fw.records for _, _, n in r.messages)
    assert total == hover_run.world.link_stats()["fc"]["bytes_delivered"]
    kinds = {k for r in fw.records for k, _, _ in r.messages}
    assert kinds == {"HEARTBEAT", "VFR_HUD", "ATTITUDE"}


def test_ahrs_messages_arrive_at_the_tick_the_link_model_says(hover_run, vehicle):
    """Each ATTITUDE sampled at k/300 s reaches the firmware at its first tick at or after
    t_s + delay (rounded up to a physics step) + the UART time of its bytes; none is missing."""
    sensors, links = load_sensors("default"), load_links("default")
    delay_ns = round(sensors.ahrs.delay * ONE_S)
    baud, latency_ns = int(links.flight_controller.baud), round(links.flight_controller.latency * ONE_S)
    steps = [instant_ns(n, PHYSICS_HZ) for n in range(PHYSICS_HZ + 1)]
    ticks = [r.t_ns for r in hover_run.firmware.records]
    sample_of_ms = {instant_ns(k, FW_HZ) // 1_000_000: k for k in range(FW_HZ)}

    got, expected_tick = {}, {}
    for r in hover_run.firmware.records:
        burst = 0                              # bytes of this sample's burst before the message
        for kind, ms, n in r.messages:
            if kind != "ATTITUDE":
                burst += n
                continue
            k = sample_of_ms[ms]
            on_wire = steps[bisect_left(steps, instant_ns(k, FW_HZ) + delay_ns)]
            arrival = on_wire + -(-(burst + n) * 10 * ONE_S // baud) + latency_ns
            expected_tick[k] = bisect_left(ticks, arrival)
            got[k] = r.seq
            burst = 0
    assert got == expected_tick
    # every sample whose bytes are due by the last tick was delivered
    assert sorted(got) == list(range(len(got)))
    assert len(got) == FW_HZ - 2          # the last two are still in flight (6.7 ms late in all)


# --- actuators ------------------------------------------------------------------------

def test_actuator_frames_reach_the_plant_through_the_motor_lag(hover_run, vehicle):
    """Every frame decodes (no Maestro error, also when the ground ticks between firmware
    ticks); the thrust follows F_cmd (1 - exp(-(t - t_c)/T_m)), t_c the first physics step
    after the first frame's last byte, F_cmd the ESC curve of the quantized pulse."""
    world = hover_run.world
    stats = world.link_stats()
    assert stats["maestro_errors"] == 0
    assert world.board.decoder.commands == 300
    f_cmd = esc_thrust(vehicle, quantized(esc_pulse_us(vehicle, hover_thrust(vehicle))))
    assert abs(f_cmd - hover_thrust(vehicle)) < 2e-3          # quantization of 0.25 us
    assert hover_run.thrusts == pytest.approx([f_cmd] * 4, abs=1e-6)

    frame_bytes = len(hover_run.firmware.records[0].frame)
    baud = int(load_links("default").actuators.baud)
    arrival = -(-frame_bytes * 10 * ONE_S // baud)
    # the reported latency (sitl.json links): each frame enters an idle line, byte k arrives ceil(10 k / baud) later
    per_byte = [-(-k * 10 * ONE_S // baud) for k in range(1, frame_bytes + 1)]
    assert stats["actuators"]["latency_max_ms"] == pytest.approx(arrival * 1e-6, abs=1e-9)
    assert stats["actuators"]["latency_mean_ms"] == pytest.approx(sum(per_byte) / frame_bytes * 1e-6, abs=1e-6)
    steps = [instant_ns(n, PHYSICS_HZ) for n in range(PHYSICS_HZ)]
    t_c = bisect_left(steps, arrival) / PHYSICS_HZ
    tau = vehicle.rotors.time_constant
    samples = [decode_truth(p) for p in hover_run.truth]
    assert [seq for seq, _ in samples] == list(range(120))
    worst = 0.0
    for seq, s in samples:
        t = seq / 120                  # the exact instant (the payload's t_ns is rounded to 1 ns)
        assert abs(s.t - t) <= 1e-9
        expect = f_cmd * (1.0 - math.exp(-(t - t_c) / tau)) if t >= t_c else 0.0
        worst = max(worst, float(np.max(np.abs(s.thrusts - expect))))
    assert worst < 1e-9
    assert all(np.all(s.arm_angles == 0.0) for _, s in samples)   # 1500 us is the servos' middle


# --- determinism ------------------------------------------------------------------------

def test_same_seed_same_truth_bit_for_bit_other_seed_differs(vehicle, tmp_path):
    """With the fake firmware damping the roll from the AHRS rates (noise and gusts both
    steer the plant), two runs with one seed publish identical sim/truth payloads."""
    runs = [fly(vehicle, tmp_path / str(i), 0.5, seed=seed, roll_damping=0.5, with_ground=False)
            for i, seed in enumerate((7, 7, 8))]
    a, b, c = runs
    assert len(a.truth) == 60 and [decode_truth(p)[0] for p in a.truth] == list(range(60))
    assert a.truth == b.truth
    assert [r.fc for r in a.firmware.records] == [r.fc for r in b.firmware.records]
    for field_ in ("position", "quat", "velocity", "body_rates"):
        assert np.array_equal(getattr(a.final_state, field_), getattr(b.final_state, field_))
    assert c.truth != a.truth
    assert not np.array_equal(c.final_state.position, a.final_state.position)
    # the commands did depend on the measured rates
    assert len({r.frame for r in a.firmware.records}) >= 3


# --- a participant that stops answering ------------------------------------------------

def test_silent_participant_is_reported_by_name_and_the_world_closes(vehicle, tmp_path):
    timeout_s = 1.0
    world = make_world(vehicle, tmp_path, timeout_s=timeout_s)
    lockstep_port = world.lockstep_address[1]
    bus_port = int(world.cfg.bus_listen.rsplit(":", 1)[1])
    dev = tmp_path / "dev"
    assert sorted(p.name for p in dev.iterdir()) == ["actuators", "fc", "radio-firmware", "radio-ground"]
    fw = FakeFirmware(world.lockstep_address, world.device_paths, vehicle, stop_at=30)
    fw.start()
    try:
        world.wait_for_participants(["firmware"], timeout_s=10.0)
        with pytest.raises(ParticipantLost) as lost:
            world.run(1.0)
        noticed = time.monotonic()
    finally:
        fw.release.set()     # it finds its lockstep socket closed by the world
        fw.join(5.0)
        world.close()
    assert lost.value.name == "firmware" and "'firmware'" in str(lost.value)
    assert "stopped answering" in str(lost.value)
    assert lost.value.seq == 30 and lost.value.t_ns == instant_ns(30, FW_HZ)
    assert timeout_s <= noticed - fw.stopped_at_wall < timeout_s + 0.5
    assert world.stats.sim_s == pytest.approx(30 / FW_HZ, abs=1.5 / PHYSICS_HZ)
    # closed cleanly: devices, their symlinks, the lockstep and bus ports, the plant
    assert world.fc.endpoint.closed and world.actuators.endpoint.closed
    assert world.radio.a.closed and world.radio.b.closed
    assert list(dev.iterdir()) == []
    assert port_is_free(lockstep_port) and port_is_free(bus_port)
    assert world.plant.client == -1
    assert not fw.is_alive() and isinstance(fw.error, LockstepError)


# --- without participants ---------------------------------------------------------------

def drain(fd: int, expected: int, timeout_s: float = 2.0) -> int:
    """The bytes read from ``fd`` once ``expected`` have come (a pty hands them over a little after the
    world wrote them), and whatever else is there then."""
    n = 0

    def more() -> bool:
        nonlocal n
        while select.select([fd], [], [], 0.0)[0]:
            n += len(os.read(fd, 65536))
        return n >= expected
    wait_until(more, timeout_s, 0.005, f"{expected} bytes from the pty")
    return n


def test_real_time_mode_paces_one_sim_second_to_one_wall_second(vehicle, tmp_path):
    """The world on the wall clock: it never runs ahead of it (how far behind a loaded machine leaves
    it is a benchmark's figure; the pacer's arithmetic is tested on a fake clock in test_lockstep)."""
    world = make_world(vehicle, tmp_path, lockstep=False)
    fc = os.open(world.device_paths["fc"], os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        assert world.lockstep_address is None
        world.plant.command([hover_thrust(vehicle)] * 4, [0.0, 0.0])
        t0 = time.perf_counter()
        stats = world.run(1.0)
        wall = time.perf_counter() - t0
        delivered = world.link_stats()["fc"]["bytes_delivered"]
        got = drain(fc, delivered)
    finally:
        os.close(fc)
        world.close()
    assert stats.sim_s == 1.0
    assert wall >= 1.0 - 1.0 / PHYSICS_HZ                   # the first step anchors: the rest waits for the wall
    assert stats.real_time_factor <= 1.0 + 1.5 / PHYSICS_HZ and world.pacer.overall <= 1.0 + 1e-3
    # the devices run on the wall-paced clock: the AHRS stream of one second came out of the pty
    assert got == delivered > 11_000


def test_lockstep_without_participants_still_runs_the_devices(vehicle, tmp_path):
    """Nobody to wait for: the world runs as fast as it can and the links keep delivering."""
    world = make_world(vehicle, tmp_path)
    fc = os.open(world.device_paths["fc"], os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        assert stat.S_ISCHR(os.fstat(fc).st_mode)
        world.run(0.5)
        delivered = world.link_stats()["fc"]["bytes_delivered"]
        got = drain(fc, delivered)
    finally:
        os.close(fc)
        world.close()
    assert got == delivered > 5_500


def test_a_world_that_cannot_open_frees_what_it_opened(vehicle, tmp_path):
    """The bus port is taken: BusError, and the ptys' symlinks are gone again."""
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        with pytest.raises(bus.BusError):
            World(WorldConfig(vehicle=vehicle, sensors=load_sensors("default"), links=load_links("default"),
                              bus_listen=f"tcp/127.0.0.1:{port}", dev_dir=tmp_path / "dev"))
    assert list((tmp_path / "dev").iterdir()) == []
