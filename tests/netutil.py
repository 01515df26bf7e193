"""Small helpers the process and network tests share: free loopback ports (params/loopback.py), waiting,
STATUSTEXT joining."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import time

from params.loopback import free_tcp_port, free_udp_port  # noqa: F401  (the tests' one source of ports)


@contextlib.contextmanager
def bus_pair():
    """A Zenoh hub listening on a free loopback port and a client connected to it: (hub, client, endpoint)."""
    from params import bus
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = bus.open_session(listen=[endpoint])
    client = bus.open_session(connect=[endpoint])
    try:
        yield hub, client, endpoint
    finally:
        client.close()
        hub.close()


def wait_until(predicate, timeout: float, interval: float = 0.01, what: str = ""):
    """Poll ``predicate()`` every ``interval`` s until it returns something true, and return that;
    fail the test (AssertionError naming ``what``) if ``timeout`` s pass first.  The one poll-until of
    the tests: a wait on a condition instead of a fixed sleep."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what or predicate}")
        time.sleep(interval)


def wait_for(pred, timeout: float, what: str, interval: float = 0.02) -> float:
    """Seconds until pred() holds, asked every ``interval`` s; fails the test after ``timeout`` s."""
    t0 = time.monotonic()
    wait_until(pred, timeout, interval, what)
    return time.monotonic() - t0


def receive(conn, types, until, timeout: float = 5.0) -> list:
    """MAVLink messages of ``types`` from a pymavlink connection until ``until(got)`` holds; fails on timeout."""
    got, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        m = conn.recv_match(type=types, blocking=True, timeout=0.1)
        if m is not None:
            got.append(m)
            if until(got):
                return got
    raise AssertionError(f"timed out waiting for {types}; got {[m.get_type() for m in got]}")


def stop_group(proc: subprocess.Popen, timeout: float = 30.0) -> None:
    """Ctrl-C to a program started with start_new_session=True and its children; SIGKILL if it hangs."""
    os.killpg(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def texts(msgs) -> list[str]:
    """STATUSTEXT texts, MAVLink 2 chunks (same nonzero id) joined."""
    out, open_id = [], None
    for m in msgs:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id and m.id == open_id:
            out[-1] += m.text
        else:
            out.append(m.text)
        open_id = m.id or None
    return out
