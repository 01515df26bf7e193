"""`make sitl SCENARIO=rig-*` stopped by SIGTERM (systemd, CI, kill) and by Ctrl-C (SIGINT to the whole
process group, as a terminal sends it) alike: every program of the run -- the rig world, the logger, the
firmware, the ground and the rig program -- ends, the launcher exits 130 and the world says it was
interrupted."""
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
PROGRAMS = 5      # world, logger, firmware, ground, rig
FLYING_LOG_BYTES = 50_000


@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_a_rig_run_stops_every_program(tmp_path, how):
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "ground", "sitl", "--scenario", "rig-hover", "--duration", "120",
                             "--out", str(out)], cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, start_new_session=True)
    kids: set[int] = set()
    try:
        wait_until(lambda: len(children_of(proc.pid)) == PROGRAMS or proc.poll() is not None, 90.0, 0.1,
                   "the run's five programs")
        assert proc.poll() is None, proc.stdout.read()
        kids = children_of(proc.pid)
        # flying: the logger has recorded a second or so of the bus (a world still starting up is no run to stop)
        wait_until(lambda: (out / "log.ulg").exists() and (out / "log.ulg").stat().st_size > FLYING_LOG_BYTES,
                   120.0, 0.1, "the run flying")
        stop_as_a_user(proc, how, kids, 30)
        assert json.loads((out / "sitl.json").read_text())["exit"] == "interrupted"
        assert "Traceback" not in (out / "rig.log").read_text()          # the second signal met a program stopping
    finally:
        clean_up(proc, kids)
