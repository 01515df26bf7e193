"""`make hil` for a few seconds, in its bench variant: the firmware runs in real time against SITL, as a
companion computer would, on the far ends of three null-modem "cables", and the tap on its servo line
sees its 300 Hz loop (the 60 s figures are in `make bench`, tools/bench_hil.py; the direct variant,
SITL's own ptys, is tests/experiments/hil_direct.py in `make experiments`)."""
from __future__ import annotations

import json
import os
import select
import subprocess
import sys
import threading
import tty

import pytest

from tests.conftest import ROOT
from tests.netutil import stop_group

pytestmark = pytest.mark.timeout(180)
DURATION = 5.0


def _hil(tmp_path, *extra):
    r = subprocess.run([sys.executable, "-m", "tools.hil", "--duration", str(DURATION), "--out", str(tmp_path / "hil"),
                        *extra], cwd=ROOT, capture_output=True, text=True, timeout=150)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    return json.loads((tmp_path / "hil" / "hil.json").read_text())


def _check(figures):
    # one Maestro frame a cycle reached SITL through the tap, never more than the loop's 300 Hz, and
    # continuously; how close to 300 Hz the loop keeps is a performance figure, measured by the 60 s
    # bench on an idle machine (make bench): the shared test machine may starve a normal-priority loop
    assert 100.0 < figures["hil_cycle_hz"] <= 300.0 * 1.01, figures
    assert figures["hil_frames"] > 100.0 * (DURATION - 3.0)
    for key in ("hil_jitter_us_p50", "hil_jitter_us_p99", "hil_late_cycles", "hil_firmware_cycle_us_p99",
                "hil_firmware_overruns", "hil_fc_bytes", "hil_position_rms_m"):
        assert figures[key] is not None, key
    assert figures["hil_fc_bytes"] > 0.5 * 12_000 * DURATION      # the AHRS stream at 300 Hz x 40 B


class NullModem:
    """Two ttys wired back to back (what two USB serial adapters and three wires are): pty masters joined."""

    def __init__(self):
        self.ends = [os.openpty() for _ in range(2)]
        for _, slave in self.ends:
            tty.setraw(slave)
        self.paths = [os.ttyname(s) for _, s in self.ends]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self):
        a, b = self.ends[0][0], self.ends[1][0]
        while not self._stop.is_set():
            for fd in select.select([a, b], [], [], 0.1)[0]:
                try:
                    os.write(b if fd == a else a, os.read(fd, 4096))
                except OSError:
                    pass

    def close(self):
        self._stop.set()
        self._thread.join(2)
        for m, s in self.ends:
            os.close(m)
            os.close(s)


def test_hil_bench_mode_joins_sitl_to_serial_adapters_of_a_companion(tmp_path):
    from params.signing_key import create_key
    key = tmp_path / "signing.key"              # the radio's key, as make deploy installs it on the companion
    create_key(key)
    cables = {name: NullModem() for name in ("fc", "radio", "actuators")}
    companion = subprocess.Popen([sys.executable, "-m", "firmware", "--fc", cables["fc"].paths[1],
                                  "--radio", cables["radio"].paths[1], "--actuators", cables["actuators"].paths[1],
                                  "--signing-key", str(key)],
                                 cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        bench = ",".join(f"{name}={c.paths[0]}" for name, c in cables.items())
        _check(_hil(tmp_path, "--bench", bench, "--signing-key", str(key)))
        assert companion.poll() is None, companion.stderr.read().decode()
    finally:
        stop_group(companion)
        for c in cables.values():
            c.close()
