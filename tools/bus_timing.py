"""Put and put-to-callback times of payloads on a loopback Zenoh hub/client pair (for the benchmarks)."""
from __future__ import annotations

import threading
import time
from typing import Iterable

from params import bus
from params.loopback import free_tcp_port


def loopback_latency(topic: str, payloads: Iterable[bytes], wait_s: float = 1.0) -> tuple[list[float], list[float]]:
    """(put durations, put-to-callback latencies) in seconds, one payload at a time, on a fresh pair."""
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = bus.open_session(listen=[endpoint])
    client = bus.open_session(connect=[endpoint])
    try:
        arrived = threading.Event()
        t_recv = [0.0]

        def on_sample(_sample) -> None:
            t_recv[0] = time.perf_counter()
            arrived.set()

        sub = hub.declare_subscriber(bus.key_expr("bench", topic), on_sample)
        pub = bus.declare_publisher(client, "bench", topic)
        deadline = time.monotonic() + 5.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.01)
        put, latency = [], []
        for payload in payloads:
            arrived.clear()
            t0 = time.perf_counter()
            pub.put(payload)
            put.append(time.perf_counter() - t0)
            if arrived.wait(wait_s):
                latency.append(t_recv[0] - t0)
        sub.undeclare()
        pub.undeclare()
    finally:
        client.close()
        hub.close()
    return put, latency
