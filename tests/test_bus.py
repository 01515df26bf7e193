"""The ground bus: loopback-only Zenoh config, two real sessions, mocap payloads across them."""
from __future__ import annotations

import json
import queue
from pathlib import Path

import numpy as np
import pytest

from params import bus
from params.sensor_schema import load_sensors
from sitl.sensors import Mocap, decode_pose
from sitl.state import VehicleState
from tests.netutil import bus_pair, free_tcp_port, wait_until  # noqa: E402


def own_sockets() -> set[tuple[str, str, str]]:
    """This process's inet sockets as (table, local address hex, state hex), from /proc."""
    inodes = set()
    for fd in Path("/proc/self/fd").iterdir():
        try:
            target = fd.readlink().name
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    found = set()
    for table in ("tcp", "tcp6", "udp", "udp6"):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            cols = line.split()
            if cols[9] in inodes:
                found.add((table, cols[1], cols[3]))
    return found


@pytest.fixture
def hub_and_client():
    with bus_pair() as pair:
        yield pair
    hub, client, _ = pair
    assert hub.is_closed() and client.is_closed()


def test_config_turns_scouting_off_and_keeps_to_the_endpoints():
    ep = "tcp/127.0.0.1:17447"
    hub = bus.zenoh_config(listen=[ep])
    client = bus.zenoh_config(connect=[ep])
    for cfg in (hub, client):
        assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
        assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False
    assert json.loads(hub.get_json("mode")) == "peer"
    assert json.loads(hub.get_json("listen/endpoints")) == [ep]
    assert json.loads(client.get_json("mode")) == "client"
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("connect/endpoints")) == [ep]


@pytest.mark.parametrize("endpoint", ["tcp/0.0.0.0:7447", "tcp/[::]:7447", "tcp/192.168.1.20:7447",
                                      "udp/10.0.0.1:7447", "tcp/example.org:7447"])
def test_non_loopback_endpoints_are_refused(endpoint):
    with pytest.raises(bus.BusError, match="not on loopback"):
        bus.zenoh_config(listen=[endpoint])
    with pytest.raises(bus.BusError, match="not on loopback"):
        bus.zenoh_config(connect=[endpoint])
    # a deployment that names its endpoints may
    assert json.loads(bus.zenoh_config(connect=[endpoint], allow_remote=True)
                      .get_json("connect/endpoints")) == [endpoint]


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7447", "tcp/127.0.0.1", "serial//dev/ttyS0",
                                      "tcp/127.0.0.1:99999"])
def test_malformed_endpoints_are_refused(endpoint):
    with pytest.raises(bus.BusError, match="bad endpoint"):
        bus.zenoh_config(connect=[endpoint])


def test_key_expressions():
    assert bus.key_expr("hquad", bus.MOCAP_POSE) == "arcflight/hquad/mocap/pose"
    assert bus.key_expr("hquad", bus.SIM_TRUTH) == "arcflight/hquad/sim/truth"
    for vehicle, topic in (("h*", "mocap/pose"), ("hquad", "mocap/**"), ("hquad", "mocap//pose"), ("", "x")):
        with pytest.raises(bus.BusError, match="bad key chunk"):
            bus.key_expr(vehicle, topic)


def test_client_without_hub_fails_clearly():
    with pytest.raises(bus.BusError, match="is the hub running"):
        bus.open_session(connect=[f"tcp/127.0.0.1:{free_tcp_port()}"])


def test_sessions_use_loopback_tcp_only():
    """The sessions open no UDP socket (no multicast scouting) and only TCP on 127.0.0.1."""
    before = own_sockets()
    port = free_tcp_port()
    hub = bus.open_session(listen=[f"tcp/127.0.0.1:{port}"])
    client = bus.open_session(connect=[f"tcp/127.0.0.1:{port}"])
    try:
        opened = own_sockets() - before
    finally:
        client.close()
        hub.close()
    assert opened and {table for table, _, _ in opened} == {"tcp"}
    assert all(local.startswith("0100007F:") for _, local, _ in opened)    # 127.0.0.1
    assert ("tcp", f"0100007F:{port:04X}", "0A") in opened                 # the hub's LISTEN


def test_mocap_samples_cross_two_sessions(hub_and_client):
    hub, client, _ = hub_and_client
    received: queue.Queue[bytes] = queue.Queue()
    sub = hub.declare_subscriber(bus.key_expr("hquad", bus.MOCAP_POSE),
                                 lambda sample: received.put(sample.payload.to_bytes()))
    pub = bus.declare_publisher(client, "hquad", bus.MOCAP_POSE)
    wait_until(lambda: pub.matching_status.matching, 5.0, what="the subscription to reach the client")

    cfg = load_sensors("default").mocap
    mocap = Mocap(cfg, np.random.default_rng(3))
    sent = []
    for k in range(60):
        t = k / 120
        state = VehicleState(t, np.array([0.1 * k, -0.2, 1.0]), np.array([1.0, 0, 0, 0]), np.zeros(3),
                             np.zeros(3), np.zeros(2), np.zeros(4))
        mocap.sample(state)
        for payload in mocap.emit(round(t * 1e9) + round(cfg.latency * 1e9)):
            pub.put(payload)
            sent.append(payload)
    got = [received.get(timeout=5.0) for _ in sent]
    assert got == sent and len(sent) >= 55
    poses = [decode_pose(p) for p in got]
    assert [p.seq for p in poses] == sorted(p.seq for p in poses)
    for p in poses:
        assert p.position[0] == pytest.approx(0.1 * p.seq, abs=2e-3)    # 0.2 mm noise, 10 sigma
    pub.undeclare()
    sub.undeclare()


def test_a_record_publisher_batches_yet_delivers_every_sample_in_order_even_at_close(hub_and_client):
    """Record topics (the logger's) are batched by Zenoh's transmit thread: a burst put faster than
    the link sends still arrives whole and in order, and what is queued when the publishing session
    closes is sent before it goes (the ground closes its session right after its last cycle)."""
    hub, _, endpoint = hub_and_client
    received: queue.Queue[bytes] = queue.Queue()
    sub = hub.declare_subscriber(bus.key_expr("hquad", "ground/estimate"),
                                 lambda sample: received.put(sample.payload.to_bytes()))
    spoke = bus.open_session(connect=[endpoint])
    pub = bus.declare_publisher(spoke, "hquad", "ground/estimate", record=True)
    wait_until(lambda: pub.matching_status.matching, 5.0, what="the subscription to reach the client")
    sent = [k.to_bytes(4, "little") * 50 for k in range(3000)]
    for payload in sent:
        pub.put(payload)
    spoke.close()
    got = []
    while len(got) < len(sent):
        try:
            got.append(received.get(timeout=5.0))
        except queue.Empty:
            break
    assert got == sent
    sub.undeclare()
