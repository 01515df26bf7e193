"""python -m firmware as a real process over real ptys, in real time, with a real pymavlink client.

The test is the hardware around the program: it streams the Pixhawk's AHRS bytes into the fc pty at
300 Hz, decodes the Maestro frames the program writes to the actuator pty with SITL's ActuatorBoard,
and relays the radio pty to a second pty on which a pymavlink client (the arcflight dialect) is the
ground.  The bad-argument cases check the one-line errors and exit code 2.
"""
from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
import tty

import pytest
from pymavlink import mavutil

import params
from params.mavlink_dialect import dialect
from sitl.devices.actuator_board import ActuatorBoard
from tests.fakes.devices import AhrsStream

from .conftest import ROOT
from tests.netutil import receive, texts, wait_until  # noqa: E402

d = dialect()
G = params.GRAVITY
ARM = d.MAV_CMD_COMPONENT_ARM_DISARM


class Pty:
    """A raw pty: the program (or client) opens ``path``; the test holds the master end."""

    def __init__(self):
        self.master, self.slave = os.openpty()
        tty.setraw(self.master)
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)

    def close(self):
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass


class Hardware(threading.Thread):
    """The devices around the program: AHRS at 300 Hz into fc, actuator frames decoded, radio relayed."""

    def __init__(self, vehicle, fc: Pty, act: Pty, radio_fw: Pty, radio_gcs: Pty, maestro=None):
        super().__init__(daemon=True)
        self.fc, self.act, self.a, self.b = fc, act, radio_fw, radio_gcs
        self.board = ActuatorBoard(vehicle, maestro)       # maestro: the controller's settings (serial timeout)
        self.frames: list[tuple[float, list[float]]] = []   # (arrival time, thrusts) per decoded update
        self.stop = threading.Event()
        self.error: BaseException | None = None
        self.longest_ahrs_gap_s = 0.0
        self._pending = {radio_fw.master: bytearray(), radio_gcs.master: bytearray()}

    def run(self):
        try:
            self._run()
        except BaseException as exc:          # surfaced by the test
            self.error = exc

    def _write(self, fd: int, data: bytes) -> None:
        try:
            os.write(fd, data)
        except (BlockingIOError, OSError):    # the program is not reading yet: the UART drops it
            pass

    def _run(self):
        ahrs = AhrsStream()
        t0 = time.monotonic()
        k = 0
        last_sample = None
        while not self.stop.is_set():
            t = time.monotonic() - t0
            if t >= k / 300.0:
                data = ahrs.attitude_eta(t, (0.0, 0.0, 0.3))
                if k % 10 == 0:
                    data += ahrs.climb(0.0)
                if k % 300 == 0:
                    data += ahrs.heartbeat()
                self._write(self.fc.master, data)
                if last_sample is not None:      # past ARM_AHRS_TO (0.1 s) the firmware idles the motors
                    self.longest_ahrs_gap_s = max(self.longest_ahrs_gap_s, t - last_sample)
                last_sample = t
                k = max(k + 1, int(t * 300.0))
            wait = max(0.0, (k / 300.0) - (time.monotonic() - t0))
            fds = [self.act.master, self.a.master, self.b.master]
            ready, _, _ = select.select(fds, [], [], min(wait, 0.002))
            for fd in ready:
                try:
                    data = os.read(fd, 65536)
                except (BlockingIOError, OSError):
                    continue
                if fd == self.act.master:
                    arrived = time.monotonic()     # one instant: the board's timeout counts from the frame's time
                    if self.board.feed(data, arrived):
                        self.frames.append((arrived, list(self.board.thrusts)))
                else:                          # the radio: each side's bytes to the other
                    other = self.b.master if fd == self.a.master else self.a.master
                    self._pending[other] += data
            now = time.monotonic()
            if now >= self.board.timeout_at and self.board.expire(now):     # the Maestro's serial timeout
                self.frames.append((now, list(self.board.thrusts)))
            for fd, buf in self._pending.items():
                if buf:
                    try:
                        del buf[:os.write(fd, buf)]
                    except BlockingIOError:
                        pass

    def thrusts_since(self, t: float) -> list[list[float]]:
        return [f for tf, f in list(self.frames) if tf >= t]

    def thrust_story(self, t0: float) -> str:
        """The frames' thrust sums since ``t0``, runs of equal sums as (from ms, frames, sum): what a failed
        hover check saw (0: the Maestro's serial timeout after a stall; a slow fall: the uplink failsafe)."""
        runs: list[list] = []
        for t, f in list(self.frames):
            if t >= t0:
                x = round(sum(f), 3)
                if runs and runs[-1][2] == x:
                    runs[-1][1] += 1
                else:
                    runs.append([round((t - t0) * 1e3, 1), 1, x])
        return f"{len(runs)} runs since t0: {runs[:40]}{' ...' if len(runs) > 40 else ''}"

    def more_than(self, n: int, t: float) -> list[list[float]] | None:
        """The thrusts decoded since ``t`` once there are more than ``n`` of them (else None)."""
        frames = self.thrusts_since(t)
        return frames if len(frames) > n else None


def command(conn, lock, cmd, *p):
    p = list(p) + [0.0] * (7 - len(p))
    with lock:
        conn.mav.command_long_send(1, 1, cmd, 0, *p)

    def done(got):                  # the ACK, and for a refusal the STATUSTEXT that follows it
        acks = [i for i, m in enumerate(got) if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        return bool(acks) and (got[acks[0]].result == d.MAV_RESULT_ACCEPTED
                               or any(m.get_type() == "STATUSTEXT" for m in got[acks[0]:]))
    got = receive(conn, ["COMMAND_ACK", "STATUSTEXT"], done)
    ack = [m for m in got if m.get_type() == "COMMAND_ACK" and m.command == cmd][0]
    return ack, texts(got), time.monotonic()


class Setpoints(threading.Thread):
    """The ground's 120 Hz ARCFLIGHT_TILT_SETPOINT while ``on`` (hover: F_pz = m g, level)."""

    def __init__(self, conn, lock, mass):
        super().__init__(daemon=True)
        self.conn, self.lock, self.f_pz = conn, lock, round(mass * G / 0.01)
        self.on, self.stop = threading.Event(), threading.Event()
        self.sent = 0
        self.longest_gap_s = 0.0     # between two setpoints: past FS_UPLINK_TO the firmware's failsafe descends

    def run(self):
        last = None
        while not self.stop.wait(1 / 120):
            if self.on.is_set():
                with self.lock:
                    self.conn.mav.arcflight_tilt_setpoint_send(0, 0, self.f_pz, [0, 0, 3000], [0, 0, 0],
                                                               [0, 0, 0], 0, 0, self.sent % 256)
                now = time.monotonic()
                if last is not None:
                    self.longest_gap_s = max(self.longest_gap_s, now - last)
                last = now
                self.sent += 1


def start(args, **kw):
    return subprocess.Popen([sys.executable, "-m", "firmware", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


class Program:
    """``python -m firmware`` on four ptys with the :class:`Hardware` around it (``maestro``: the Maestro's
    settings); :meth:`close` stops it (Ctrl-C, SIGKILL if it hangs), keeping ``returncode`` and ``stderr``, and
    with it the test's ground: ``conn`` (a pymavlink connection) and ``setpoints`` (a :class:`Setpoints`)."""

    def __init__(self, vehicle, params_file, maestro=None):
        self.ptys = [Pty() for _ in range(4)]
        fc, act, radio_fw, self.radio_gcs = self.ptys
        self.hw = Hardware(vehicle, fc, act, radio_fw, self.radio_gcs, maestro)
        self.hw.start()
        # unsigned: the test's ground talks pymavlink on the radio's path without a key (signed: test_radio_program)
        self.proc = start(["--vehicle", "hquad", "--fc", fc.path, "--radio", radio_fw.path, "--actuators", act.path,
                           "--params-file", str(params_file), "--unsigned"])
        self.returncode: int | None = None
        self.stderr = ""
        self.conn = self.setpoints = None

    def close(self) -> None:
        if self.setpoints is not None:
            self.setpoints.stop.set()
            self.setpoints.join(2)
        if self.conn is not None:
            self.conn.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            self.returncode = self.proc.wait(10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.returncode = self.proc.wait(5)
        self.stderr = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()
        self.hw.stop.set()
        self.hw.join(2)
        for p in self.ptys:
            p.close()


@pytest.mark.timeout(60)
def test_program_over_ptys_with_a_pymavlink_ground(tmp_path, monkeypatch):
    vehicle = params.load_vehicle("hquad")
    params_file = tmp_path / "params.json"
    program = Program(vehicle, params_file)
    proc, hw, radio_gcs = program.proc, program.hw, program.radio_gcs
    try:
        # the operator's CLI on the radio's serial path (hardware: the ground radio's USB port)
        cli = [sys.executable, "-m", "ground"]
        r = subprocess.run([*cli, "param", "get", "FS_UPLINK_TO", "--url", radio_gcs.path, "--json"],
                           capture_output=True, text=True, timeout=40, cwd=ROOT)
        assert r.returncode == 0 and json.loads(r.stdout) == {"FS_UPLINK_TO": pytest.approx(0.5)}, r.stderr
        r = subprocess.run([*cli, "status", "--once", "--json", "--url", radio_gcs.path],
                           capture_output=True, text=True, timeout=40, cwd=ROOT)
        state = json.loads(r.stdout.strip().splitlines()[-1])
        assert r.returncode == 0 and state["armed"] is False and "attitude_deg" in state, r.stderr
        r = subprocess.run([*cli, "arm", "--url", radio_gcs.path], capture_output=True, text=True,
                           timeout=40, cwd=ROOT)
        assert r.returncode == 1 and "no setpoint from the ground" in r.stdout, r.stdout + r.stderr
        monkeypatch.setenv("MAVLINK20", "1")
        saved = mavutil.mavlink, mavutil.current_dialect
        mavutil.mavlink = d                             # the client speaks the arcflight dialect
        try:
            conn = program.conn = mavutil.mavlink_connection(radio_gcs.path, baud=115200, source_system=255,
                                                             source_component=190)
        finally:
            mavutil.mavlink, mavutil.current_dialect = saved    # the connection keeps its own module
        lock = threading.Lock()
        hb = conn.wait_heartbeat(timeout=20)
        assert hb is not None, f"no HEARTBEAT from the program: {proc.poll()} {hw.error}"
        assert (hb.type, hb.autopilot) == (d.MAV_TYPE_QUADROTOR, d.MAV_AUTOPILOT_GENERIC)
        assert not hb.base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED

        # parameters: list, set (persisted), set out of bounds (refused with a reason)
        with lock:
            conn.mav.param_request_list_send(1, 1)
        got = receive(conn, ["PARAM_VALUE"], lambda g: len({m.param_index for m in g}) == g[0].param_count)
        values = {m.param_id: m.param_value for m in got}
        assert len(values) == got[0].param_count == 20
        assert values["FS_UPLINK_TO"] == pytest.approx(0.5) and values["ATT_KETA1_R"] == pytest.approx(10.0)
        with lock:
            conn.mav.param_set_send(1, 1, b"FS_UPLINK_TO", 0.8, d.MAV_PARAM_TYPE_REAL32)
        m = receive(conn, ["PARAM_VALUE"], lambda g: g[-1].param_id == "FS_UPLINK_TO")[-1]
        assert m.param_value == pytest.approx(0.8)
        wait_until(params_file.exists, 5.0, what="the parameter file (saved off the cycle)")
        assert json.loads(params_file.read_text())["values"] == {"FS_UPLINK_TO": pytest.approx(0.8)}
        with lock:
            conn.mav.param_set_send(1, 1, b"FS_DESC_RATE", 7.0, d.MAV_PARAM_TYPE_REAL32)    # max 3 m/s
        got = receive(conn, ["PARAM_VALUE", "STATUSTEXT"], lambda g: any(
            x.get_type() == "PARAM_VALUE" and x.param_id == "FS_DESC_RATE" for x in g))
        assert any("FS_DESC_RATE" in x.text and "maximum" in x.text for x in got if x.get_type() == "STATUSTEXT")
        assert [x.param_value for x in got if x.get_type() == "PARAM_VALUE"][-1] == pytest.approx(0.5)
        assert "FS_DESC_RATE" not in json.loads(params_file.read_text())["values"]

        # arming: refused without a setpoint, accepted with the ground's setpoints flowing
        ack, said, _ = command(conn, lock, ARM, 1.0)
        assert ack.result == d.MAV_RESULT_DENIED
        assert "arm refused: no setpoint from the ground" in said, said
        assert all(max(f) == 0.0 for f in hw.thrusts_since(0.0))        # disarmed: motors off throughout
        setpoints = program.setpoints = Setpoints(conn, lock, vehicle.mass)
        setpoints.start()
        setpoints.on.set()
        wait_until(lambda: setpoints.sent >= 3, 5.0, what="the setpoint stream")
        attempts = []                  # until the first setpoint has crossed the ptys: refused, with the reason

        def armed() -> bool:
            attempts.append(command(conn, lock, ARM, 1.0))
            return attempts[-1][0].result == d.MAV_RESULT_ACCEPTED
        wait_until(armed, 5.0, 0.05, "arming with setpoints flowing")
        assert all("no setpoint from the ground" in said for _, said, _ in attempts[:-1]), attempts
        t_arm = attempts[-1][2]
        hb = receive(conn, ["HEARTBEAT"], lambda g: bool(g[-1].base_mode & d.MAV_MODE_FLAG_SAFETY_ARMED))[-1]
        assert hb.system_status == d.MAV_STATE_ACTIVE
        spinning = wait_until(lambda: hw.more_than(30, t_arm + 0.1), 5.0, what="30 actuator frames after arming")
        sums = [round(sum(f), 3) for f in spinning[-30:]]
        assert all(x == pytest.approx(vehicle.mass * G, rel=0.05) for x in sums), (    # hover thrust
            f"{hw.thrust_story(t_arm)}; longest gaps: setpoints {setpoints.longest_gap_s * 1e3:.0f} ms, "
            f"AHRS samples {hw.longest_ahrs_gap_s * 1e3:.0f} ms")

        # kill: motors off in the frames that follow the ACK
        ack, _, t_kill = command(conn, lock, d.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
        assert ack.result == d.MAV_RESULT_ACCEPTED
        after = wait_until(lambda: hw.more_than(50, t_kill + 0.02), 5.0, what="50 actuator frames after the kill")
        assert all(f == [0.0] * 4 for f in after)
        hb = receive(conn, ["HEARTBEAT"], lambda g: g[-1].system_status == d.MAV_STATE_FLIGHT_TERMINATION)[-1]
        assert hw.error is None and proc.poll() is None
    finally:
        program.close()
    assert program.returncode == 130, program.stderr    # Ctrl-C: a clean exit, no traceback
    assert "Traceback" not in program.stderr


def _one_line_error(args) -> str:
    proc = start(args)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 2, (proc.returncode, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_missing_device_path_is_a_one_line_error(tmp_path):
    missing = str(tmp_path / "no-such-tty")
    line = _one_line_error(["--fc", missing, "--radio", missing, "--actuators", missing])
    assert line.startswith("firmware: error:") and missing in line and "cannot open serial port" in line


def test_malformed_vehicle_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("schema: arcflight.vehicle/1\nname: broken\nmass: [1.6,\n")
    line = _one_line_error(["--vehicle", str(bad), "--fc", "/dev/null", "--radio", "/dev/null",
                            "--actuators", "/dev/null"])
    assert line.startswith("firmware: error:") and str(bad) in line and "malformed YAML" in line


@pytest.mark.parametrize("program", ["firmware", "ground.flight"])
def test_gains_of_another_vehicle_are_a_one_line_error(tmp_path, program):
    """Both programs refuse the default gains (named after the vehicle they are for) for a vehicle file
    of another name, before opening any device."""
    from .conftest import VEHICLE_FILE
    other = tmp_path / "other.yaml"
    other.write_text(VEHICLE_FILE.read_text().replace("name: hquad", "name: hquad_b", 1))
    devices = (["--fc", "/dev/null", "--radio", "/dev/null", "--actuators", "/dev/null"] if program == "firmware"
               else ["--radio", "/dev/null"])
    proc = subprocess.run([sys.executable, "-m", program, "--vehicle", str(other), "--gains", "hquad", *devices],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "these gains are for vehicle 'hquad', not for 'hquad_b'" in lines[0]
    assert lines[0].startswith("firmware: error:" if program == "firmware" else "ground: error:")
