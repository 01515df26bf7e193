"""The fault options (params/faults.py) and the radio's loss model they drive (sitl/link_models.py).

A bad --fault or --radio-loss is refused before anything starts, with one line saying why; the radio
loses packets at the asked rate (binomial tolerance), seeded (the same seed, the same bytes), and its
channel can be blacked out and restored in a run (the world's radio faults).
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

import params
from params.faults import FAULTS, FaultError, check_faults, check_radio_loss, parse_fault, write_radio_loss_links
from sitl.fault_injection import FaultInjector
from sitl.link_models import XBeeRadio
from sitl.sensors.timing import NEVER

from tests.netutil import free_tcp_port

from .conftest import ROOT


# ----------------------------------------------------------------------------- parsing and validation
def test_a_fault_parses_with_its_defaults_and_prints_back():
    f = parse_fault("rotor-loss@6.5,rotor=2", duration=13.3)
    assert (f.name, f.t, f.get("rotor"), f.get("fraction"), f.end) == ("rotor-loss", 6.5, 2, 0.0, math.inf)
    assert parse_fault(f.text()) == f
    b = parse_fault("radio-blackout@6,for=2")
    assert b.end == 8.0 and b.kind.process is None
    assert parse_fault("firmware-hang@0").kind.signal == "SIGSTOP"
    assert set(FAULTS) >= {"firmware-kill", "firmware-hang", "ground-kill", "radio-blackout", "radio-corrupt",
                           "mocap-dropout", "mocap-freeze", "ahrs-dropout", "ahrs-nan", "rotor-loss", "servo-stuck",
                           "thrust-sag"}


@pytest.mark.parametrize("text, says", [
    ("rotor-los@6", "unknown fault 'rotor-los'"),
    ("rotor-loss", "no time"),
    ("rotor-loss@", "T: '' is not a number"),
    ("rotor-loss@soon", "T: 'soon' is not a number"),
    ("rotor-loss@nan", "not a finite number"),
    ("rotor-loss@inf", "not a finite number"),
    ("rotor-loss@-1", "T = -1 s must be >= 0 and before the run's end (13.3 s)"),
    ("rotor-loss@13.3", "before the run's end"),
    ("rotor-loss@6,rotor=0", "rotor = 0 must be an integer in [1, 64]"),
    ("rotor-loss@6,rotor=1.5", "must be an integer"),
    ("rotor-loss@6,fraction=1.5", "fraction = 1.5 must be a number in [0, 1]"),
    ("rotor-loss@6,fraction=nan", "not a finite number"),
    ("rotor-loss@6,speed=1", "rotor-loss takes no option 'speed=1' (its options: rotor=, fraction=, for=)"),
    ("firmware-kill@6,for=1", "firmware-kill takes no option 'for=1' (its options: none)"),
    ("radio-blackout@6,for", "takes no option 'for'"),
])
def test_a_bad_fault_is_refused_saying_why(text, says):
    with pytest.raises(FaultError, match=None) as exc:
        parse_fault(text, duration=13.3)
    assert says in str(exc.value) and text in str(exc.value)


def test_faults_the_vehicle_or_the_world_cannot_take_are_refused():
    assert len(check_faults(["rotor-loss@1,rotor=4", "servo-stuck@2,servo=2"], 10, rotors=4, servos=2)) == 2
    with pytest.raises(FaultError, match="the vehicle has 4 rotors"):
        check_faults(["rotor-loss@1,rotor=5"], 10, rotors=4)
    with pytest.raises(FaultError, match="at most one fault that stops a program"):
        check_faults(["firmware-kill@1", "ground-kill@2"], 10)   # the world keeps time with one left


@pytest.mark.parametrize("p, ok", [(0.0, True), (0.3, True), (1.0, True), (-0.1, False), (1.5, False),
                                   (math.nan, False), ("lots", False)])
def test_the_radio_loss_is_a_probability(p, ok):
    if ok:
        assert check_radio_loss(p) == p
    else:
        with pytest.raises(FaultError, match="--radio-loss"):
            check_radio_loss(p)


def test_the_radio_loss_links_file_is_the_base_with_that_loss(tmp_path):
    path = write_radio_loss_links("default", 0.3, tmp_path / "links.yaml")
    base, lossy = params.load_links("default"), params.load_links(path)
    assert lossy.radio.p_loss == 0.3 and base.radio.p_loss != 0.3
    assert lossy.radio.ber == base.radio.ber and lossy.radio.air_rate == base.radio.air_rate
    assert XBeeRadio.from_params(lossy.radio, np.random.default_rng(0)).channel[:2] == (0.3, base.radio.ber)


@pytest.mark.parametrize("argv, says", [
    (["--fault", "warp-drive@3"], "unknown fault 'warp-drive'"),
    (["--fault", "firmware-kill@99"], "before the run's end"),
    (["--radio-loss", "2"], "the packet loss must be in [0, 1]"),
])
def test_arcflight_sitl_refuses_a_bad_fault_before_anything_starts(tmp_path, argv, says):
    out = tmp_path / "run"
    r = subprocess.run([sys.executable, "-m", "ground", "sitl", "--scenario", "hover", "--out", str(out), *argv],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, r.stderr
    assert says in r.stderr and "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()                      # nothing started, nothing written


# ----------------------------------------------------------------------------- the radio's loss model
def _stream(radio: XBeeRadio, seconds: float, rate_hz: float = 120.0, size: int = 40) -> bytes:
    """A setpoint-like stream: ``size`` bytes at ``rate_hz`` (one packet each, the UART idle between)."""
    out = bytearray()
    step = round(1e9 / rate_hz)
    for k in range(round(seconds * rate_hz)):
        radio.write(k * step, bytes([k & 0xFF]) * size)
        out += radio.deliver(k * step + step - 1)
    return bytes(out + radio.deliver(round((seconds + 1.0) * 1e9)))     # the last packet's tail too


@pytest.mark.parametrize("p_loss", [0.1, 0.3, 0.6])
def test_the_radio_loses_packets_at_the_asked_rate(p_loss):
    radio = XBeeRadio(np.random.default_rng(7), p_loss=p_loss)
    got = _stream(radio, 30.0)
    n, lost = radio.stats.packets, radio.stats.packets_lost
    assert n == 3600                                   # one packet per write
    sigma = math.sqrt(p_loss * (1 - p_loss) / n)
    assert abs(lost / n - p_loss) < 4 * sigma, (lost / n, p_loss, sigma)
    assert len(got) == 40 * (n - lost)                # lost whole, never cut


def test_the_radio_loss_is_seeded():
    a = _stream(XBeeRadio(np.random.default_rng(3), p_loss=0.3, ber=1e-4), 5.0)
    b = _stream(XBeeRadio(np.random.default_rng(3), p_loss=0.3, ber=1e-4), 5.0)
    c = _stream(XBeeRadio(np.random.default_rng(4), p_loss=0.3, ber=1e-4), 5.0)
    assert a == b and a != c


def test_bit_errors_at_the_asked_rate():
    ber = 1e-3
    radio = XBeeRadio(np.random.default_rng(11), ber=ber)
    _stream(radio, 30.0)
    bits = 8 * radio.stats.bytes_in
    assert abs(radio.stats.bit_errors - ber * bits) < 4 * math.sqrt(ber * bits)


def test_a_blackout_drops_every_packet_until_the_channel_is_restored():
    radio = XBeeRadio(np.random.default_rng(1), p_loss=0.0, ber=0.0)
    step = round(1e9 / 120)
    got = []
    for k in range(360):                       # 3 s; blacked out for the second one
        if k == 120:
            radio.set_channel(1.0, 0.0)
        elif k == 240:
            radio.set_channel(0.0, 0.0)
        radio.write(k * step, bytes([k % 256]) * 40)
        got.append(radio.deliver(k * step + step - 1))
    assert all(got[k] for k in range(0, 119)) and all(got[k] for k in range(241, 360))
    assert not any(got[k] for k in range(121, 240)) and radio.stats.packets_lost in (119, 120, 121)
    with pytest.raises(ValueError):
        radio.set_channel(1.5, 0.0)


def test_a_latency_burst_delays_the_packets_and_never_reorders_them():
    radio = XBeeRadio(np.random.default_rng(1), p_loss=0.0, ber=0.0)
    step = round(1e9 / 120)
    arrivals = []                              # (k, ns) of each packet's first byte
    for k in range(240):
        if k == 60:
            radio.set_channel(0.0, 0.0, radio.channel[2] + 200_000_000)     # +0.2 s for a second
        elif k == 180:
            radio.set_channel(0.0, 0.0, radio.channel[2] - 200_000_000)
        radio.write(k * step, bytes([k]) * 40)
        for t in range(k * step, (k + 1) * step, 1_000_000):
            for b in radio.deliver(t):
                if not arrivals or arrivals[-1][0] != b:
                    arrivals.append((b, t))
    order = [k for k, _ in arrivals]
    assert order == sorted(order) == list(range(len(order)))          # every packet, in order
    delay = {k: t - k * step for k, t in arrivals}
    assert all(delay[k] < 30e6 for k in range(0, 59)) and all(200e6 < delay[k] < 230e6 for k in range(61, 179))


def test_the_world_refuses_a_rotor_the_vehicle_does_not_have(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sitl", "--run", str(tmp_path), "--duration", "2",
                        "--bus", f"tcp/127.0.0.1:{free_tcp_port()}", "--fault", "rotor-loss@1,rotor=5"],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and "the vehicle has 4 rotors" in r.stderr, r.stderr
    assert not (tmp_path / "sitl-devices.json").exists()


# ----------------------------------------------------------------------------- the injector on stand-in devices
class _Device:
    """A stand-in sensor: emit(t) returns what it was told to."""

    def __init__(self, out):
        self.out, self.next_event_ns, self.port = out, 10**18, SimpleNamespace(boot_ns=0)

    def emit(self, t_ns):
        return self.out(t_ns)


def _world():
    board = SimpleNamespace(thrusts=[4.0, 4.0, 4.0, 4.0], arm_angles=[0.1, -0.2], manipulator_angle=None)
    commands = []
    plant = SimpleNamespace(command=lambda *a: commands.append(a))
    radio = SimpleNamespace(a_to_b=XBeeRadio(np.random.default_rng(0), p_loss=0.01, ber=1e-7),
                            b_to_a=XBeeRadio(np.random.default_rng(1), p_loss=0.01, ber=1e-7))
    ahrs = _Device(lambda t: b"attitude-bytes")
    mocap = _Device(lambda t: [f"pose-{t}".encode()])
    cfg = SimpleNamespace(sensors=params.load_sensors("default"))
    return SimpleNamespace(board=board, plant=plant, radio=radio, ahrs=ahrs, mocap=mocap, cfg=cfg, server=None,
                           rig=None), commands


def _at(world, injector, t: float):
    t_ns = round(t * 1e9)
    ahrs = world.ahrs.emit(t_ns)          # the world senses first: the injector's events ride on it
    return ahrs, world.mocap.emit(t_ns)


def test_the_injector_acts_on_each_device_at_its_times():
    world, commands = _world()
    faults = ["ahrs-nan@1,for=0.5", "mocap-freeze@2,for=1", "rotor-loss@3,rotor=2,fraction=0.25",
              "servo-stuck@3,servo=2", "radio-blackout@4,for=1", "thrust-sag@6,fraction=0.5,ramp=1"]
    inj = FaultInjector(world, faults)
    assert inj.next_event_ns == 1_000_000_000 and world.ahrs.next_event_ns == 1_000_000_000
    assert _at(world, inj, 0.5) == (b"attitude-bytes", [b"pose-500000000"])        # nothing yet
    nan_frame, _ = _at(world, inj, 1.0)
    (msg,) = mavlink2.MAVLink(None).parse_buffer(nan_frame)
    assert msg.get_type() == "ATTITUDE" and math.isnan(msg.roll) and math.isnan(msg.yawspeed)
    assert _at(world, inj, 1.5)[0] == b"attitude-bytes"                             # over at T + for
    assert _at(world, inj, 1.9)[1] == [b"pose-1900000000"]
    assert _at(world, inj, 2.0)[1] == _at(world, inj, 2.5)[1] == [b"pose-1900000000"]   # frozen
    assert _at(world, inj, 3.0)[1] == [b"pose-3000000000"]
    assert world.board.thrusts == [4.0, 1.0, 4.0, 4.0] and world.board.arm_angles == [0.1, -0.2]
    world.board._device.arm_angles = [0.3, 0.4]                                     # the servo 2 does not follow
    assert world.board.arm_angles == [0.3, -0.2] and commands[-1][0] == [4.0, 1.0, 4.0, 4.0]
    _at(world, inj, 4.0)
    assert world.radio.a_to_b.channel[:2] == world.radio.b_to_a.channel[:2] == (1.0, 1e-7)
    _at(world, inj, 5.0)
    assert world.radio.a_to_b.channel[:2] == (0.01, 1e-7)                           # the links file's again
    for t in (6.0, 6.5, 7.0, 8.0):
        _at(world, inj, t)
        k = 1.0 - 0.5 * min(1.0, t - 6.0)
        assert world.board.thrusts == pytest.approx([4.0 * k, 1.0 * k, 4.0 * k, 4.0 * k])
    assert [e["t"] for e in inj.record if e["did"] != "ended"] == [1.0, 2.0, 3.0, 3.0, 4.0, 6.0]


def test_a_process_fault_signals_the_program_in_the_pids_file(tmp_path):
    world, _ = _world()
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "pids.json").write_text(json.dumps({"firmware": proc.pid}))
        inj = FaultInjector(world, ["firmware-kill@1"], tmp_path / "pids.json")
        _at(world, inj, 1.0)
        assert proc.wait(10) == -signal.SIGKILL
        assert inj.record[0]["pid"] == proc.pid and inj.record[0]["signal"] == "SIGKILL"
    finally:
        proc.kill()
    inj = FaultInjector(world, ["ground-kill@1"], tmp_path / "pids.json")     # no ground in the file
    _at(world, inj, 1.0)
    assert "could not send SIGKILL to ground" in inj.record[0]["error"]


# ----------------------------------------------------------------------------- faults at a flight's phase (EVENT+DT)
class _Board:
    """A stand-in actuator board: ``feed`` sets the spindle command the bytes carry."""

    def __init__(self):
        self.thrusts, self.arm_angles, self.manipulator_angle, self.spindle = [4.0] * 4, [0.1, -0.2], None, 0.0

    def feed(self, data: bytes, t: float) -> bool:
        self.spindle = float(data.decode())
        return True


def test_a_fault_after_an_event_parses_and_prints_back():
    f = parse_fault("vision-kill@spindle+0.25", duration=30)
    assert (f.after, f.t, f.kind.process) == ("spindle", 0.25, "vision") and parse_fault(f.text()) == f
    assert parse_fault("vision-kill@spindle") == parse_fault("vision-kill@spindle+0")
    b = parse_fault("radio-blackout@spindle+1,for=2")
    assert b.end == 3.0 and b.text() == "radio-blackout@spindle+1,for=2"
    assert parse_fault("rotor-loss@6e+0").t == 6.0 and parse_fault("rotor-loss@6e+0").after is None


@pytest.mark.parametrize("text, says", [
    ("vision-kill@spindel+1", "unknown event 'spindel' (one of spindle)"),
    ("vision-kill@spindle+soon", "DT: 'soon' is not a number"),
    ("vision-kill@spindle+-1", "DT = -1 s must be >= 0 and before the run's end (13.3 s)"),
    ("vision-kill@spindle+13.3", "before the run's end"),
    ("vision-kill@spindle+inf", "not a finite number"),
])
def test_a_bad_event_fault_is_refused_saying_why(text, says):
    with pytest.raises(FaultError) as exc:
        check_faults([text], duration=13.3)
    assert says in str(exc.value) and text in str(exc.value)


def test_a_fault_after_the_spindle_starts_waits_for_it_and_follows_it(tmp_path):
    world, _ = _world()
    world.board = _Board()
    proc = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "pids.json").write_text(json.dumps({"vision": proc.pid}))
        inj = FaultInjector(world, ["vision-kill@spindle+0.25", "radio-blackout@spindle+1,for=2"],
                            tmp_path / "pids.json")
        assert inj.next_event_ns == NEVER                       # no time before the event
        for t in (1.0, 5.0, 9.0):
            _at(world, inj, t)
        world.board.feed(b"0.05", 9.5)                          # the neutral pulse's dither: not on
        _at(world, inj, 10.0)
        assert inj.record == [] and inj.events == {} and proc.poll() is None
        world.board.feed(b"1.0", 11.81)                         # the approach: spindle on
        assert inj.events == {"spindle": pytest.approx(11.81)} and inj.next_event_ns == round(12.06e9)
        _at(world, inj, 12.0)
        assert proc.poll() is None
        _at(world, inj, 12.06)
        assert proc.wait(10) == -signal.SIGKILL
        world.board.feed(b"0.0", 13.0)
        world.board.feed(b"1.0", 20.0)                          # a later start changes nothing
        assert inj.events == {"spindle": pytest.approx(11.81)}
        _at(world, inj, 12.81)
        assert world.radio.a_to_b.channel[0] == 1.0             # the blackout: 1 s after the event, for 2 s
        _at(world, inj, 14.81)
        assert world.radio.a_to_b.channel[0] == 0.01
        assert [(e["fault"], round(e["t"], 2)) for e in inj.record] == [
            ("vision-kill@spindle+0.25", 12.06), ("radio-blackout@spindle+1,for=2", 12.81),
            ("radio-blackout@spindle+1,for=2", 14.81)]
        assert inj.summary()["events"] == {"spindle": pytest.approx(11.81)}
    finally:
        proc.kill()


def test_a_fault_whose_event_never_comes_is_never_injected():
    world, _ = _world()
    world.board = _Board()
    inj = FaultInjector(world, ["rotor-loss@spindle+0,rotor=2"])
    for t in np.arange(0.0, 30.0, 0.5):
        world.board.feed(b"0.0", t)
        _at(world, inj, t)
    assert inj.record == [] and world.board.thrusts == [4.0] * 4
