"""``python -m sitl`` as a process: its run folder, a run with a stand-in firmware, bad input, SIGTERM.

The fake firmware (tests/test_world.py) runs in a thread of the test and finds the
world through ``<run>/sitl-devices.json``, as the launcher's programs do.  The world's
bus listens on a free loopback port; every process started here is stopped.
"""
from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from tests.netutil import free_tcp_port, wait_until
from tests.test_world import FakeFirmware, port_is_free

ROOT = Path(__file__).resolve().parents[1]


class Sitl:
    """A running ``python -m sitl`` with its run folder; stopped (killed if need be) on close."""

    def __init__(self, run: Path, *args: str):
        self.run, self.bus_port = run, free_tcp_port()
        self._err = open(run.parent / f"{run.name}.stderr", "w+")
        self.proc = subprocess.Popen([sys.executable, "-m", "sitl", "--run", str(run),
                                      "--bus", f"tcp/127.0.0.1:{self.bus_port}", *args],
                                     cwd=ROOT, stdout=subprocess.DEVNULL, stderr=self._err)

    def devices(self, timeout_s: float = 20.0) -> dict:
        path = self.run / "sitl-devices.json"

        def written() -> bool:
            assert self.proc.poll() is None, f"sitl exited early: {self.stderr()}"
            return path.exists()
        wait_until(written, timeout_s, 0.05, "sitl-devices.json")
        return json.loads(path.read_text())

    def summary(self) -> dict:
        return json.loads((self.run / "sitl.json").read_text())

    def stderr(self) -> str:
        self._err.seek(0)
        return self._err.read()

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)
        self._err.close()


@pytest.fixture
def start(tmp_path):
    started: list[Sitl] = []

    def _start(*args: str) -> Sitl:
        s = Sitl(tmp_path / "run", *args)
        started.append(s)
        return s

    yield _start
    for s in started:
        s.close()


def connect_firmware(info: dict, vehicle) -> FakeFirmware:
    host, port = info["lockstep"]
    fw = FakeFirmware((host, port), info["devices"], vehicle)
    fw.start()
    return fw


def test_run_folder_devices_and_a_lockstep_run_to_the_end(start, vehicle):
    sitl = start("--scene", "open", "--duration", "1", "--wait", "firmware")
    info = sitl.devices()
    assert set(info["devices"]) == {"fc", "actuators", "radio-ground", "radio-firmware"}
    for name, path in info["devices"].items():
        assert stat.S_ISCHR(os.stat(path).st_mode), name                     # a tty, as on hardware
        assert os.path.realpath(sitl.run / "dev" / name) == path              # and its stable name
    host, port = info["lockstep"]
    assert host == "127.0.0.1" and port > 0
    assert info["bus"] == f"tcp/127.0.0.1:{sitl.bus_port}"

    fw = connect_firmware(info, vehicle)
    assert sitl.proc.wait(30) == 0, sitl.stderr()
    fw.join(5.0)
    assert fw.error is None and fw.ended == "run complete"
    s = sitl.summary()
    assert s["sim_s"] == 1.0 and s["ticks"] == {"firmware": 300} and s["exit"] == "run complete"
    assert len(fw.records) == 300 and all(r.leftover == 0 for r in fw.records)
    assert s["links"]["maestro_errors"] == 0
    assert s["links"]["actuators"]["bytes_in"] == 300 * len(fw.records[0].frame)
    assert s["real_time_factor"] > 0
    assert not any((sitl.run / "dev").iterdir())      # the pty symlinks went with the world
    assert port_is_free(port) and port_is_free(sitl.bus_port)


def bad_vehicle(tmp_path: Path) -> Path:
    text = (ROOT / "params" / "vehicles" / "hquad.yaml").read_text()
    bad = text.replace("mass: {value: 1.60, unit: kg", "mass: {value: -1.6, unit: kg", 1)
    assert bad != text
    path = tmp_path / "heavy.yaml"
    path.write_text(bad)
    return path


@pytest.mark.parametrize("case", ["scene", "vehicle", "start"])
def test_bad_input_exits_2_with_one_line(start, tmp_path, case):
    args, names = {
        "scene": (["--scene", "no-such-scene"], ["no-such-scene.yaml", "no such parameter file"]),
        "vehicle": (["--vehicle", str(bad_vehicle(tmp_path))], ["heavy.yaml", "mass", "-1.6"]),
        "start": (["--start", "1"], ["--start", "1"]),
    }[case]
    sitl = start(*args, "--duration", "1", "--wait", "firmware")
    assert sitl.proc.wait(30) == 2
    err = sitl.stderr().strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1 or case == "start", err        # argparse adds its usage line
    last = err.splitlines()[-1]
    for name in names:
        assert name in last, last
    assert not (sitl.run / "sitl-devices.json").exists()


@pytest.mark.parametrize("phase", ["waiting", "running"])
def test_sigterm_stops_it_and_frees_its_ports(start, vehicle, phase):
    sitl = start("--scene", "open", "--duration", "600", "--wait", "firmware")
    info = sitl.devices()
    port = info["lockstep"][1]
    fw = None
    if phase == "running":
        fw = connect_firmware(info, vehicle)
        wait_until(lambda: fw.ticks >= 100 or not fw.is_alive(), 20.0, what="100 firmware ticks")
        assert fw.is_alive(), fw.error
    sitl.proc.send_signal(signal.SIGTERM)
    assert sitl.proc.wait(10) == 130, sitl.stderr()
    assert "Traceback" not in sitl.stderr()
    s = sitl.summary()
    assert s["exit"] == "interrupted"
    if fw is not None:
        fw.join(5.0)
        assert not fw.is_alive(), "the participant still waits 5 s after the world's exit"
        assert fw.ended == "interrupted" and fw.error is None
        assert s["ticks"]["firmware"] >= 100 and s["sim_s"] > 0.3
    assert not any((sitl.run / "dev").iterdir())
    assert port_is_free(port) and port_is_free(sitl.bus_port)


def test_in_real_time_the_ground_reads_the_worlds_clock_off_its_own(start):
    """`--realtime 1`: the world's pacing anchor on sim/clock (ground/bus_clock.py) maps each sim/truth
    sample's time (published with no modelled latency) to within a few ms of the monotonic instant it
    arrives here; the ground's clock reads the world's sim time.  A ground on its own clock (as before)
    was off by the seconds between the two programs' starts."""
    import statistics
    import time

    from ground.bus_clock import BusClock
    from params import bus
    from sitl.sensors.truth import decode_truth

    sitl = start("--scene", "open", "--duration", "8", "--realtime", "1")
    sitl.devices()
    session = bus.open_session(connect=[f"tcp/127.0.0.1:{sitl.bus_port}"])
    arrivals: list[tuple[int, float]] = []
    sub = session.declare_subscriber(bus.key_expr("hquad", bus.SIM_TRUTH),
                                     lambda s: arrivals.append((time.monotonic_ns(), decode_truth(bytes(s.payload))[1].t)))
    clock = BusClock(session, "hquad")
    try:
        assert clock.start(2.0), "no sim/clock from the real-time world"
        time.sleep(2.0)
        now, (arrived_ns, newest) = clock.now(), arrivals[-1]
        since_newest = (time.monotonic_ns() - arrived_ns) * 1e-9
        lags_ms = [(mono * 1e-9 - clock.to_local(t)) * 1e3 for mono, t in list(arrivals)[-200:]]
    finally:
        clock.close()
        sub.undeclare()
        session.close()
    median = statistics.median(lags_ms)
    print(f"\nsim/truth arrival after its mapped instant: median {median:.2f} ms over {len(lags_ms)} samples; "
          f"ground clock {now:.3f} s, newest truth {newest:.3f} s")
    assert -1.0 < median < 10.0
    # not behind the world's newest sample; ahead of it by no more than the time since it came and
    # the world's lag behind the wall before it re-anchors (0.1 s)
    assert newest - 0.01 <= now <= newest + since_newest + 0.25
