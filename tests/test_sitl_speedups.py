"""The SITL world's fast paths give the bytes of the straightforward ones, bit for bit.

Each fast path is checked against the plain computation it replaces: the MAVLink 2
packer against pymavlink's, the scalar AHRS and mocap arithmetic against the numpy
matrices of sitl.frames, the truth layout against numpy's concatenation, link models
delivered only when they say something is due against models delivered at every step,
and a world that skips the steps in which nothing is due against one that does every
part at every step.  Equality is of bytes (struct-packed doubles), so the sign of a zero
and a NaN count.
"""
from __future__ import annotations

import itertools
import math
import os
import select
import struct
import time

import numpy as np
import pybullet as pb
import pytest
import yaml
from pymavlink.dialects.v20 import common as mavlink2

from params import load_links, load_scene, load_sensors
from params.loader import PARAMS_DIR
from sitl.frames import attitude_ned, quat_from_rotvec, quat_multiply, rates_frd
from sitl.contacts import ContactMonitor
from sitl.link_models import UartWire, XBeeRadio
from sitl.pty import PtyEndpoint, PtyPoller
from sitl.plant import Plant
from sitl.scene import build_scene
from sitl.sensors import Mocap, encode_pose, encode_truth
from sitl.sensors.ahrs import _attitude_ned, _rates_frd
from sitl.sensors.mavlink2 import Mavlink2Packer
from sitl.sensors.truth import TRUTH_HEADER
from sitl.sensors.timing import to_ns
from sitl.state import VehicleState
from sitl.world import World, WorldConfig
from tests.netutil import free_tcp_port, wait_for, wait_until

F64x3 = struct.Struct("<3d")
#: doubles whose products and sums hit the special cases: signed zeros, underflow, NaN, inf
SPECIAL = [0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 1e-300, -1e-300, 1e-170, 0.7071067811865476,
           float("nan"), float("inf"), -float("inf")]


# --------------------------------------------------------------------------- MAVLink 2
class _Sink:
    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.frames.append(bytes(data))


def test_mavlink2_frames_are_pymavlink_bytes():
    """600 HEARTBEAT/ATTITUDE/VFR_HUD frames (sequence wrapping past 255, all-zero payloads
    that MAVLink 2 truncates to one byte, NaN and inf floats) equal pymavlink's frames."""
    rng = np.random.default_rng(3)
    sink = _Sink()
    ref = mavlink2.MAVLink(sink, srcSystem=42, srcComponent=7)
    ours = Mavlink2Packer(42, 7)
    got = []
    floats = lambda n: [float(rng.choice([0.0, float("nan"), float("inf"), rng.normal(0.0, 3.0)])) if rng.random() < 0.2
                        else float(rng.normal(0.0, 3.0)) for _ in range(n)]   # noqa: E731
    for i in range(600):
        kind = i % 3
        zero = i % 50 == 0
        if kind == 0:
            args = (0, 0, 0, 0, 0, 0) if zero else (int(rng.integers(0, 30)), int(rng.integers(0, 20)),
                                                    int(rng.integers(0, 256)), int(rng.integers(0, 2**32)),
                                                    int(rng.integers(0, 9)), 3)
            ref.heartbeat_send(*args)
            got.append(ours.heartbeat(*args))
        elif kind == 1:
            args = (0,) + (0.0,) * 6 if zero else (int(rng.integers(0, 2**32)), *floats(6))
            ref.attitude_send(*args)
            got.append(ours.attitude(*args))
        else:
            a, g, alt, climb = (0.0,) * 4 if zero else floats(4)
            heading, throttle = (0, 0) if zero else (int(rng.integers(0, 360)), int(rng.integers(0, 101)))
            ref.vfr_hud_send(a, g, heading, throttle, alt, climb)
            got.append(ours.vfr_hud(a, g, heading, throttle, alt, climb))
    assert got == sink.frames
    assert min(len(f) for f in got) == 13          # header 10 + one payload byte + CRC 2
    assert len({f[4] for f in got}) == 256          # every sequence number used


# --------------------------------------------------------------------------- AHRS arithmetic
def test_scalar_attitude_equals_the_matrix_one_bit_for_bit():
    """Every quaternion with components from SPECIAL (28 561) and 20 000 random ones, some
    with exact zeros: the same roll, pitch, yaw bytes as T R T and euler_zyx in numpy."""
    rng = np.random.default_rng(0)
    quats = [np.array(q) for q in itertools.product(SPECIAL, repeat=4)]
    for _ in range(20_000):
        q = rng.standard_normal(4) * rng.choice([1.0, 1e-3, 1e3])
        q[rng.random(4) < 0.3] = 0.0
        quats.append(q)
    bad = []
    with np.errstate(all="ignore"):
        for q in quats:
            if F64x3.pack(*attitude_ned(q)) != F64x3.pack(*_attitude_ned(q)):
                bad.append(q)
    assert not bad, bad[:5]


def test_scalar_rates_equal_the_matrix_ones_bit_for_bit():
    with np.errstate(all="ignore"):
        bad = [v for v in itertools.product(SPECIAL, repeat=3)
               if F64x3.pack(*rates_frd(np.array(v))) != F64x3.pack(*_rates_frd(*v))]
    assert not bad, bad[:5]


# --------------------------------------------------------------------------- mocap, truth
def _state(rng, t: float) -> VehicleState:
    q = rng.standard_normal(4)
    return VehicleState(t=t, position=rng.normal(0.0, 2.0, 3), quat=q / np.linalg.norm(q),
                        velocity=rng.normal(0.0, 1.0, 3), body_rates=rng.normal(0.0, 1.0, 3),
                        arm_angles=rng.normal(0.0, 0.5, 2), thrusts=rng.uniform(0.0, 8.0, 4),
                        manipulator_angle=float(rng.normal()))


def test_mocap_pose_equals_the_frames_computation():
    """p + n_p and q (x) exp(n_theta / 2), normalised, as sitl.frames and numpy's norm compute
    them, also for rotations below the exp map's small-angle threshold."""
    cfg = load_sensors("default").mocap
    mocap = Mocap(cfg, np.random.default_rng(1))
    rng = np.random.default_rng(2)
    for i in range(3000):
        s = _state(rng, i / 120)
        n = rng.standard_normal(6) * (1e-14 if i % 10 == 0 else 1.0)
        position = s.position + cfg.position_noise * n[0:3]
        quat = quat_multiply(s.quat, quat_from_rotvec(cfg.angle_noise * n[3:6]))
        quat /= np.linalg.norm(quat)
        assert encode_pose(i, 0, *mocap._measure(s, n)) == encode_pose(i, 0, position, quat)


def test_truth_payload_equals_the_concatenated_values():
    rng = np.random.default_rng(4)
    for i in range(200):
        s = _state(rng, i / 120)
        values = np.concatenate([s.position, s.quat, s.velocity, s.body_rates, [s.manipulator_angle],
                                 s.arm_angles, s.thrusts]).astype("<f8")
        expected = TRUTH_HEADER.pack(1, 2, 4, 0, i, to_ns(s.t)) + values.tobytes()
        assert encode_truth(i, s) == expected


# --------------------------------------------------------------------------- link models
def _traffic(seed: int, steps: int = 6000, step_ns: int = 250_000):
    """(t, bytes written or b"") per step: bursts at random steps."""
    rng = np.random.default_rng(seed)
    for k in range(steps):
        n = int(rng.integers(1, 60)) if rng.random() < 0.01 else 0
        yield k * step_ns, rng.integers(0, 256, n, dtype=np.uint8).tobytes()


@pytest.mark.parametrize("make", [
    lambda seed: UartWire(115200, 150_000),
    lambda seed: XBeeRadio(np.random.default_rng(seed), p_loss=0.1, ber=1e-3, air_rate=100_000,
                           mac_time_ns=300_000, air_latency_ns=700_000),
    lambda seed: XBeeRadio(np.random.default_rng(seed), packetization_timeout=0),
], ids=["uart", "xbee", "xbee-ro0"])
def test_a_model_delivered_only_when_due_gives_every_byte_at_the_same_step(make):
    """Three copies of one model: delivered at every step with the shortcut defeated
    (next_due_ns forced to 0: the full event processing every time), at every step, and
    only at the steps at or after next_due_ns.  Same bytes at the same steps, same counters;
    the third skips most steps."""
    eager, every, gated = make(5), make(5), make(5)
    out_eager, out_every, out_gated = [], [], []
    skipped = 0
    for t, data in _traffic(9):
        for model in (eager, every, gated):
            model.write(t, data)
        eager.next_due_ns = 0
        out_eager.append(eager.deliver(t))
        out_every.append(every.deliver(t))
        if t >= gated.next_due_ns:
            out_gated.append(gated.deliver(t))
        else:
            out_gated.append(b"")
            skipped += 1
    assert out_every == out_eager and out_gated == out_eager
    assert every.stats == eager.stats and gated.stats == eager.stats
    assert sum(map(len, out_eager)) > 500
    assert skipped > len(out_eager) // 2


def test_next_due_is_the_first_byte_arrival_on_a_wire():
    wire = UartWire(921600, 50_000)
    wire.write(1_000_000, b"abc")
    first = 1_000_000 + -(-10 * 10**9 // 921600) + 50_000    # one character plus the latency
    assert wire.next_due_ns == first
    assert wire.deliver(first - 1) == b""
    assert wire.deliver(first) == b"a"
    wire.deliver(10**9)
    assert wire.next_due_ns > 10**15                       # empty: nothing ever due


# --------------------------------------------------------------------------- ptys
def test_a_pty_that_lags_keeps_the_rest_and_gives_every_byte_in_order():
    """Writes into a pty its program does not read: the pty takes what fits (the counts say how
    much), keeps the rest pending, and once read hands over every byte in order."""
    with PtyEndpoint() as ep:
        fd = os.open(ep.path, os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            sent = bytes(np.random.default_rng(4).integers(0, 256, 200_000, dtype=np.uint8))
            taken = sum(ep.write(sent[k:k + 1000]) for k in range(0, len(sent), 1000))
            assert 0 < taken < len(sent) and taken + ep.pending == len(sent)   # the pty filled up
            got = bytearray()
            deadline = time.monotonic() + 10.0
            while len(got) < len(sent) and time.monotonic() < deadline:
                taken += ep.write(b"")       # the pending bytes, as the pty frees room
                while select.select([fd], [], [], 0.01)[0]:
                    got += os.read(fd, 65536)
            assert bytes(got) == sent and taken == len(sent) and ep.pending == 0
        finally:
            os.close(fd)


def test_pty_poller_names_the_ptys_a_program_wrote_into():
    with PtyEndpoint() as a, PtyEndpoint() as b:
        poller = PtyPoller([a, b])
        fd = os.open(b.path, os.O_RDWR | os.O_NOCTTY)
        try:
            assert poller.ready() == frozenset()
            os.write(fd, b"hello")     # a pty hands the bytes over a few us after write()
            wait_for(poller.ready, 2.0, "the poller to see the program's bytes")
            assert poller.ready() == {b}
            assert b.read_available() == b"hello"
            assert poller.ready() == frozenset()
        finally:
            os.close(fd)
            poller.close()


# --------------------------------------------------------------------------- plant, world
def test_plant_state_follows_every_change_of_the_physics_state(vehicle):
    """The state read once per step is re-read after a step, a new pose and an ideal command."""
    with Plant(vehicle, ideal=True, z0=2.0) as plant:
        z0 = plant.state().position[2]
        plant.step()
        assert plant.state().position[2] < z0                   # falling
        q = np.array([math.cos(0.3), 0.0, 0.0, math.sin(0.3)])   # yaw 0.6 rad
        plant.set_pose((1.0, -2.0, 3.0), q)
        s = plant.state()
        np.testing.assert_allclose(s.position, [1.0, -2.0, 3.0], atol=1e-12)
        np.testing.assert_allclose(s.quat, q, atol=1e-12)
        plant.command([0.0] * 4, [0.3, -0.2])
        assert plant.arm_angles() == pytest.approx((0.3, -0.2), abs=1e-12)
        np.testing.assert_allclose(plant.state().arm_angles, [0.3, -0.2], atol=1e-12)


def test_the_contact_query_is_skipped_only_where_it_finds_nothing(vehicle):
    """The hquad placed on a grid of poses in and around the tunnel (walls, roof, ground; level and
    rolled 60 deg, arms tilted), one physics step at each: wherever the monitor would skip the
    query, PyBullet's query finds no point; the grid holds poses of both kinds and touching ones."""
    with Plant(vehicle, z0=1.0, ground=False) as plant:
        scene = build_scene(plant.client, load_scene("tunnel"))
        monitor = ContactMonitor(plant.client, plant.body_id, scene)
        skipped = touching = queried_empty = 0
        for x, roll, arms in itertools.product((-0.5, 1.5), (0.0, math.pi / 3), ((0.6, -0.6), (-0.9, 0.3))):
            for y, z in itertools.product(np.arange(-1.2, 1.21, 0.1), np.arange(0.02, 2.6, 0.06)):
                plant.set_pose((x, y, z), (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0))
                plant.command([0.0] * 4, arms)
                plant.step()
                points = pb.getContactPoints(bodyA=plant.body_id, physicsClientId=plant.client)
                if monitor._clear(plant.base_com()):
                    assert points == (), (x, y, z, roll, arms, points)
                    skipped += 1
                elif points:
                    touching += 1
                else:
                    queried_empty += 1
        assert skipped > 500 and touching > 100 and queried_empty > 100


def test_a_dynamic_body_keeps_the_contact_query_in_every_step(vehicle):
    """The shelf's payload box may come to the vehicle: no step skips the query there."""
    with Plant(vehicle, z0=5.0, ground=False) as plant:
        monitor = ContactMonitor(plant.client, plant.body_id, build_scene(plant.client, load_scene("shelf")))
        assert not monitor._clear(plant.base_com())


class _Recorder:
    """Stands in for a Zenoh publisher and keeps what is put."""

    def __init__(self, publisher) -> None:
        self.publisher, self.payloads = publisher, []

    def put(self, payload: bytes) -> None:
        self.payloads.append(bytes(payload))
        self.publisher.put(payload)


def _sensors(tmp_path):
    """The default sensors with an AHRS delay of 1 ms: its bytes leave between sample steps."""
    data = yaml.safe_load((PARAMS_DIR / "sensors" / "default.yaml").read_text())
    data["ahrs"]["delay"] = {"value": 1.0, "unit": "ms", "source": "test"}
    path = tmp_path / "sensors.yaml"
    path.write_text(yaml.safe_dump(data))
    return load_sensors(path)


def _fly_without_participants(vehicle, tmp_path, skip: bool):
    """0.5 s of a lockstep world with nobody to wait for, hovering in gusts; with ``skip``
    False every part of every step runs (what is due is forced to 'now')."""
    from params import GRAVITY
    tmp_path.mkdir(parents=True)
    cfg = WorldConfig(vehicle=vehicle, sensors=_sensors(tmp_path), links=load_links("default"),
                      scene=load_scene("open"), seed=3, bus_listen=f"tcp/127.0.0.1:{free_tcp_port()}",
                      dev_dir=tmp_path / "dev", start_position=(0.0, 0.0, 5.0), wind_mean=(0.4, 0.0, 0.0),
                      wind_gust_std=0.3)
    with World(cfg) as world:
        world._pub_mocap, world._pub_truth = _Recorder(world._pub_mocap), _Recorder(world._pub_truth)
        world.plant.command([vehicle.mass * GRAVITY / 4.0] * 4, [0.1, -0.1])
        fc = os.open(world.device_paths["fc"], os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        timeline = []   # per step: fc bytes into the pty, payloads published
        try:
            for _ in range(600):
                if not skip:
                    world._sense_due = world._devices_due = 0
                world.step()
                timeline.append((world.fc.to_program.stats.bytes_delivered, len(world._pub_mocap.payloads),
                                 len(world._pub_truth.payloads)))
            got = bytearray()

            def arrived() -> bool:
                while select.select([fc], [], [], 0.0)[0]:
                    got.extend(os.read(fc, 65536))
                return len(got) >= world.fc.to_program.stats.bytes_delivered
            wait_until(arrived, 2.0, 0.005, "the AHRS bytes from the pty")
        finally:
            os.close(fc)
        s = world.plant.state()
        return (bytes(got), timeline, world._pub_mocap.payloads, world._pub_truth.payloads,
                F64x3.pack(*s.position) + F64x3.pack(*s.velocity), world.fc.to_program.stats)


def test_a_world_skipping_idle_parts_is_the_world_doing_every_part(vehicle, tmp_path):
    """Same AHRS bytes at the same steps (and latency sums), same payloads, same plant."""
    fast = _fly_without_participants(vehicle, tmp_path / "fast", skip=True)
    full = _fly_without_participants(vehicle, tmp_path / "full", skip=False)
    assert fast == full
    fc, _, mocap, truth, _, fc_stats = fast
    assert len(fc) == fc_stats.bytes_delivered > 5_500      # 0.5 s of the AHRS stream
    assert len(truth) == 60 and len(mocap) >= 55
