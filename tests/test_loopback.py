"""params/loopback.py: the ports handed to listeners lie below the kernel's ephemeral range and are free."""
from __future__ import annotations

import socket

from params import loopback


def test_ports_are_drawn_below_the_ephemeral_range_and_are_free():
    high = loopback.ephemeral_low()
    for draw, kind in [(loopback.free_tcp_port, socket.SOCK_STREAM), (loopback.free_udp_port, socket.SOCK_DGRAM)]:
        ports = [draw() for _ in range(30)]
        assert all(loopback.LOW_PORT <= p < high for p in ports), (ports, high)
        assert len(set(ports)) > 20                   # drawn at random: two processes keep apart
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", ports[-1]))          # free: a listener can take it


def test_a_taken_port_is_not_handed_out(monkeypatch):
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    draws = iter([port, port, *range(port + 1, port + 100)])     # the taken one twice, then others
    monkeypatch.setattr(loopback._rng, "randrange", lambda low, high: next(draws))
    monkeypatch.setattr(loopback, "LOW_PORT", 1024)
    monkeypatch.setattr(loopback, "ephemeral_low", lambda: 65535)
    try:
        assert loopback.free_tcp_port() != port
    finally:
        taken.close()


def test_no_room_below_the_range_leaves_the_choice_to_the_kernel(monkeypatch):
    monkeypatch.setattr(loopback, "ephemeral_low", lambda: loopback.LOW_PORT + 10)
    port = loopback.free_tcp_port()
    assert port >= loopback.LOW_PORT + 10 or port < loopback.LOW_PORT    # the kernel's ephemeral pick
