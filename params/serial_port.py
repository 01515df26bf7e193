"""The programs' byte port: a serial device opened raw, non-blocking reads, exact reads for lockstep,
non-blocking writes (what does not fit is dropped and counted, never waited for).

One class for both programs' devices (the firmware's flight controller UART, radio and
Maestro; the ground's radio), shared through params as the lockstep client is
(params/lockstep_client.py): ground may not import the firmware's I/O.  It opens a real
UART (/dev/ttyAMA0, /dev/ttyUSB0) or an emulated one (a SITL pty, whose master end is
sitl/pty.py's): both are ttys, configured raw at the given baud rate.  In lockstep the
clock says how many bytes were delivered this cycle, and :meth:`SerialPort.read_exact`
waits for exactly those (a pty may hand bytes over a few microseconds after the writer
returned).  Tests drive programs through tests/fakes/ports.py's in-memory double of it.
"""
from __future__ import annotations

import array
import errno
import fcntl
import os
import select
import struct
import sys
import termios
import tty

_BAUD = {9600: termios.B9600, 19200: termios.B19200, 38400: termios.B38400, 57600: termios.B57600,
         115200: termios.B115200, 230400: termios.B230400, 460800: termios.B460800,
         921600: termios.B921600}
#: Linux's termios2 for a rate with no Bxxx constant (the Maestro's 200000 baud): TCGETS2 / TCSETS2 and
#: BOTHER in c_cflag with the rate in c_ispeed / c_ospeed (asm-generic/termbits.h, as pyserial sets it)
_TCGETS2, _TCSETS2, _BOTHER, _CBAUD = 0x802C542A, 0x402C542B, 0o010000, 0o010017
CUSTOM_BAUD = range(300, 4_000_001)
_INT_ZERO = struct.pack("i", 0)    # FIONREAD's argument: an int the kernel fills in


def _set_custom_baud(fd: int, baud: int) -> None:
    """termios2 with BOTHER: struct termios2 is c_iflag, c_oflag, c_cflag, c_lflag (4 x u32), c_line and
    c_cc[19] (20 B, padded to 5 u32), then c_ispeed, c_ospeed (u32 at words 9 and 10)."""
    buf = array.array("I", [0] * 11)
    fcntl.ioctl(fd, _TCGETS2, buf)
    buf[2] = (buf[2] & ~_CBAUD & 0xFFFFFFFF) | _BOTHER
    buf[9] = buf[10] = baud
    fcntl.ioctl(fd, _TCSETS2, buf)


def read_waiting(fd: int) -> bytes:
    """The bytes a tty's line discipline holds now (maybe none), read without waiting.

    The kernel's tty layer moves a driver's bytes (a UART's interrupt, a pty's writer) into the
    line discipline in a kworker (flush_to_ldisc).  A read() that finds the discipline empty waits
    for a queued flush to finish (n_tty_read's tty_buffer_flush_work), even on a non-blocking
    descriptor, so on a loaded machine, where that kworker waits for a CPU, the reader waits with
    it: up to 250 ms in one read (SITL at a load of 7 with the firmware at SCHED_FIFO: 2-6 % of
    its cycles over budget, every long one in a pty read).  So only what FIONREAD says is there is
    read: such a read returns at once; bytes still in the kworker's hands arrive at a later call,
    as they would have had the call come a moment earlier.  A tty whose far end closed (EIO) gives
    nothing."""
    chunks = []
    while True:
        try:
            waiting = struct.unpack("i", fcntl.ioctl(fd, termios.FIONREAD, _INT_ZERO))[0]
            if waiting <= 0:
                break
            data = os.read(fd, waiting)
        except BlockingIOError:
            break
        except OSError as exc:
            if exc.errno == errno.EIO:
                break
            raise
        if not data:
            break
        chunks.append(data)
    return b"".join(chunks)


class SerialPortError(OSError):
    """The port cannot be opened or used; the message names the path."""


class SerialPort:
    """A raw, non-blocking tty."""

    def __init__(self, path: str, baud: int = 115200):
        if baud not in _BAUD and (sys.platform != "linux" or baud not in CUSTOM_BAUD):
            raise SerialPortError(f"{path}: unsupported baud rate {baud} (one of {sorted(_BAUD)}, or on Linux "
                                  f"any in [{CUSTOM_BAUD.start}, {CUSTOM_BAUD.stop - 1}])")
        try:
            self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise SerialPortError(f"{path}: cannot open serial port: {exc.strerror}") from None
        self.path = path
        try:
            tty.setraw(self.fd)
            if baud in _BAUD:
                attrs = termios.tcgetattr(self.fd)
                attrs[4] = attrs[5] = _BAUD[baud]
                termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
            else:
                _set_custom_baud(self.fd, baud)
        except (termios.error, OSError):
            pass  # a pty without a line discipline to configure: nothing to set
        self.bytes_in = 0
        self.bytes_out = 0
        self.bytes_dropped = 0

    def read_available(self) -> bytes:
        """Whatever the line discipline holds now (maybe nothing); never waits (:func:`read_waiting`)."""
        out = read_waiting(self.fd)
        self.bytes_in += len(out)
        return out

    def read_exact(self, n: int, timeout: float = 2.0) -> bytes:
        """Exactly ``n`` bytes, waiting up to ``timeout`` s; raises SerialPortError if they do not come."""
        buf = bytearray()
        while len(buf) < n:
            try:
                data = os.read(self.fd, n - len(buf))
            except BlockingIOError:
                data = None
            if data:
                buf += data
                continue
            ready, _, _ = select.select([self.fd], [], [], timeout)
            if not ready:
                raise SerialPortError(f"{self.path}: {len(buf)} of {n} expected bytes arrived within {timeout} s")
        self.bytes_in += n
        return bytes(buf)

    def write(self, data: bytes) -> int:
        """Write what the tty's buffer takes now and return that count; never wait for room.

        A fixed-rate loop must not block on a device that stopped reading (a Maestro that hangs, a
        radio whose buffer is full, a pty nobody drains): what does not fit is dropped and counted in
        ``bytes_dropped``; the next cycle writes fresh values (actuator frames, setpoints), and the
        receivers' framers resynchronise on a cut frame (the Maestro's command byte, MAVLink's STX)."""
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno == 5:   # EIO: the device (or a pty's far end) went away
                    raise SerialPortError(f"{self.path}: the device went away") from None
                raise
            view = view[n:]
        written = len(data) - len(view)
        self.bytes_out += written
        self.bytes_dropped += len(view)
        return written

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1

    def __enter__(self) -> "SerialPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
