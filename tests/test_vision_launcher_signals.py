"""`arcflight sitl --scenario drill-vision` stopped as systemd and a person stop it: the launcher's
SIGTERM, or Ctrl-C to its process group, ends every program of the run -- the ground vision process
with the world, firmware, ground and logger -- and the vision process writes its record on the way."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.netutil import wait_until
from tests.test_launcher_signals import children_of, clean_up, stop_as_a_user

pytestmark = pytest.mark.timeout(240)
ROOT = Path(__file__).resolve().parents[1]


def _cmdline(pid: int) -> str:
    try:
        return (Path("/proc") / str(pid) / "cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return ""


@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_stopping_the_launcher_stops_the_vision_process_too(tmp_path, how):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ground", "sitl", "--scenario", "drill-vision", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    kids: set[int] = set()
    try:
        def five_programs():
            assert proc.poll() is None, f"the launcher exited: {proc.stdout.read()}"
            found = children_of(proc.pid)
            return found if len(found) == 5 and (out / "sitl-devices.json").exists() else None
        kids = wait_until(five_programs, 90.0, 0.2, "world, logger, firmware, vision, ground")
        assert any("ground.vision" in _cmdline(k) for k in kids), [_cmdline(k) for k in kids]
        wait_until(lambda: (out / "vision.log").exists() and "listening" in (out / "vision.log").read_text(),
                   60.0, 0.2, "the vision process listening")
        stop_as_a_user(proc, how, kids, 60)
        record = json.loads((out / "vision.json").read_text())
        assert record["frames"] >= 0 and "latency_ms_median" in record
    finally:
        clean_up(proc, kids)
