"""A device whose bytes travel inside the lockstep frames, behind the serial port's interface.

In lockstep SITL a program's emulated UARTs need not be ptys: the bytes SITL delivered into a
device since the previous tick can ride in the TICK itself, and the bytes the program wrote in
its cycle in the DONE (docs/lockstep.md, "Carried devices").  The bytes and the ticks they
belong to are the same as through a pty -- the counts decide which cycle's bytes are which in
both -- but a cycle makes no device syscalls and the kernel moves no flip buffers: one send
and one receive a tick in all.  A :class:`CarriedPort` offers the program what
:class:`params.serial_port.SerialPort` does (``read_exact``, ``read_available``, ``write``,
``close`` and the byte counters), so the program's loop does not know which it has;
:class:`params.lockstep_client.LockstepClient` fills it from each TICK and empties it into
each DONE.  On hardware, in real time and in the HIL and interop runs the port is a real tty.

A program is given a carried device by its path: ``lockstep:<device>`` (what SITL's
``sitl-devices.json`` names when it runs with ``--carry``); :func:`open_port` opens either.
"""
from __future__ import annotations

from params.serial_port import SerialPort, SerialPortError

#: the path prefix of a carried device: ``lockstep:fc``, ``lockstep:radio``, ``lockstep:actuators``
PREFIX = "lockstep:"
#: the most a cycle may write into one carried device (a tty's buffer also takes only so much;
#: what does not fit is dropped and counted, as SerialPort.write does); far above any link's
#: bytes per tick, and well inside a DONE's u16 frame length with every device at it
MAX_CYCLE_BYTES = 8192


class CarriedPort:
    """The program's end of a carried device named ``device`` (see the module docstring)."""

    def __init__(self, device: str) -> None:
        self.device = device
        self.path = PREFIX + device
        self._in = bytearray()    # delivered by the last TICKs, not read yet
        self._out = bytearray()   # written this cycle, for the DONE
        self.bytes_in = 0
        self.bytes_out = 0
        self.bytes_dropped = 0

    # the lockstep client's side
    def deliver(self, data: bytes) -> None:
        """The bytes a TICK carried for this device."""
        self._in += data

    def take(self) -> bytes:
        """What the program wrote since the last call (for the DONE)."""
        out = bytes(self._out)
        self._out.clear()
        return out

    # the program's side: SerialPort's interface
    def read_available(self) -> bytes:
        """Whatever the ticks so far delivered and was not read yet."""
        out = bytes(self._in)
        self._in.clear()
        self.bytes_in += len(out)
        return out

    def read_exact(self, n: int, timeout: float = 2.0) -> bytes:
        """Exactly ``n`` bytes; they came with the TICK, so there is nothing to wait for
        (``timeout`` is SerialPort's): fewer is an error (SerialPortError), as a pty's would be."""
        if len(self._in) < n:
            raise SerialPortError(f"{self.path}: {len(self._in)} of {n} expected bytes were carried by the tick")
        out = bytes(self._in[:n])
        del self._in[:n]
        self.bytes_in += n
        return out

    def write(self, data: bytes) -> int:
        """Take what fits this cycle (:data:`MAX_CYCLE_BYTES`) and return that count; the rest is
        dropped and counted in ``bytes_dropped``, as a full tty's would be."""
        room = max(0, MAX_CYCLE_BYTES - len(self._out))
        taken = bytes(data[:room])
        self._out += taken
        self.bytes_out += len(taken)
        self.bytes_dropped += len(data) - len(taken)
        return len(taken)

    def close(self) -> None:
        """Nothing to release (the lockstep client owns the link)."""

    def __enter__(self) -> "CarriedPort":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_port(path: str, baud: int, device: str) -> SerialPort | CarriedPort:
    """The port at ``path``: a :class:`CarriedPort` for ``lockstep:<device>``, else a
    :class:`SerialPort` (a real UART or a SITL pty) at ``baud``.  A carried path naming another
    device than the one the program opens it as is refused (SerialPortError)."""
    if not path.startswith(PREFIX):
        return SerialPort(path, baud)
    if path != PREFIX + device:
        raise SerialPortError(f"{path}: the {device} port can only be carried as {PREFIX}{device}")
    return CarriedPort(device)


def carried(*ports) -> dict[str, CarriedPort]:
    """{device: port} of the carried ones among ``ports`` (what the lockstep client is given)."""
    return {p.device: p for p in ports if isinstance(p, CarriedPort)}
