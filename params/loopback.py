"""Free loopback ports for a listener another process will bind: the launchers' Zenoh hub, the benches'
and the tests' endpoints.

A port found by binding to 0 and closing is an ephemeral one: the next socket anything binds to 0, or
any outgoing connection, may be handed that very port before its listener binds it.  That happened in
a clean-clone test run (tests/test_gcs_endpoint.py: the endpoint and its client both on 54855).  The
ports handed out here are drawn below the kernel's ephemeral range, where no bind to 0 and no outgoing
connection ever lands; two processes drawing at once are kept apart by each drawing at random.
"""
from __future__ import annotations

import random
import socket

LOW_PORT = 20000          # the handed-out ports: from here to the kernel's ephemeral range
_rng = random.Random()    # seeded per process from the OS: two processes draw apart


def ephemeral_low() -> int:
    """The first port of the kernel's ephemeral range (what a bind to port 0 or a connect takes)."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def _free_port(kind: int) -> int:
    """A port of ``kind`` on 127.0.0.1 that is free now, drawn below the ephemeral range; the kernel's
    own choice only where that range leaves no room below it."""
    low, high = LOW_PORT, ephemeral_low()
    for _ in range(200) if high - low >= 1000 else ():
        port = _rng.randrange(low, high)
        with socket.socket(socket.AF_INET, kind) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that is free now and that no ephemeral bind will take."""
    return _free_port(socket.SOCK_DGRAM)


def free_tcp_port() -> int:
    """A TCP port on 127.0.0.1 that is free now and that no ephemeral bind will take."""
    return _free_port(socket.SOCK_STREAM)
