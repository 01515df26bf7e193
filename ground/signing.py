"""`arcflight signing`: the radio's MAVLink 2 signing key (docs/radio.md, "Signing").

    arcflight signing init [--force] [--key-file PATH]    # a new 32-byte key, mode 0600
    arcflight signing show [--key-file PATH]              # where it is and its fingerprint
    arcflight signing passphrase --key-file PATH [--force]   # the key MAVProxy / QGC make of a passphrase

The key goes to ``$XDG_CONFIG_HOME/arcflight/signing.key`` (``~/.config/arcflight/signing.key``)
unless ``--key-file`` names another file; the firmware and the ground read it from there (their
``--signing-key``).  Nothing prints the key: only its fingerprint, which is the same on the
vehicle and the ground when both have the same key.  ``init`` refuses to replace a key unless
``--force`` (key rotation: docs/radio.md).  ``passphrase`` reads a passphrase (from the terminal
without echo, or one line of stdin) and writes the key MAVProxy's ``signing setup PASSPHRASE`` and
QGroundControl derive from it (SHA-256 of it): the GCS endpoint's ``--gcs-signing-key`` when it
listens beyond loopback (docs/gcs.md, "Signing").  Exit codes: 0 done, 2 the key cannot be made or used.
"""
from __future__ import annotations

import argparse
import getpass
import sys
from pathlib import Path

from params.signing_key import SigningKeyError, create_key, default_key_path, fingerprint, load_key

from .endpoint_signing import key_from_passphrase

EXIT_OK, EXIT_USAGE = 0, 2


def register(sub) -> argparse.ArgumentParser:
    """Register `signing` on the CLI's subparsers (ground/cli.py)."""
    p = sub.add_parser("signing", help="MAVLink 2 signing keys: init, show, passphrase",
                       description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("action", choices=["init", "show", "passphrase"])
    p.add_argument("--key-file", type=Path, help=f"the key file (default {default_key_path()})")
    p.add_argument("--force", action="store_true", help="init: replace an existing key (both ends need the new one)")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    path = args.key_file or default_key_path()
    try:
        if args.action == "init":
            existed = path.exists()
            key = create_key(path, force=args.force)
            print(f"{'replaced' if existed else 'created'} {path} (32 bytes, mode 0600), fingerprint {fingerprint(key)}")
            print("give the vehicle the same key: docs/radio.md, \"Signing\""
                  + (" (the old key no longer works on this end)" if existed else ""))
        elif args.action == "passphrase":
            if args.key_file is None:
                raise SigningKeyError("passphrase: give --key-file (the radio's key stays random: init)")
            key = create_key(path, force=args.force, key=key_from_passphrase(_read_passphrase()))
            print(f"wrote {path} (mode 0600), fingerprint {fingerprint(key)}: the GCS endpoint's --gcs-signing-key")
        else:
            print(f"{path}: fingerprint {fingerprint(load_key(path))}")
    except SigningKeyError as exc:
        print(f"arcflight signing: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


def _read_passphrase() -> str:
    """The passphrase: asked without echo on a terminal, else the first line of stdin (ASCII, not empty)."""
    text = getpass.getpass("signing passphrase: ") if sys.stdin.isatty() else sys.stdin.readline().rstrip("\r\n")
    if not text or not text.isascii():
        raise SigningKeyError("the passphrase must be non-empty ASCII (MAVProxy's rule)")
    return text
