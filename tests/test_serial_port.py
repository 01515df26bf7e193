"""The programs' byte port on a real pty: a device that stops reading never blocks the writer."""
from __future__ import annotations

import os
import time

import pytest

from params.serial_port import SerialPort, SerialPortError


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    yield master, os.ttyname(slave)
    for fd in (master, slave):
        try:
            os.close(fd)
        except OSError:
            pass


def test_a_full_buffer_drops_and_counts_instead_of_blocking(pty_pair):
    """Nobody drains the far end (a hung Maestro, a full radio buffer): every write returns at once
    with what the tty took, the rest is counted as dropped, and the first bytes arrive intact."""
    master, path = pty_pair
    port = SerialPort(path)
    frame = bytes(range(256)) * 4
    t0 = time.monotonic()
    written = [port.write(frame) for _ in range(400)]          # ~400 kB into a few-kB pty buffer
    assert time.monotonic() - t0 < 2.0
    assert sum(written) == port.bytes_out < 400 * len(frame)
    assert port.bytes_dropped == 400 * len(frame) - port.bytes_out > 0
    assert written[-1] == 0                                     # full: nothing more was taken
    got = os.read(master, len(frame))
    assert got == frame[:len(got)]
    port.close()


def test_a_vanished_device_is_an_error_naming_the_path(pty_pair):
    master, path = pty_pair
    port = SerialPort(path)
    os.close(master)
    with pytest.raises(SerialPortError, match=path):
        port.write(b"x" * 10)
    port.close()


@pytest.mark.skipif(not os.uname().sysname == "Linux", reason="termios2 (BOTHER) is Linux's")
def test_a_rate_without_a_termios_constant_is_set_through_termios2(pty_pair):
    """The Maestro's fastest fixed rate, 200 000 baud (vt6's actuator UART), has no Bxxx constant."""
    import array
    import fcntl
    from params.serial_port import _TCGETS2
    master, path = pty_pair
    port = SerialPort(path, 200_000)
    buf = array.array("I", [0] * 11)
    fcntl.ioctl(port.fd, _TCGETS2, buf)
    assert buf[9] == buf[10] == 200_000
    port.write(b"\x9f\x01")
    assert os.read(master, 2) == b"\x9f\x01"
    with pytest.raises(SerialPortError, match="unsupported baud rate"):
        SerialPort(path, 5_000_000)


def test_read_available_takes_every_byte_and_never_reads_an_empty_discipline(pty_pair, monkeypatch):
    """What arrives in many writes (more than the line discipline's 4 kB buffer) comes out whole and
    in order; and no read() is issued on an empty discipline, the one read that waits for the tty's
    kworker even on a non-blocking descriptor (n_tty_read's flush wait: up to 250 ms a cycle on a
    loaded machine).  The old loop read until EAGAIN: one empty read every call."""
    master, path = pty_pair
    port = SerialPort(path)
    sent = bytes(i % 251 for i in range(20_000))
    got = bytearray()
    reads: list[int] = []
    real_read = os.read

    def counted(fd, n):
        if fd != port.fd:
            return real_read(fd, n)
        reads.append(0)                 # a read issued: 0 until it returns bytes (EAGAIN leaves 0)
        data = real_read(fd, n)
        reads[-1] = len(data)
        return data
    monkeypatch.setattr(os, "read", counted)
    for k in range(0, len(sent), 1000):
        os.write(master, sent[k:k + 1000])
        time.sleep(0.002)
        got += port.read_available()
    deadline = time.monotonic() + 2.0
    while len(got) < len(sent) and time.monotonic() < deadline:
        got += port.read_available()
    assert bytes(got) == sent and port.bytes_in == len(sent)
    assert reads and min(reads) > 0, reads                      # every read found bytes
    assert port.read_available() == b"" and min(reads) > 0      # nothing there: no read at all
    os.close(master)                                            # the far end gone: nothing, no error
    assert port.read_available() == b""
    port.close()
