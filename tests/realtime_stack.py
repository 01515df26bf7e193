"""The SITL stack's programs started one by one in real time, so that a test can kill one of them, and
the world's truth watched on the bus: what tests/experiments/firmware_kill9_realtime.py and tests/test_vt_failsafe_stack.py share.

:class:`Stack` starts the programs of an idle run as `arcflight sitl --scenario idle --realtime 1` does
(world, logger, firmware, the vehicle family's ground program with its PX4-persona endpoint), each its
own process group; :class:`Watch` keeps sim/truth and ground/events with the wall clock they arrived at;
:func:`px4_command` sends one COMMAND_LONG to the persona and waits for its ACK.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

from ground.launcher import radio_signing_args
from ground.scenarios import ground_program
from params import bus
from sitl.sensors.truth import decode_truth
from tests.netutil import free_tcp_port, free_udp_port, stop_group, wait_until

from .conftest import ROOT


class Stack:
    """The four programs of an idle SITL run of ``vehicle`` in real time, each its own process group."""

    def __init__(self, out, vehicle: str = "hquad"):
        self.out, self.vehicle, self.bus = out, vehicle, f"tcp/127.0.0.1:{free_tcp_port()}"
        self.gcs, self.api = free_udp_port(), free_udp_port()
        self.procs: dict[str, subprocess.Popen] = {}
        car = ("--vehicle", vehicle)
        self._start("sitl", "sitl", *car, "--scene", "open", "--run", str(out), "--duration", "120",
                    "--bus", self.bus, "--realtime", "1", "--wait")
        info = out / "sitl-devices.json"
        wait_until(lambda: info.exists() or self.procs["sitl"].poll() is not None, 60.0, 0.05, "the world")
        assert self.procs["sitl"].poll() is None, (out / "sitl.log").read_text()
        self.devices = json.loads(info.read_text())["devices"]
        self.fw_signing, self.ground_signing = radio_signing_args(out, None)   # the run's own key, as the launcher's
        self._start("logger", "ground.logger", *car, "--bus", self.bus, "--out", str(out / "log.ulg"),
                    "--scenario", "idle")
        dev = self.devices
        self._start("firmware", "firmware", *car, "--fc", dev["fc"], "--radio", dev["radio-firmware"],
                    "--actuators", dev["actuators"], "--params-file", str(out / "firmware-params.json"),
                    *self.fw_signing)
        self.start_ground()

    def start_ground(self, name: str = "ground") -> None:
        """The ground program (again, after a kill: ``name`` a new log's)."""
        self._start(name, ground_program(self.vehicle), "--vehicle", self.vehicle, "--scenario", "idle",
                    "--radio", self.devices["radio-ground"], "--bus", self.bus, "--duration", "120",
                    "--gcs-ports", f"{self.gcs},{self.api}", *self.ground_signing)

    def _start(self, name: str, module: str, *args: str) -> None:
        log = open(self.out / f"{name}.log", "w")
        self.procs[name] = subprocess.Popen([sys.executable, "-m", module, *args], cwd=ROOT, stdout=log,
                                            stderr=subprocess.STDOUT, start_new_session=True,
                                            env=dict(os.environ, PYTHONUNBUFFERED="1"))

    def stop(self) -> None:
        names = [n for n in self.procs if n not in ("firmware", "logger", "sitl")]
        for name in (*names, "firmware", "logger", "sitl"):       # the world last: it owns the ptys
            p = self.procs.get(name)
            if p is not None and p.poll() is None:
                stop_group(p)


class Watch:
    """sim/truth and ground/events of ``vehicle`` from the bus, stamped with the wall clock they arrived at."""

    def __init__(self, endpoint: str, vehicle: str = "hquad"):
        self.truth: list[tuple[float, object]] = []
        self.events: list[tuple[float, str]] = []
        self.lock = threading.Lock()
        self.session = bus.open_session(connect=[endpoint])
        self._subs = [
            self.session.declare_subscriber(bus.key_expr(vehicle, bus.SIM_TRUTH), self._on_truth),
            self.session.declare_subscriber(bus.key_expr(vehicle, "ground/events"), self._on_event)]

    def _on_truth(self, sample) -> None:
        _, state = decode_truth(bytes(sample.payload))
        with self.lock:
            self.truth.append((time.monotonic(), state))

    def _on_event(self, sample) -> None:
        with self.lock:
            self.events.append((time.monotonic(), bytes(sample.payload).decode(errors="replace")))

    def latest(self):
        with self.lock:
            return self.truth[-1] if self.truth else (None, None)

    def since(self, t_sim: float) -> list:
        """The truth states from sim time ``t_sim`` on."""
        with self.lock:
            return [s for _, s in self.truth if s.t >= t_sim]

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()
        self.session.close()


def px4_command(conn, cmd: int, *p: float, timeout: float = 5.0) -> tuple[int, list[str]]:
    """(the ACK's result, the STATUSTEXTs meanwhile) of one COMMAND_LONG to the PX4 persona."""
    p = list(p) + [0.0] * (7 - len(p))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    deadline, said = time.monotonic() + timeout, []
    while time.monotonic() < deadline:
        m = conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.2)
        if m is not None and m.get_type() == "STATUSTEXT":
            said.append(m.text)
        elif m is not None and m.command == cmd:
            return m.result, said
    raise AssertionError(f"no COMMAND_ACK for {cmd}")
