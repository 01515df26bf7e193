"""make deploy / arcflight deploy: put the firmware on a companion computer over SSH.

    python -m tools.deploy pi@vehicle.local [--port 22] [--ssh-key KEY] [--target-dir /opt/arcflight]
           [--vehicle hquad] [--fc /dev/ttyAMA0] [--radio /dev/ttyUSB0] [--actuators /dev/ttyACM0]
           [--rt-priority 80] [--cpu N] [--service auto|systemd|direct]

Builds the firmware-only wheel (tools/deploy/build.py), asks the target what it runs (Python,
machine, glibc, systemd), makes a wheelhouse for it, uploads wheel, wheelhouse, unit and the
target-side agent in one tar stream and runs the agent (tools/deploy/agent.py), which installs
``TARGET/releases/<version>/`` with its venv, checks it with ``python -m firmware --check``,
switches ``TARGET/current``, (re)starts the unit and rolls back if the new firmware does not stay
up.  The radio's signing key (``--signing-key``, default the ground's own,
``~/.config/arcflight/signing.key``) goes to ``TARGET/state/signing.key`` (0600) through SSH
only, never in the bundle, before the self-check.  docs/deploy.md has the whole story.

exit status: 0 deployed; 1 the target refused it (install, self-check, or the firmware did not
come up: the previous release is active and running); 2 bad usage or the build failed; 3 the
target cannot be reached (nothing changed); 4 rolling back failed too (nothing runs).
"""
from __future__ import annotations

import argparse
import getpass
import json
import shlex
import shutil
import sys
import tempfile
import time
import uuid
from pathlib import Path

from params.signing_key import SigningKeyError, default_key_path, fingerprint, load_key

from .build import BuildError, Target, build_wheel, wheelhouse
from .remote import Host, RemoteError, run, tar_folder
from .unit import UNIT_NAME, FirmwareConfig, render, signing_key_path

ROOT = Path(__file__).resolve().parents[2]
AGENT = Path(__file__).resolve().parent / "agent.py"
CACHE = ROOT / "build" / "deploy"
EXIT_OK, EXIT_REFUSED, EXIT_USAGE, EXIT_UNREACHABLE, EXIT_NOTHING_RUNS = 0, 1, 2, 3, 4
_AGENT_EXIT = {0: EXIT_OK, 10: EXIT_REFUSED, 11: EXIT_REFUSED, 12: EXIT_REFUSED, 13: EXIT_NOTHING_RUNS,
               14: EXIT_REFUSED}


def _cpu(text: str):
    """--cpu: a CPU number, ``none``, or ``last`` (the target's last CPU, found when it is probed)."""
    return text if text == "last" else None if text in ("none", "") else int(text)


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="arcflight deploy", description=__doc__.split("\n\n")[0],
                                 epilog="exit status" + __doc__.split("exit status", 1)[1],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("host", help="user@host of the companion computer")
    ap.add_argument("--port", type=int, help="its SSH port (default: ssh's)")
    ap.add_argument("--ssh-key", help="private key file (default: ssh's)")
    ap.add_argument("--known-hosts", help="known_hosts file to use (default: ssh's)")
    ap.add_argument("--accept-new-host-key", action="store_true", help="trust a host key seen the first time")
    ap.add_argument("--target-dir", default="/opt/arcflight", help="where releases live (default /opt/arcflight)")
    ap.add_argument("--vehicle", default="hquad")
    ap.add_argument("--gains", default=None, help="gains file (default: the vehicle's name)")
    ap.add_argument("--fc", default="/dev/ttyAMA0", help="the flight controller's UART (TELEM2 of the Pixhawk)")
    ap.add_argument("--fc-baud", type=int, default=921600)
    ap.add_argument("--radio", default="/dev/ttyUSB0", help="the XBee's serial device")
    ap.add_argument("--radio-baud", type=int, default=115200)
    ap.add_argument("--actuators", default="/dev/ttyACM0", help="the Maestro servo/ESC controller")
    ap.add_argument("--actuators-baud", type=int, help="default: the vehicle file's actuators.baud, else 115200")
    ap.add_argument("--manipulator", action="store_true", help="the vehicle carries its 1-DOF arm")
    ap.add_argument("--rt-priority", type=int, default=80, help="SCHED_FIFO priority of the loop (0: none)")
    ap.add_argument("--cpu", type=_cpu, default="last", help="CPU to pin the loop to (default: the target's "
                    "last CPU; none: no pinning)")
    ap.add_argument("--service", choices=["auto", "systemd", "direct"], default="auto",
                    help="start it with systemd or directly (auto: systemd where it runs)")
    ap.add_argument("--settle", type=float, default=3.0, help="seconds the new firmware must stay up")
    ap.add_argument("--keep", type=int, default=3, help="releases kept on the target (the previous always)")
    ap.add_argument("--source", type=Path, default=ROOT, help="project tree to build from (default this one)")
    ap.add_argument("--wheelhouse", type=Path, help="a folder of wheels for the target instead of downloading")
    ap.add_argument("--print-unit", action="store_true", help="print the systemd unit it would install and exit")
    ap.add_argument("--signing-key", help="the radio's signing key to install on the target (default: this "
                    "host's, $XDG_CONFIG_HOME/arcflight/signing.key; `arcflight signing init` makes it)")
    return ap


def _say(text: str) -> None:
    print(text, flush=True)


def _config(args, cpus: list[int]) -> FirmwareConfig:
    cpu = args.cpu if args.cpu != "last" else (cpus[-1] if len(cpus) > 1 else None)
    return FirmwareConfig(vehicle=args.vehicle, gains=args.gains or args.vehicle, fc=args.fc, fc_baud=args.fc_baud,
                          radio=args.radio, radio_baud=args.radio_baud, actuators=args.actuators,
                          actuators_baud=args.actuators_baud, rt_priority=args.rt_priority or None, cpu=cpu,
                          manipulator=args.manipulator)


def deploy(args) -> int:
    t0 = time.monotonic()
    host = Host(args.host, args.port, args.ssh_key, args.known_hosts, args.accept_new_host_key)
    target_dir = args.target_dir.rstrip("/") or "/"
    if args.print_unit:
        user = args.host.split("@", 1)[0] if "@" in args.host else getpass.getuser()
        _say(render(_config(args, [0, 1]), target_dir, user, ["dialout"]))
        return EXIT_OK
    try:
        key = load_key(args.signing_key or default_key_path())
    except SigningKeyError as exc:
        _say(f"deploy: {exc}")
        return EXIT_USAGE
    with tempfile.TemporaryDirectory(prefix="arcflight-deploy-") as tmp:
        bundle = Path(tmp) / "bundle"
        wheels = bundle / "wheels"
        try:
            r = run(host, ["python3", "-", "probe", "--target-dir", target_dir], stdin=AGENT.read_bytes(), timeout=60)
        except RemoteError as exc:
            _say(f"deploy: {exc}; nothing changed")
            return EXIT_UNREACHABLE
        if r.returncode != 0:
            _say(f"deploy: {host.label} has no usable python3 (>= 3.10 needed): {r.stderr.strip()[-300:]}")
            return EXIT_REFUSED
        facts = json.loads(r.stdout.strip().splitlines()[-1])
        if tuple(facts["python"]) < (3, 10):
            _say(f"deploy: {host.label} runs Python {'.'.join(map(str, facts['python']))}; the firmware needs >= 3.10")
            return EXIT_REFUSED
        if not facts["writable"]:
            _say(f"deploy: {target_dir} on {host.label} is not writable by {facts['user']}: create it once with "
                 f"`sudo install -d -o {facts['user']} {target_dir}`; nothing changed")
            return EXIT_REFUSED
        try:
            wheel, version = build_wheel(args.source, CACHE / "wheels")
        except (BuildError, OSError) as exc:
            _say(f"deploy: {exc}")
            return EXIT_USAGE
        _say(f"deploy: firmware {wheel.name}")
        target = Target(tuple(facts["python"]), facts["machine"], tuple(facts["glibc"]))
        _say(f"deploy: {host.label}: Python {'.'.join(map(str, target.python))} on {target.machine}, glibc "
             f"{'.'.join(map(str, target.glibc))}, {'systemd' if facts['systemd'] else 'no systemd'}, "
             f"user {facts['user']}")
        wheels.mkdir(parents=True)
        if version in facts["installed"]:
            _say(f"deploy: {version} is installed there already: sending no wheels")
        else:
            try:
                house = args.wheelhouse or wheelhouse(target, CACHE)
            except BuildError as exc:
                _say(f"deploy: {exc}")
                return EXIT_USAGE
            for w in [wheel, *sorted(house.glob("*.whl"))]:
                shutil.copy2(w, wheels / w.name)
        cfg = _config(args, facts["cpus"])
        groups = [g for g in ("dialout", "tty") if g in facts["groups"]] if facts["uid"] != 0 else []
        (bundle / UNIT_NAME).write_text(render(cfg, target_dir, facts["user"], groups))
        (bundle / "manifest.json").write_text(json.dumps({"version": version, "firmware_args": cfg.args(target_dir)},
                                                         indent=1))
        shutil.copy2(AGENT, bundle / "agent.py")
        incoming = f"{target_dir}/.incoming-{uuid.uuid4().hex[:8]}"
        payload = tar_folder(bundle)
        try:
            r = run(host, ["sh", "-c", f"mkdir -p {shlex.quote(incoming)} && tar -xf - -C {shlex.quote(incoming)}"],
                    stdin=payload, timeout=300)
            if r.returncode != 0:
                _say(f"deploy: uploading to {host.label}:{incoming} failed: {r.stderr.strip()[-300:]}; nothing changed")
                return EXIT_REFUSED
            _say(f"deploy: uploaded {len(payload) / 1e6:.1f} MB ({len(list(wheels.glob('*.whl')))} wheels)")
            where = signing_key_path(target_dir)
            r = run(host, ["sh", "-c", f"umask 077 && mkdir -p {shlex.quote(where.rsplit('/', 1)[0])} && "
                           f"cat > {shlex.quote(where)}.tmp && mv {shlex.quote(where)}.tmp {shlex.quote(where)}"],
                    stdin=key, timeout=60)
            if r.returncode != 0:
                _say(f"deploy: installing the signing key in {host.label}:{where} failed: {r.stderr.strip()[-300:]}")
                return EXIT_REFUSED
            _say(f"deploy: signing key {fingerprint(key)} in {where} (0600)")
            agent = shlex.join(["python3", f"{incoming}/agent.py", "install", incoming, "--target-dir", target_dir,
                                "--service", args.service, "--settle", str(args.settle), "--keep", str(args.keep)])
            result = {}

            def progress(line: str) -> None:
                if line.startswith("RESULT "):
                    result.update(json.loads(line[7:]))
                else:
                    _say(f"  {line}")
            r = run(host, ["sh", "-c", f"{agent}; rc=$?; rm -rf {shlex.quote(incoming)}; exit $rc"],
                    timeout=900, stream=progress)
        except RemoteError as exc:
            _say(f"deploy: {exc}")
            return EXIT_UNREACHABLE
    elapsed = time.monotonic() - t0
    if not result:
        _say(f"deploy: the agent on {host.label} ended without a result (exit status {r.returncode}): "
             f"{r.stderr.strip()[-300:]}")
        return EXIT_REFUSED
    if result.get("ok"):
        prev = f"; previous {result['previous']} kept for rollback" if result.get("previous") not in (None, version) \
            else ""
        _say(f"deploy: arcflight-firmware {version} is running on {host.label} ({result['mode']}, unit "
             f"{result.get('unit')}) in {target_dir}/current, {elapsed:.1f} s{prev}")
        return EXIT_OK
    active = result.get("active")
    _say(f"deploy: {result.get('error')}" + ("" if "rolled back" in str(result.get("error")) else
                                             f"; active release: {active or 'none'}"))
    return _AGENT_EXIT.get(r.returncode, EXIT_REFUSED)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        return deploy(args)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
