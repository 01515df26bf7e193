"""The radio's MAVLink 2 signing key and each program's signing state, on disk (docs/radio.md, "Signing").

Shared by the firmware and the ground (the ground may not import the firmware's I/O, as with
params/serial_port.py).  The key is 32 secret bytes in a file only its owner may read:

* :func:`default_key_path`: ``$XDG_CONFIG_HOME/arcflight/signing.key`` (``~/.config/...``);
* :func:`create_key`: 32 bytes from the OS's random source, written with mode 0600 (the folder
  0700), never over an existing key unless asked (``arcflight signing init --force``);
* :func:`load_key`: the key, or :class:`SigningKeyError` with one line that names the file and
  what is wrong (missing, unreadable, not 32 bytes, readable by others);
* :func:`fingerprint`: what may be printed or logged instead of the key (a hash of it).

The key file holds the 32 raw bytes, or 64 hex digits (a key pasted from elsewhere).

:class:`SigningState` keeps a program's signing timestamp and its peers' stream timestamps
(``firmware.mavlink_codec.Signing.state``) in a small JSON file, so that after a restart the
timestamp does not go back and frames recorded before it are not taken again.  It is written
every ``persist_s`` and on exit (``clean``); after an unclean end (kill, power loss) every stored
timestamp is advanced by ``persist_s`` on loading, since up to that much may not have been
written: a frame sent in that gap cannot be replayed, and a peer whose clock is right is
accepted again at most ``persist_s`` after the restart.  A state of another key is ignored.
"""
from __future__ import annotations

import hashlib
import json
import os
import stat
import threading
from pathlib import Path

KEY_LEN = 32                    # as firmware.mavlink_codec.KEY_LEN (params imports no program)
TICKS_PER_S = 100_000           # signing timestamps count 10 us (firmware.mavlink_codec.TICKS_PER_S)
RADIO_LINK_ID = 1               # the link id both ends of the radio sign with


class SigningKeyError(Exception):
    """The key (or the state file) cannot be used; the message is one line naming the file."""


def default_key_path() -> Path:
    """Where `arcflight signing init` puts the key and the programs look for it."""
    base = os.environ.get("XDG_CONFIG_HOME", "")
    root = Path(base) if os.path.isabs(base) else Path.home() / ".config"
    return root / "arcflight" / "signing.key"


def default_state_path(key_path: str | os.PathLike, role: str) -> Path:
    """A program's signing state file beside its key: ``<key>.<role>-state.json`` (role firmware, ground)."""
    key_path = Path(key_path)
    return key_path.with_name(f"{key_path.name}.{role}-state.json")


def fingerprint(key: bytes) -> str:
    """A short public name of ``key`` (16 hex digits of a hash of it): printable, the key is not."""
    h = hashlib.sha256(b"arcflight signing key fingerprint\0" + key).hexdigest()[:16]
    return "-".join(h[i:i + 4] for i in range(0, 16, 4))


def create_key(path: str | os.PathLike, force: bool = False, key: bytes | None = None) -> bytes:
    """Write ``key`` (default: a new random one) to ``path`` (mode 0600; its folder made 0700 if
    missing); returns it.  An existing file is kept unless ``force`` (then replaced atomically)."""
    path = Path(path)
    if path.exists() and not force:
        raise SigningKeyError(f"{path}: a key exists already (--force replaces it; both ends then need the new one)")
    if key is not None and len(key) != KEY_LEN:
        raise SigningKeyError(f"{path}: a key is {KEY_LEN} bytes, got {len(key)}")
    key = os.urandom(KEY_LEN) if key is None else bytes(key)
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        try:
            os.fchmod(fd, 0o600)             # whatever the umask
            os.write(fd, key)
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot write the key: {exc.strerror or exc}") from None
    return key


def load_key(path: str | os.PathLike) -> bytes:
    """The key in ``path``; :class:`SigningKeyError` (one line) if it cannot be used."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise SigningKeyError(f"{path}: no signing key (create one with `arcflight signing init`; "
                              f"docs/radio.md)") from None
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot read the signing key: {exc.strerror}") from None
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"{path}: the signing key is not a regular file")
    if st.st_mode & 0o077:
        raise SigningKeyError(f"{path}: permissions {stat.S_IMODE(st.st_mode):04o} let others read the signing key; "
                              f"`chmod 600 {path}` (and use a new key if others may have read it)")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{path}: cannot read the signing key: {exc.strerror}") from None
    if len(data) == KEY_LEN:
        return data
    text = data.strip()
    if len(text) == 2 * KEY_LEN:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    raise SigningKeyError(f"{path}: {len(data)} bytes; a signing key file holds {KEY_LEN} bytes "
                          f"(or {2 * KEY_LEN} hex digits)")


def add_arguments(parser, role: str) -> None:
    """A program's signing options (``role``: firmware, ground): --signing-key, --signing-state, --unsigned."""
    parser.add_argument("--signing-key", help="the radio's MAVLink 2 signing key file (default: "
                                              "$XDG_CONFIG_HOME/arcflight/signing.key, ~/.config/...)")
    parser.add_argument("--signing-state", help=f"where the signing timestamps persist (default: beside the key, "
                                                f"<key>.{role}-state.json)")
    parser.add_argument("--unsigned", action="store_true",
                        help="no signing on the radio: anyone on its channel can command the vehicle (bench only)")


def open_signing(key_file: str | os.PathLike | None, state_file: str | os.PathLike | None,
                 role: str) -> tuple[bytes, "SigningState"]:
    """A program's radio key (``key_file`` or the default) and its state file (``state_file`` or
    :func:`default_state_path` of ``role``): what ``firmware.mavlink_codec.Signing`` is built from."""
    key_path = Path(key_file) if key_file else default_key_path()
    key = load_key(key_path)
    return key, SigningState(state_file or default_state_path(key_path, role), key)


class SigningState:
    """A program's signing state file (see the module docstring): :meth:`load` once, :meth:`save` often,
    :meth:`close` at the end (the store of ``firmware.mavlink_codec.Signing``).

    :meth:`save` is called from the radio's receive and send path, i.e. inside the firmware's
    300 Hz cycle: it only hands the state to a writer thread (a write and rename took 1.3 ms
    median, 28 ms p99 on the shared dev machine).  :meth:`close` writes the last state itself."""

    def __init__(self, path: str | os.PathLike, key: bytes, persist_s: float = 2.0):
        self.path = Path(path)
        self.fingerprint = fingerprint(key)
        self.persist_s = persist_s
        self.warning = ""            # why the state file was not used or not written: take_warning()
        self._pending: dict | None = None
        self._wake = threading.Condition()
        self._writer: threading.Thread | None = None
        self._closed = False

    def load(self) -> dict | None:
        """The state to start from (``Signing(state=...)``), or None when there is none to use."""
        try:
            doc = json.loads(self.path.read_text())
            if doc.get("key") != self.fingerprint:
                self.warning = f"{self.path}: signing state of another key, not used"
                return None
            margin = 0 if doc["clean"] is True else round(self.persist_s * TICKS_PER_S)
            streams = [[_byte(s), _byte(c), _byte(k), _stamp(t) + margin] for s, c, k, t in doc["streams"]]
            return {"timestamp": _stamp(doc["timestamp"]) + margin, "streams": streams}
        except FileNotFoundError:
            return None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            self.warning = f"{self.path}: signing state unreadable ({type(exc).__name__}), starting from the clock"
            return None

    def take_warning(self) -> str:
        """The last problem with the file ("" if none), once: for the program's log."""
        warning, self.warning = self.warning, ""
        return warning

    def save(self, state: dict) -> None:
        """Have ``state`` (``Signing.state()``) written soon, by the writer thread; never blocks on the disk."""
        with self._wake:
            if self._closed:
                return
            self._pending = state
            if self._writer is None:
                self._writer = threading.Thread(target=self._write_loop, name="signing-state", daemon=True)
                self._writer.start()
            self._wake.notify()

    def close(self, state: dict) -> None:
        """The program is ending: stop the writer and write ``state`` now, marked clean."""
        with self._wake:
            self._closed = True
            self._pending = None
            self._wake.notify()
        if self._writer is not None:
            self._writer.join(5.0)
        self._write(state, clean=True)

    def _write_loop(self) -> None:
        while True:
            with self._wake:
                while self._pending is None and not self._closed:
                    self._wake.wait()
                if self._closed:
                    return
                state, self._pending = self._pending, None
            self._write(state, clean=False)

    def _write(self, state: dict, clean: bool) -> None:
        """Write ``state`` atomically (a temporary file renamed over the old); ``clean``: the program ended."""
        doc = {"key": self.fingerprint, "clean": clean, **state}
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        try:
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            with os.fdopen(fd, "w") as f:
                json.dump(doc, f)
            os.replace(tmp, self.path)
        except OSError as exc:       # the link goes on; the next save may succeed
            self.warning = f"{self.path}: cannot save the signing state: {exc.strerror or exc}"


def _byte(x) -> int:
    if type(x) is not int or not 0 <= x <= 255:
        raise ValueError(f"{x!r} is not a byte")
    return x


def _stamp(x) -> int:
    if type(x) is not int or not 0 <= x < 1 << 48:
        raise ValueError(f"{x!r} is not a 48-bit timestamp")
    return x
