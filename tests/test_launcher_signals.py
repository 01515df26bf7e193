"""`arcflight sitl` as systemd, CI and a person stop it (issue 9): SIGTERM ends every program of the run,
as Ctrl-C does; a second world on the same GCS ports is refused (exit 2) instead of a second vehicle of
system id 1 talking to the same GCS; a reused --out folder is cleared first.

On main the launcher died of the SIGTERM and left the world, firmware, ground and logger running, the
second instance started silently, and the stale sitl.json in the folder ended the new run at once.
"""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as M

from tests.netutil import free_udp_port, stop_group, wait_until

pytestmark = pytest.mark.timeout(240)
ROOT = Path(__file__).resolve().parents[1]


def children_of(pid: int) -> set[int]:
    kids = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.add(int(entry.name))
    return kids


def alive(pid: int) -> bool:
    try:
        state = (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def stop_as_a_user(proc: subprocess.Popen, how: str, kids: set[int], timeout: float) -> None:
    """SIGTERM to the launcher only (systemd's stop) or SIGINT to its whole group (a terminal's Ctrl-C);
    it exits 130 within ``timeout`` and every one of ``kids`` has ended 15 s later."""
    if how == "sigterm":
        os.kill(proc.pid, signal.SIGTERM)
    else:
        os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout) == 130
    wait_until(lambda: not any(alive(k) for k in kids), 15.0, 0.1, "every program of the run stopped")


def clean_up(proc: subprocess.Popen, kids: set[int]) -> None:
    """What a failed test leaves: the launcher's group stopped, any program still alive killed."""
    if proc.poll() is None:
        stop_group(proc)
    for k in kids:
        if alive(k):
            os.kill(k, signal.SIGKILL)


def idle(out: Path, gcs: int, api: int, duration: float = 150.0) -> list[str]:
    return [sys.executable, "-m", "ground", "sitl", "--scenario", "idle", "--realtime", "1",
            "--duration", str(duration), "--out", str(out), "--gcs-ports", f"{gcs},{api}"]


def test_sigterm_stops_every_program_a_second_world_is_refused_a_reused_folder_works(tmp_path):
    out = tmp_path / "idle"
    out.mkdir()
    (out / "sitl-devices.json").write_text(json.dumps({"devices": {"fc": "/dev/nonexistent", "actuators": "/x",
                                                                   "radio-ground": "/x", "radio-firmware": "/x"},
                                                       "lockstep": [], "bus": "tcp/127.0.0.1:1"}))
    (out / "sitl.json").write_text("{}")                  # a finished earlier run
    gcs, api = free_udp_port(), free_udp_port()
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", gcs))
    listener.settimeout(0.5)
    proc = subprocess.Popen(idle(out, gcs, api), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    kids: set[int] = set()
    mav = M.MAVLink(None)
    mav.robust_parsing = True

    def heartbeat() -> bool:
        try:
            data, _ = listener.recvfrom(65535)
        except socket.timeout:
            assert proc.poll() is None, f"the launcher exited: {proc.stdout.read()}"
            return False
        return any(m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1 for m in mav.parse_buffer(data) or ())
    try:
        wait_until(heartbeat, 90.0, 0.0, "the vehicle's heartbeat on the GCS port")
        kids = children_of(proc.pid)
        assert len(kids) == 4, kids                       # world, logger, firmware, ground
        second = subprocess.run(idle(tmp_path / "other", gcs, free_udp_port(), 20.0), cwd=ROOT,
                                capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stdout + second.stderr
        assert f"already sends MAVLink to udp 127.0.0.1:{gcs}" in second.stderr and "Traceback" not in second.stderr
        assert not (tmp_path / "other").exists()           # refused before anything started
        os.kill(proc.pid, signal.SIGTERM)                  # the launcher only, as systemd's stop
        assert proc.wait(30) == 130
        wait_until(lambda: not any(alive(k) for k in kids), 15.0, 0.1, "every program of the run stopped")
        assert not any((out / "dev").iterdir())            # the world closed its devices
        assert json.loads((out / "sitl.json").read_text())["exit"] == "interrupted"
    finally:
        listener.close()
        if proc.poll() is None:
            stop_group(proc)
        for k in kids:
            if alive(k):
                os.kill(k, signal.SIGKILL)
