"""The target's half of a deployment: runs there with the target's python3 (standard library only).

``python3 agent.py probe`` prints the facts the build needs (JSON).  ``python3 agent.py install
<bundle>`` installs the bundle that ``tools/deploy`` uploaded, as one transaction::

    TARGET/releases/.<version>.partial/   venv (--without-pip; pip runs from its wheel), cache
      -> firmware --check with the deployed arguments       fails: removed, nothing else changed
    TARGET/releases/<version>/             renamed once it passed; release.json written last
    TARGET/current -> releases/<version>   switched atomically (rename of a new symlink)
      -> (re)start: systemd unit, or the process directly where systemd does not run
      -> it must stay up for --settle s     fails: current switched back, the previous
                                            release restarted and checked, the new one removed
    older releases pruned (--keep), the previous always kept

Every line it prints is ``step: ...``, ``check: ...`` (the firmware's own lines) or, last,
``RESULT {json}``; the exit status is one of the ``EXIT_*`` below.  A lock (``TARGET/.lock``)
refuses a second deployment at the same time.
"""
from __future__ import annotations

import argparse
import fcntl
import json
import os
import platform
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

EXIT_OK, EXIT_INSTALL, EXIT_CHECK, EXIT_NOT_UP, EXIT_ROLLBACK, EXIT_TARGET = 0, 10, 11, 12, 13, 14
UNIT = "arcflight-firmware.service"
START_S = 60.0
"""How long a unit may take to pass its ExecStartPre self-check and start (imports are slow on a Pi)."""
COMPILE_S = 900.0
"""How long compiling the allocation's kernels may take on the target (about 20 s of CPU on the dev machine)."""
_COMPILE = "import sys, params\nfrom firmware.family import compile_allocation\ncompile_allocation(params.load_vehicle(sys.argv[1]))\n"
"""The install step that compiles the vehicle's allocation kernels into the release (firmware.family)."""


class Failure(Exception):
    def __init__(self, code: int, message: str, **extra):
        super().__init__(message)
        self.code, self.extra = code, extra


def step(text: str) -> None:
    print(f"step: {text}", flush=True)


def probe(target_dir: str) -> dict:
    libc = platform.libc_ver()
    glibc = [int(x) for x in libc[1].split(".")[:2]] if libc[0] == "glibc" and libc[1] else [0, 0]
    return {"python": list(sys.version_info[:2]), "executable": sys.executable, "machine": platform.machine(),
            "glibc": glibc, "user": _user(), "uid": os.geteuid(), "cpus": sorted(os.sched_getaffinity(0)),
            "systemd": os.path.isdir("/run/systemd/system"), "groups": _groups(),
            "systemd_analyze": shutil.which("systemd-analyze") is not None, "writable": _writable(Path(target_dir)),
            "installed": sorted(p.parent.name for p in Path(target_dir, "releases").glob("*/release.json"))}


def _writable(path: Path) -> bool:
    """``path`` can be written, or created (its nearest existing parent can be written)."""
    while not path.exists():
        path = path.parent
    return os.access(path, os.W_OK)


def _user() -> str:
    import pwd
    return pwd.getpwuid(os.geteuid()).pw_name


def _groups() -> list[str]:
    import grp
    return sorted(g.gr_name for g in grp.getgrall())


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


def _tail(text: str, n: int = 8) -> str:
    return "\n".join(text.strip().splitlines()[-n:])


def _sudo(cmd: list[str]) -> list[str]:
    return cmd if os.geteuid() == 0 else ["sudo", "-n", *cmd]


class Deployment:
    def __init__(self, args):
        self.target = Path(args.target_dir)
        self.bundle = Path(args.bundle)
        self.manifest = json.loads((self.bundle / "manifest.json").read_text())
        self.version = self.manifest["version"]
        self.releases = self.target / "releases"
        self.current = self.target / "current"
        self.settle = args.settle
        self.keep = args.keep
        mode = args.service
        if mode == "auto":
            mode = "systemd" if os.path.isdir("/run/systemd/system") else "direct"
        self.mode = mode
        self.fw_args = self.manifest["firmware_args"]
        self.replaced: dict[str, bytes] = {}     # a reused release's former arguments and unit

    def _config(self, version: str) -> tuple[list[str], Path]:
        """(firmware arguments, unit file) a release was deployed with."""
        rel = self.releases / version
        return json.loads((rel / "manifest.json").read_text())["firmware_args"], rel / UNIT

    # ---------------------------------------------------------------- layout
    def prepare(self) -> None:
        for d in (self.releases, self.target / "state", self.target / "log", self.target / "run"):
            try:
                d.mkdir(parents=True, exist_ok=True)
            except PermissionError:
                raise Failure(EXIT_TARGET, f"{self.target} is not writable by {_user()}: create it once with "
                                           f"`sudo install -d -o {_user()} {self.target}`") from None

    def remove_stale(self) -> None:
        for stale in self.releases.glob(".*.partial"):
            step(f"removing {stale.name} (left by an interrupted deployment)")
            shutil.rmtree(stale, ignore_errors=True)

    def active(self) -> str | None:
        try:
            return os.readlink(self.current).split("/")[-1]
        except OSError:
            return None

    # ---------------------------------------------------------------- install
    def install(self) -> tuple[Path, str]:
        """The new release, installed, checked and its unit verified: (its folder, the verification).
        A complete release of this version is reused; a new one appears only once all of it passed."""
        final = self.releases / self.version
        if (final / "release.json").exists():
            step(f"release {self.version} is installed already: re-checking it")
            self.check(final)
            verified = self.verify_unit(final)
            self.replaced = {n: (final / n).read_bytes() for n in ("manifest.json", UNIT)}
            for name in ("manifest.json", UNIT):      # it runs with this deployment's arguments from now on
                shutil.copy2(self.bundle / name, final / name)
            return final, verified
        partial = self.releases / f".{self.version}.partial"
        try:
            self._install_into(partial)
            self.check(partial)
            verified = self.verify_unit(partial)
            shutil.copy2(self.bundle / "manifest.json", partial / "manifest.json")
            shutil.copy2(self.bundle / UNIT, partial / UNIT)
            os.replace(partial, final)
            (final / "release.json").write_text(json.dumps({
                "version": self.version, "installed": time.time(), "python": sys.version.split()[0],
                "firmware_args": self.fw_args}, indent=1) + "\n")
        finally:
            if partial.exists():
                shutil.rmtree(partial, ignore_errors=True)
        step(f"release {self.version} installed in {final}")
        return final, verified

    def _install_into(self, rel: Path) -> None:
        wheels = self.bundle / "wheels"
        pips = sorted(wheels.glob("pip-*.whl"))
        if not pips:
            raise Failure(EXIT_INSTALL, "the bundle has no pip wheel to install with")
        step(f"creating the venv with {sys.executable} {sys.version.split()[0]}")
        r = _run([sys.executable, "-m", "venv", "--without-pip", str(rel / "venv")])
        if r.returncode != 0:
            raise Failure(EXIT_INSTALL, f"python3 -m venv failed: {_tail(r.stderr)}")
        # --no-compile: compiling every module of every package (pymavlink's dozens of dialects) took
        # 14 of 17 s on the dev machine; the self-check imports what the firmware runs, which writes
        # exactly those modules' bytecode
        step(f"installing arcflight-firmware {self.version} from the bundle's {len(list(wheels.glob('*.whl')))} "
             "wheels (no index)")
        env = {k: v for k, v in os.environ.items() if not k.startswith("PIP_")}
        env["PIP_CONFIG_FILE"] = os.devnull        # only the bundle: no index, no site configuration
        r = _run([str(rel / "venv" / "bin" / "python"), f"{pips[-1]}/pip", "install", "--quiet", "--no-index", "--no-compile",
                  "--no-cache-dir", "--disable-pip-version-check", "--find-links", str(wheels),
                  f"arcflight-firmware=={self.version}"], env=env)
        if r.returncode != 0:
            raise Failure(EXIT_INSTALL, f"pip could not install arcflight-firmware {self.version}: "
                                        f"{_tail(r.stderr or r.stdout, 4)}")
        env = dict(os.environ, ARCFLIGHT_CACHE=str(rel / "cache"))
        r = _run([str(rel / "venv" / "bin" / "python"), "-c",
                  "from params.mavlink_dialect import dialect; dialect()"], env=env)
        if r.returncode != 0:
            raise Failure(EXIT_INSTALL, f"generating the MAVLink dialect failed: {_tail(r.stderr)}")
        # numba compiles the allocation's kernels on their first use and caches them beside the
        # sources; the bundle carries no cache, so without this step the self-check below, then the
        # unit's first start (TimeoutStartSec), would each wait on a compilation of minutes on a Pi
        vehicle = self.fw_args[self.fw_args.index("--vehicle") + 1] if "--vehicle" in self.fw_args else "hquad"
        if self._reuse_kernels(rel):
            step("the running release's compiled kernels copied in: numba takes them where firmware/allocation "
                 "is unchanged (its cache is stamped with the package's sources)")
        step(f"compiling the {vehicle} allocation's kernels (numba, once a release)")
        try:
            r = _run([str(rel / "venv" / "bin" / "python"), "-c", _COMPILE, vehicle], env=env, timeout=COMPILE_S)
        except subprocess.TimeoutExpired:
            raise Failure(EXIT_INSTALL, f"compiling the allocation's kernels took over {COMPILE_S:.0f} s") from None
        if r.returncode != 0:
            raise Failure(EXIT_INSTALL, f"compiling the allocation's kernels failed: {_tail(r.stderr)}")

    def _reuse_kernels(self, rel: Path) -> bool:
        """Copy the active release's numba cache of firmware/allocation into ``rel``; True if there was one.
        A kernel whose package stamp differs is compiled again, so a stale copy costs nothing but the copy."""
        old = sorted(self.current.glob("venv/lib/python*/site-packages/firmware/allocation/__pycache__"))
        new = sorted(rel.glob("venv/lib/python*/site-packages/firmware/allocation"))
        if not old or not new:
            return False
        cached = [f for f in old[-1].iterdir() if f.suffix in (".nbi", ".nbc")]
        if not cached:
            return False
        (new[-1] / "__pycache__").mkdir(exist_ok=True)
        for f in cached:
            shutil.copy2(f, new[-1] / "__pycache__" / f.name)
        return True

    def check(self, rel: Path) -> None:
        step(f"self-check: python -m firmware --check {' '.join(self.fw_args)}")
        env = dict(os.environ, ARCFLIGHT_CACHE=str(rel / "cache"))
        r = _run([str(rel / "venv" / "bin" / "python"), "-m", "firmware", "--check", *self.fw_args], env=env,
                 timeout=120)
        lines = [ln for ln in r.stdout.splitlines() if ln.strip()]
        for ln in lines:
            print(f"check: {ln}", flush=True)
        if r.returncode != 0:
            failed = [ln for ln in lines if ln.startswith("FAIL")]
            raise Failure(EXIT_CHECK, "the firmware's self-check failed on the target (exit status "
                                      f"{r.returncode}): " + "; ".join(f.split(None, 1)[1] for f in failed) +
                          (_tail(r.stderr, 3) if not failed else ""), check_exit=r.returncode)

    # ---------------------------------------------------------------- unit
    def verify_unit(self, rel: Path) -> str:
        """systemd-analyze verify on the unit, with ``current`` read as the new release."""
        tool = shutil.which("systemd-analyze")
        if tool is None:
            step("systemd-analyze not found: the unit is not verified here")
            return "not verified (no systemd-analyze)"
        text = (self.bundle / UNIT).read_text().replace(f"{self.current}/", f"{rel}/")
        probe_dir = self.target / "run" / "unit-verify"
        shutil.rmtree(probe_dir, ignore_errors=True)
        probe_dir.mkdir(parents=True)
        (probe_dir / UNIT).write_text(text)
        r = _run([tool, "verify", str(probe_dir / UNIT)])
        shutil.rmtree(probe_dir, ignore_errors=True)
        complaints = [ln for ln in (r.stderr + r.stdout).splitlines() if ln.strip() and UNIT in ln]
        if r.returncode != 0 or complaints:
            raise Failure(EXIT_INSTALL, "systemd-analyze verify refused the unit: " + "; ".join(complaints or
                                                                                             [_tail(r.stderr, 3)]))
        step("unit verified with systemd-analyze verify")
        return "verified"

    # ---------------------------------------------------------------- switch, start, watch
    def switch(self, version: str | None) -> None:
        tmp = self.target / ".current.new"
        if tmp.is_symlink() or tmp.exists():
            tmp.unlink()
        if version is None:
            if self.current.is_symlink():
                self.current.unlink()
            return
        os.symlink(f"releases/{version}", tmp)
        os.replace(tmp, self.current)
        step(f"current -> releases/{version}")

    def start(self, version: str) -> None:
        """Start release ``version`` (``current`` points at it) with the arguments and unit it was deployed with."""
        fw_args, unit_file = self._config(version)
        shutil.copy2(unit_file, self.target / UNIT)
        if self.mode == "systemd":
            unit = Path("/etc/systemd/system") / UNIT
            for cmd in (["install", "-m", "0644", str(unit_file), str(unit)], ["systemctl", "daemon-reload"],
                        ["systemctl", "enable", UNIT], ["systemctl", "restart", UNIT]):
                r = _run(_sudo(cmd))
                if r.returncode != 0:
                    raise Failure(EXIT_NOT_UP, f"`{' '.join(cmd)}` failed: {_tail(r.stderr, 3)}")
            step(f"{UNIT} restarted")
            return
        self.stop_direct()
        log = open(self.target / "log" / "firmware.log", "ab")
        log.write(f"---- {time.strftime('%Y-%m-%dT%H:%M:%S')} starting {self.active()}\n".encode())
        log.flush()
        cmd = [str(self.current / "venv" / "bin" / "python"), "-m", "firmware", *fw_args]
        self._ready = _ReadySocket(f"@arcflight-firmware-notify-{os.getpid()}")
        env = dict(os.environ, PYTHONUNBUFFERED="1", ARCFLIGHT_CACHE=str(self.current / "cache"),
                   NOTIFY_SOCKET=self._ready.name)
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True, close_fds=True, env=env, cwd=self.target / "state")
        (self.target / "run" / "firmware.pid").write_text(f"{proc.pid}\n")
        self._proc = proc
        step(f"firmware started directly (no systemd), pid {proc.pid}, log {self.target}/log/firmware.log")

    def stop_direct(self) -> None:
        pidfile = self.target / "run" / "firmware.pid"
        try:
            pid = int(pidfile.read_text())
        except (OSError, ValueError):
            return
        if _is_firmware(pid, self.target):
            os.kill(pid, signal.SIGINT)
            deadline = time.monotonic() + 5.0
            while _alive(pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
            step(f"stopped the running firmware (pid {pid})")
        pidfile.unlink(missing_ok=True)

    def watch(self) -> None:
        """The started firmware must stay up for ``settle`` s."""
        t0 = time.monotonic()
        if self.mode == "systemd":
            # up once its ExecStartPre check passed (at most START_S), then up for ``settle`` s
            restarts0, up_since = None, None
            while True:
                state = self._unit_state()
                restarts0 = state["NRestarts"] if restarts0 is None else restarts0
                if state["ActiveState"] not in ("active", "activating") or state["NRestarts"] != restarts0:
                    journal = _run(_sudo(["journalctl", "-u", UNIT, "-n", "8", "--no-pager", "-o", "cat"])).stdout
                    raise Failure(EXIT_NOT_UP, f"the firmware did not stay up ({state['ActiveState']}, "
                                               f"{state['NRestarts']} restarts): {_tail(journal, 4)}")
                now = time.monotonic()
                if state["ActiveState"] == "active":
                    up_since = up_since or now
                    if now - up_since >= self.settle:
                        break
                elif now - t0 > START_S:
                    raise Failure(EXIT_NOT_UP, f"{UNIT} did not become active within {START_S:g} s")
                time.sleep(0.2)
            step(f"up for {self.settle:g} s ({UNIT} active)")
            return
        # as systemd's Type=notify: up once the loop said READY=1 (at most START_S), then up for ``settle`` s
        proc, up_since = self._proc, None
        try:
            while up_since is None or time.monotonic() - up_since < self.settle:
                code = proc.poll()
                if code is not None:
                    log = (self.target / "log" / "firmware.log").read_text(errors="replace")
                    raise Failure(EXIT_NOT_UP, f"the firmware exited with status {code} after "
                                               f"{time.monotonic() - t0:.1f} s: {_tail(log, 3)}")
                if up_since is None and self._ready.wait(0.1):
                    up_since = time.monotonic()
                    step(f"loop running after {up_since - t0:.1f} s (READY=1)")
                elif up_since is None and time.monotonic() - t0 > START_S:
                    raise Failure(EXIT_NOT_UP, f"the firmware's loop did not start within {START_S:g} s")
                elif up_since is not None:
                    time.sleep(0.1)
        finally:
            self._ready.close()
        step(f"up for {self.settle:g} s (pid {proc.pid})")

    def _unit_state(self) -> dict:
        out = _run(["systemctl", "show", UNIT, "-p", "ActiveState", "-p", "NRestarts"]).stdout
        state = dict(line.split("=", 1) for line in out.splitlines() if "=" in line)
        return {"ActiveState": state.get("ActiveState", "unknown"), "NRestarts": state.get("NRestarts", "0")}

    # ---------------------------------------------------------------- prune
    def prune(self, keep_also: set[str]) -> None:
        done = []
        for d in self.releases.iterdir():
            try:
                done.append((json.loads((d / "release.json").read_text())["installed"], d.name))
            except (OSError, ValueError, KeyError):
                continue
        done.sort(reverse=True)
        for _, name in done[self.keep:]:
            if name not in keep_also:
                shutil.rmtree(self.releases / name, ignore_errors=True)
                step(f"pruned release {name}")


class _ReadySocket:
    """The notify socket of a direct start, in the abstract namespace (``@name``): where systemd would
    listen for ``READY=1`` (sd_notify(3)); nothing is left on disk."""

    def __init__(self, name: str):
        import socket
        self.name = name
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        self._sock.bind("\0" + name[1:])

    def wait(self, timeout: float) -> bool:
        """True once a datagram with READY=1 arrived (waits at most ``timeout`` s for one)."""
        import select
        if not select.select([self._sock], [], [], timeout)[0]:
            return False
        return b"READY=1" in self._sock.recv(4096).split(b"\n")

    def close(self) -> None:
        self._sock.close()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:   # a zombie of ours is not alive
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _is_firmware(pid: int, target: Path) -> bool:
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    return b"firmware" in cmdline and any(str(target).encode() in a for a in cmdline)


def install(args) -> int:
    d = Deployment(args)
    result = {"version": d.version, "mode": d.mode, "target": str(d.target)}
    try:
        d.prepare()
        lock = open(d.target / ".lock", "w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise Failure(EXIT_TARGET, f"another deployment to {d.target} is running") from None
        d.remove_stale()
        previous = d.active()
        result["previous"] = previous
        _, result["unit"] = d.install()
        d.switch(d.version)
        try:
            d.start(d.version)
            d.watch()
        except Failure as exc:
            step(f"the new release failed: {exc}")
            if previous == d.version:          # the same release, deployed with other arguments: restore those
                for name, data in d.replaced.items():
                    (d.releases / d.version / name).write_bytes(data)
            rolled = rollback(d, previous, failed=d.version if d.version != previous else None)
            raise Failure(EXIT_NOT_UP if rolled else EXIT_ROLLBACK,
                          f"{exc}; " + (f"rolled back to {previous}{' as it was deployed before' if previous == d.version else ''}"
                                        ", which is running" if rolled and previous else
                                        "no previous release to roll back to: nothing runs" if rolled else
                                        f"rolling back to {previous} FAILED too: nothing runs")) from None
        d.prune({d.version, previous} - {None})
        result.update(ok=True, active=d.version)
        print("RESULT " + json.dumps(result), flush=True)
        return EXIT_OK
    except Failure as exc:
        result.update(ok=False, error=str(exc), active=d.active(), **exc.extra)
        print("RESULT " + json.dumps(result), flush=True)
        return exc.code


def rollback(d: Deployment, previous: str | None, failed: str | None) -> bool:
    """Back to ``previous`` (started and watched); the failed release removed.  True if that worked."""
    if d.mode == "direct":
        d.stop_direct()
    elif previous is None:
        _run(_sudo(["systemctl", "stop", UNIT]))
    d.switch(previous)
    if failed is not None:
        shutil.rmtree(d.releases / failed, ignore_errors=True)
        step(f"removed the failed release {failed}")
    if previous is None:
        return True
    try:
        d.start(previous)
        d.watch()
    except Failure as exc:
        step(f"the previous release failed too: {exc}")
        return False
    return True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="agent.py")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("probe").add_argument("--target-dir", required=True)
    p = sub.add_parser("install")
    p.add_argument("bundle")
    p.add_argument("--target-dir", required=True)
    p.add_argument("--service", choices=["auto", "systemd", "direct"], default="auto")
    p.add_argument("--settle", type=float, default=3.0)
    p.add_argument("--keep", type=int, default=3)
    args = ap.parse_args(argv)
    if args.cmd == "probe":
        print(json.dumps(probe(args.target_dir)))
        return 0
    return install(args)


if __name__ == "__main__":
    sys.exit(main())
