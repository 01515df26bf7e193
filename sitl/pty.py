"""SITL's end of an emulated serial device: a pty whose slave the program opens, and one poll over many.

A program under test opens :attr:`PtyEndpoint.path` exactly as it would open
``/dev/ttyUSB0`` (params/serial_port.py, pyserial, pymavlink); SITL holds the master.

**Exact counts across a pty.**  Linux moves pty bytes through a flip buffer
that a kernel worker pushes to the reader: a byte may become readable a few
microseconds *after* the writer's ``write()`` returned.  So a reader must never
infer "no more bytes" from one non-blocking read: it waits for the count it was
told (:meth:`PtyEndpoint.read_exact` on SITL's side, the ``expect`` arguments
of the pumps in sitl/links.py; the program's port's ``read_exact`` on its side).
Writes into a pty whose reader lags are kept and retried on the next write
(the count returned is what the pty accepted).  A program that opens the slave
with pyserial flushes its input on open: bytes written before it opened are
lost, as on a real port.  SITL keeps its own slave fd open so that the pty
never hangs up when a program closes and reopens it.

:class:`PtyPoller` says in one ``epoll`` call which ptys hold bytes to read (an
empty non-blocking read costs a raised BlockingIOError each).
"""
from __future__ import annotations

import os
import select
import time
import tty
from pathlib import Path

from params.serial_port import read_waiting


# --------------------------------------------------------------------------- pty endpoints
class PtyEndpoint:
    """A pty: programs open :attr:`path` (the slave, raw, no echo); SITL holds the master.

    ``symlink``: an optional extra path (e.g. ``runs/<run>/dev/radio-ground``)
    pointing at the slave, replaced if a stale symlink is there, removed on close.
    """

    def __init__(self, symlink: str | Path | None = None):
        self._master, self._slave = os.openpty()
        try:
            tty.setraw(self._slave)
            os.set_blocking(self._master, False)
            self.path = os.ttyname(self._slave)
            self.symlink = self._make_symlink(Path(symlink)) if symlink is not None else None
        except BaseException:
            os.close(self._master)
            os.close(self._slave)
            raise
        self._pending = bytearray()   # bytes for the program the pty has not taken yet

    def _make_symlink(self, link: Path) -> Path:
        if link.is_symlink():
            link.unlink()
        elif link.exists():
            raise FileExistsError(f"{link} exists and is not a symlink: not replacing it")
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(self.path)
        return link

    @property
    def closed(self) -> bool:
        return self._master < 0

    @property
    def pending(self) -> int:
        """Bytes accepted by :meth:`write` that the pty has not taken yet."""
        return len(self._pending)

    def fileno(self) -> int:
        """The master fd (for select)."""
        return self._master

    def read_available(self) -> bytes:
        """Whatever the program has written so far (may be b''); never blocks, never waits for the
        tty's kworker (params/serial_port.read_waiting)."""
        return read_waiting(self._master)

    def read_exact(self, n: int, timeout: float) -> bytes:
        """Exactly ``n`` bytes the program wrote, waiting up to ``timeout`` s (wall clock).

        Raises TimeoutError if fewer arrived (the bytes already read are lost to
        the caller: a lockstep count mismatch is a protocol error, not a retry).
        """
        out = bytearray()
        deadline = time.monotonic() + timeout
        while len(out) < n:
            remaining = deadline - time.monotonic()
            if remaining <= 0 or not select.select([self._master], [], [], remaining)[0]:
                raise TimeoutError(f"{self.path}: got {len(out)} of {n} bytes within {timeout} s")
            try:
                out += os.read(self._master, n - len(out))
            except BlockingIOError:
                continue
        return bytes(out)

    def write(self, data: bytes) -> int:
        """Give bytes to the program; returns how many the pty took now (older pending first)."""
        written = 0
        if not self._pending:   # the usual case: the bytes go straight in, no copy kept
            if not data:
                return 0
            try:
                written = os.write(self._master, data)
            except BlockingIOError:
                pass
            if written == len(data):
                return written
            self._pending += data[written:]
            if not written:
                return 0
        else:
            self._pending += data
        while self._pending:
            try:
                k = os.write(self._master, self._pending)
            except BlockingIOError:
                break
            del self._pending[:k]
            written += k
        return written

    def close(self) -> None:
        """Free the fds and remove the symlink (idempotent)."""
        if self.closed:
            return
        if self.symlink is not None and self.symlink.is_symlink() \
                and os.readlink(self.symlink) == self.path:
            self.symlink.unlink()
        os.close(self._master)
        os.close(self._slave)
        self._master = self._slave = -1

    def __enter__(self) -> "PtyEndpoint":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"PtyEndpoint({self.path}{' -> ' + str(self.symlink) if self.symlink else ''})"


_NOTHING: frozenset = frozenset()


class PtyPoller:
    """Which of some ptys hold bytes from their programs, in one ``epoll`` call.

    An empty non-blocking read costs a raised BlockingIOError per pty; one poll over
    all of them tells the same (readable = a read would return bytes) for less.
    Closing a pty removes it from the poll set.
    """

    def __init__(self, endpoints) -> None:
        self._epoll = select.epoll()
        self._by_fd = {}
        try:
            for ep in endpoints:
                self._epoll.register(ep.fileno(), select.EPOLLIN)
                self._by_fd[ep.fileno()] = ep
        except BaseException:
            self._epoll.close()
            raise

    def ready(self) -> frozenset:
        """The endpoints a read would return bytes from now (or report an error on)."""
        if not self._by_fd:        # a world whose devices are all carried in the lockstep frames
            return _NOTHING
        events = self._epoll.poll(0)
        return frozenset(self._by_fd[fd] for fd, _ in events) if events else _NOTHING

    def close(self) -> None:
        self._epoll.close()
