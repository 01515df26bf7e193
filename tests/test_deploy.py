"""`make deploy` against a real OpenSSH server started here on 127.0.0.1 (throwaway keys, a target
folder in a temp dir, a free port; CI installs openssh-server in .ci/run).

Systemd does not run in this container, so the deployment starts the installed firmware directly
(``--service direct``) and the unit is verified with ``systemd-analyze verify`` where it exists.
The devices are ptys held open by the test; the firmware runs on them on the monotonic clock.
One sequence of deployments, as on a bench: a good one, a broken build (rolled back), a missing
device (refused, nothing changed), a failed install (nothing half-installed), an unreachable host.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ROOT
from tests.netutil import free_tcp_port

SSHD = shutil.which("sshd") or "/usr/sbin/sshd"
pytestmark = pytest.mark.timeout(240)


@pytest.fixture(scope="module")
def sshd(tmp_path_factory):
    if not os.path.exists(SSHD) or shutil.which("ssh") is None:
        pytest.fail("openssh-server and the ssh client are needed (.ci/run installs them)")
    d = tmp_path_factory.mktemp("sshd")
    for name in ("host_key", "client_key"):
        subprocess.run(["ssh-keygen", "-q", "-t", "ed25519", "-N", "", "-f", str(d / name)], check=True)
    shutil.copy(d / "client_key.pub", d / "authorized_keys")
    port = free_tcp_port()
    (d / "sshd_config").write_text("\n".join([
        f"Port {port}", "ListenAddress 127.0.0.1", f"HostKey {d / 'host_key'}",
        f"AuthorizedKeysFile {d / 'authorized_keys'}", "PasswordAuthentication no", "KbdInteractiveAuthentication no",
        "UsePAM no", "PermitRootLogin prohibit-password", "StrictModes no", f"PidFile {d / 'sshd.pid'}",
        "LogLevel ERROR", ""]))
    os.makedirs("/run/sshd", exist_ok=True)     # sshd's privilege-separation directory
    proc = subprocess.Popen([SSHD, "-D", "-e", "-f", str(d / "sshd_config")], stderr=subprocess.PIPE)
    deadline = time.monotonic() + 10
    ssh = ["ssh", "-p", str(port), "-i", str(d / "client_key"), "-o", "BatchMode=yes",
           "-o", f"UserKnownHostsFile={d / 'known_hosts'}", "-o", "StrictHostKeyChecking=accept-new"]
    while subprocess.run(ssh + [f"{os.environ.get('USER', 'root')}@127.0.0.1", "true"],
                         capture_output=True).returncode != 0:
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() < deadline, "sshd did not accept the key within 10 s"
        time.sleep(0.2)
    from params.signing_key import create_key
    create_key(d / "signing.key")                # the ground's radio signing key, which the deployment installs
    yield {"port": port, "key": str(d / "client_key"), "known_hosts": str(d / "known_hosts"),
           "signing_key": str(d / "signing.key")}
    proc.terminate()
    proc.wait(10)


@pytest.fixture(scope="module")
def devices():
    fds = [os.openpty() for _ in range(3)]
    yield {name: os.ttyname(s) for name, (_, s) in zip(("fc", "radio", "actuators"), fds)}
    for m, s in fds:
        os.close(m)
        os.close(s)


def _deploy(sshd, target: Path, devices: dict, *extra, port=None, source=None, known_hosts=None):
    user = os.environ.get("USER", "root")
    cmd = [sys.executable, "-m", "tools.deploy", f"{user}@127.0.0.1", "--port", str(port or sshd["port"]),
           "--ssh-key", sshd["key"], "--known-hosts", known_hosts or sshd["known_hosts"], "--target-dir", str(target),
           "--fc", devices["fc"], "--radio", devices["radio"], "--actuators", devices["actuators"],
           "--rt-priority", "20", "--cpu", "0", "--service", "direct", "--settle", "2",
           "--signing-key", sshd["signing_key"], *extra]
    if source is not None:
        cmd += ["--source", str(source)]
    t0 = time.monotonic()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=200)
    print(f"deploy{' ' + ' '.join(extra) if extra else ''}{' from ' + source.name if source else ''}: "
          f"exit {r.returncode}, {time.monotonic() - t0:.1f} s")
    return r, time.monotonic() - t0


def _running(target: Path) -> tuple[int, str] | None:
    """(pid, release) of the firmware the target runs, or None."""
    try:
        pid = int((target / "run" / "firmware.pid").read_text())
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, ValueError):
        return None
    if b"firmware" not in cmd or state == "Z":
        return None
    return pid, os.readlink(target / "current").split("/")[-1]


def _broken_source(tmp: Path) -> Path:
    """A copy of the firmware whose loop dies at start: a build that installs and checks fine."""
    src = tmp / "broken"
    for name in ("firmware", "params"):
        shutil.copytree(ROOT / name, src / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", src / "pyproject.toml")
    app = src / "firmware" / "app.py"
    text = app.read_text()
    head = 'def run(firmware: Firmware, clock, rt_priority: int | None = None, cpu: int | None = None) -> None:\n'
    assert head in text
    app.write_text(text.replace(head, head + '    raise SystemExit("injected fault: the loop does not start")\n'))
    return src


def test_deploy_rollback_refusals(sshd, devices, tmp_path):
    target = tmp_path / "opt-arcflight"
    try:
        # 1. a good deployment: installed, checked, switched, running
        r, t_first = _deploy(sshd, target, devices)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "check: ok    timing" in r.stdout and "check: passed" in r.stdout
        installed = target / "state" / "signing.key"           # the radio's key, 0600, by SSH only
        assert installed.read_bytes() == Path(sshd["signing_key"]).read_bytes()
        assert installed.stat().st_mode & 0o777 == 0o600 and "check: ok    signing" in r.stdout
        running = _running(target)
        assert running is not None, r.stdout
        v1 = running[1]
        release = target / "releases" / v1
        assert (release / "release.json").exists() and (release / "venv" / "bin" / "python").exists()
        assert json.loads((release / "release.json").read_text())["version"] == v1
        unit = (target / "arcflight-firmware.service").read_text()
        for line in ("CPUSchedulingPolicy=fifo", "CPUSchedulingPriority=20", "CPUAffinity=0", "Restart=on-failure",
                     "StandardOutput=journal", f"ExecStart={target}/current/venv/bin/python -m firmware",
                     "ExecStartPre=", "--check"):
            assert line in unit, unit
        if shutil.which("systemd-analyze"):
            assert "unit verified with systemd-analyze verify" in r.stdout
        # the firmware really runs there at the asked priority, from the release's venv
        pid = running[0]
        assert os.sched_getscheduler(pid) == os.SCHED_FIFO and os.sched_getaffinity(pid) == {0}
        assert Path(f"/proc/{pid}/exe").resolve() == (release / "venv" / "bin" / "python").resolve()

        # 2. a broken build (deployed with another priority): it installs and passes its check, then
        #    dies: rolled back, v1 runs again, with the arguments it was deployed with
        r, _ = _deploy(sshd, target, devices, "--rt-priority", "21", source=_broken_source(tmp_path))
        assert r.returncode == 1, r.stdout + r.stderr
        assert "injected fault" in r.stdout and f"rolled back to {v1}, which is running" in r.stdout
        assert "the running release's compiled kernels copied in" in r.stdout     # not compiled again
        after = _running(target)
        assert after is not None and after[1] == v1
        assert os.sched_getparam(after[0]).sched_priority == 20
        assert "CPUSchedulingPriority=20" in (target / "arcflight-firmware.service").read_text()
        assert sorted(p.name for p in (target / "releases").iterdir()) == [v1]    # the failed one removed

        # 3. a missing device: refused by the self-check before anything changes
        before = _running(target)
        r, _ = _deploy(sshd, target, dict(devices, radio="/dev/arcflight-no-such-xbee"))
        assert r.returncode == 1, r.stdout + r.stderr
        assert "/dev/arcflight-no-such-xbee: missing" in r.stdout and "self-check failed" in r.stdout
        assert _running(target) == before                      # same process, untouched

        # 4. a failed install (a wheelhouse without the firmware's dependencies): nothing half-installed
        only_pip = tmp_path / "wheels"
        only_pip.mkdir()
        house = next((ROOT / "build" / "deploy").glob("wheelhouse-*"))
        shutil.copy(next(house.glob("pip-*.whl")), only_pip)
        r, _ = _deploy(sshd, target, devices, "--wheelhouse", str(only_pip), source=_broken_source(tmp_path / "b"))
        assert r.returncode == 1, r.stdout + r.stderr
        assert "pip could not install" in r.stdout
        assert sorted(p.name for p in (target / "releases").iterdir()) == [v1]
        assert not list(target.glob(".incoming-*")) and _running(target) == before

        # 5. an unreachable host: a clear message, exit 3
        r, _ = _deploy(sshd, target, devices, port=free_tcp_port())
        assert r.returncode == 3, r.stdout + r.stderr
        assert "cannot reach" in r.stdout and "Connection refused" in r.stdout and "nothing changed" in r.stdout
        # 6. a host whose key is not known: refused, with what to do (batch mode never prompts)
        unknown = tmp_path / "empty_known_hosts"
        unknown.write_text("")
        r, _ = _deploy(sshd, target, devices, known_hosts=str(unknown))
        assert r.returncode == 3 and "Host key verification failed" in r.stdout and "--accept-new-host-key" in r.stdout
        assert _running(target) == before
        print(f"first deployment {t_first:.1f} s")
    finally:
        running = _running(target)
        if running is not None:
            os.kill(running[0], signal.SIGINT)


def test_print_unit_names_the_device_units_as_systemd_does_and_arcflight_deploy_is_the_tool():
    by_id = "/dev/serial/by-id/usb-FTDI_FT232R_USB_UART_A10K-if00-port0"
    r = subprocess.run([sys.executable, "-m", "ground", "deploy", "pi@vehicle", "--print-unit", "--radio", by_id,
                        "--cpu", "3", "--rt-priority", "70"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    unit = r.stdout
    after = next(line for line in unit.splitlines() if line.startswith("After="))
    if shutil.which("systemd-escape"):
        expected = subprocess.run(["systemd-escape", "--path", "--suffix=device", by_id], capture_output=True,
                                  text=True, check=True).stdout.strip()
        assert expected in after.split(), after
    for line in ("User=pi", "SupplementaryGroups=dialout", "CPUSchedulingPriority=70", "LimitRTPRIO=70",
                 "CPUAffinity=3", f"--radio {by_id}", "KillSignal=SIGINT", "WantedBy=multi-user.target"):
        assert line in unit, line
    r = subprocess.run([sys.executable, "-m", "ground", "deploy", "--help"], cwd=ROOT, capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "usage: arcflight deploy" in r.stdout and "exit status" in r.stdout
