"""Pololu Maestro compact protocol: firmware encoder, SITL decoder, and the two through a pty."""
from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
import serial
from hypothesis import given, strategies as st

import params
from firmware.hal import maestro as fw_maestro
from firmware.hal.maestro import frame_length, set_multiple_targets
from firmware.hal.maestro_settings import SERIAL_TIMEOUT_S, settings_xml
from params.link_schema import load_links
from sitl.devices.actuator_board import ActuatorBoard
from sitl.devices.maestro import ERROR_SERIAL_PROTOCOL, ERROR_SERIAL_TIMEOUT, Maestro, MaestroDecoder
from sitl.devices.maestro_settings import MaestroSettingsError, load_settings
from sitl.links import open_device

ROOT = Path(__file__).resolve().parents[1]


# --------------------------------------------------------------------------- encoder
def test_encoder_bytes_follow_the_users_guide():
    # 1500 us = 6000 qus = 46 * 128 + 112 -> 0x70, 0x2E;  2000 us = 8000 qus = 62 * 128 + 64 -> 0x40, 0x3E
    assert set_multiple_targets(3, [1500.0, 2000.0], 500.0, 2500.0) == bytes(
        [0x9F, 0x02, 0x03, 0x70, 0x2E, 0x40, 0x3E])


def test_encoder_clamps_and_rounds_to_quarter_us():
    frame = set_multiple_targets(0, [900.0, 1000.1, 1000.13, 2500.0], 1000.0, 2000.0)
    targets = [frame[3 + 2 * i] | frame[4 + 2 * i] << 7 for i in range(4)]
    assert targets == [4000, 4000, 4001, 8000]


def test_encoder_rejects_bad_input():
    with pytest.raises(ValueError, match="not finite"):
        set_multiple_targets(0, [float("nan")], 1000.0, 2000.0)
    with pytest.raises(ValueError, match="channel block"):
        set_multiple_targets(20, [1500.0] * 5, 1000.0, 2000.0)
    with pytest.raises(ValueError, match="pulse range"):
        set_multiple_targets(0, [1500.0], 0.0, 2000.0)


def test_seven_channels_at_300_hz_fit_115200_baud_with_headroom():
    assert frame_length(7) == len(set_multiple_targets(0, [1500.0] * 7, 1000.0, 2000.0)) == 17
    line_use = frame_length(7) * 300 * 10 / 115200     # 10 bits a byte on the UART
    assert line_use == pytest.approx(0.4427, abs=1e-4)
    assert "5100 B/s" in fw_maestro.__doc__ and "44 %" in fw_maestro.__doc__


def test_firmware_side_imports_nothing_from_sitl():
    tree = ast.parse((ROOT / "firmware" / "hal" / "maestro.py").read_text())
    names = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    names += [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert not [m for m in names if m.split(".")[0] in ("sitl", "ground")]


# --------------------------------------------------------------------------- decoder
def test_decoder_users_guide_examples():
    d = MaestroDecoder(12)
    assert d.feed(bytes([0x84, 0x00, 0x70, 0x2E])) == [(0, 6000)]
    assert d.feed(bytes([0x9F, 0x02, 0x03, 0x00, 0x00, 0x70, 0x2E])) == [(3, 0), (4, 6000)]
    assert d.errors == 0 and d.commands == 2
    assert d.targets[:5] == [6000, None, None, 0, 6000]


def test_decoder_resynchronises_and_counts_errors():
    d = MaestroDecoder(12)
    stream = bytes(
        [0x01, 0x02]                          # data bytes with no command: 1 error
        + [0x84, 0x05, 0x10]                  # Set Target cut short by the next command: 1 error
        + [0x84, 0x01, 0x20, 0x2E]            # ok: channel 1 = 0x20 + 46*128 = 5920
        + [0xA1, 0x11, 0x22]                  # Get Errors takes no data bytes: its two strays are 1 error
        + [0x84, 0x0C, 0x00, 0x20]            # channel 12 of 12: ignored, 1 error
        + [0x9F, 0x03, 0x0A, 0, 0x20, 0, 0x21, 0, 0x22]  # channels 10, 11 kept; 12 ignored: 1 error
        + [0x9F, 0x00, 0x05]                  # zero count: 1 error, its trailing byte skipped
        + [0x84, 0x02, 0x7F, 0x7F])           # ok: the largest target, 16383
    updates = d.feed(stream)
    assert updates == [(1, 5920), (10, 0x20 << 7), (11, 0x21 << 7), (2, 16383)]
    assert d.errors == 6


def test_decoder_is_independent_of_how_bytes_are_split():
    stream = set_multiple_targets(0, [1100.0, 1200.25, 1900.0], 1000.0, 2000.0) + bytes([0x84, 0x07, 0x10, 0x30])
    whole = MaestroDecoder(12).feed(stream)
    d = MaestroDecoder(12)
    assert [u for b in stream for u in d.feed(bytes([b]))] == whole
    assert whole == [(0, 4400), (1, 4801), (2, 7600), (7, 0x10 | 0x30 << 7)]


def test_micro_maestro_has_no_set_multiple_targets():
    d = MaestroDecoder(6)
    assert d.feed(bytes([0x9F, 0x01, 0x00, 0x70, 0x2E])) == [] and d.errors == 1


@given(first=st.integers(0, 5), pulses=st.lists(st.floats(0.0, 4000.0), min_size=1, max_size=7))
def test_round_trip_encoder_to_decoder(first, pulses):
    lo, hi = 992.0, 2000.0
    updates = MaestroDecoder(12).feed(set_multiple_targets(first, pulses, lo, hi))
    assert updates == [(first + i, round(4 * min(max(p, lo), hi))) for i, p in enumerate(pulses)]


# --------------------------------------------------------------------------- through a pty
def test_frames_through_the_actuator_pty_at_300_hz():
    """The firmware writes one 17-byte frame per 300 Hz tick; at each tick the Maestro has
    received exactly the previous frame (17 * 10 / 115200 = 1.48 ms < 3.33 ms)."""
    links = load_links("default")
    decoder = MaestroDecoder(12)
    pulses = [[1000.0 + 10 * n + ch for ch in range(7)] for n in range(30)]
    with open_device(links.actuators) as dev, serial.Serial(dev.path, 115200, timeout=2.0) as port:
        previous = None
        for n, frame_pulses in enumerate(pulses):
            t = round(n * 1e9 / 300)
            frame = set_multiple_targets(0, frame_pulses, 992.0, 2000.0)
            port.write(frame)
            got = dev.received(t, expect=len(frame))
            if previous is None:
                assert got == b""
            else:
                assert len(got) == 17
                assert decoder.feed(got) == [(ch, round(4 * p)) for ch, p in enumerate(previous)]
            previous = frame_pulses
        assert decoder.errors == 0 and decoder.commands == 29
        assert dev.from_program.stats.bytes_in == 30 * 17


# --------------------------------------------------------------------------- the device: errors, timeout, settings
HQUAD_SETTINGS = ROOT / "params" / "maestro" / "hquad.xml"
HOVER = [1600.0] * 4 + [1500.0, 1500.0]          # us: ESCs 1..4, arms


def hover_frame(pulses=HOVER) -> bytes:
    return set_multiple_targets(0, pulses, 500.0, 2500.0)


def wired(updates) -> list:
    """The updates of the wired channels 0..6 (the unused ones go Off on every return home)."""
    return [u for u in updates if u[0] < 7]


@pytest.fixture(scope="module")
def settings():
    return load_settings(HQUAD_SETTINGS)


@pytest.mark.parametrize("path", sorted((ROOT / "params" / "maestro").glob("*.xml")), ids=lambda p: p.stem)
def test_the_shipped_settings_file_is_the_firmwares_for_its_vehicle(path):
    """params/maestro/<vehicle>.xml is what firmware/hal/maestro_settings.py writes for the vehicle file:
    the firmware's channel map and pulse ranges and the device's settings cannot drift apart."""
    assert path.read_text() == settings_xml(params.load_vehicle(path.stem))
    assert load_settings(path).serial_timeout_s == pytest.approx(SERIAL_TIMEOUT_S)


def test_settings_of_the_hquad(settings, vehicle):
    assert settings.serial_timeout_s == pytest.approx(SERIAL_TIMEOUT_S) == pytest.approx(0.10)
    assert (settings.serial_mode, settings.fixed_baud) == ("UART_FIXED_BAUD_RATE", 115200)
    escs, arms = settings.channels[:4], settings.channels[4:7]
    assert all(c.home_mode == "goto" and c.home == round(4e6 * vehicle.rotors.esc.pwm_min) for c in escs)
    assert all(c.home_mode == "ignore" for c in arms) and {c.home_mode for c in settings.channels[7:]} == {"off"}
    s = vehicle.arms.servo     # the ranges cover the firmware's pulses, on the device's 16 us grid
    assert all(c.minimum <= 4e6 * vehicle.rotors.esc.pwm_min and c.maximum >= 4e6 * vehicle.rotors.esc.pwm_max
               for c in escs)
    assert all(c.minimum <= 4e6 * s.pwm_min and c.maximum >= 4e6 * s.pwm_max for c in arms)
    assert all(c.minimum % 64 == 0 and c.maximum % 64 == 0 for c in settings.channels)


def test_the_serial_timeout_sends_the_escs_home_and_a_command_brings_them_back(settings):
    m = Maestro(12, settings)
    assert m.feed(hover_frame(), 0.0) == [(ch, round(4 * p)) for ch, p in enumerate(HOVER)]
    assert m.timeout_at == pytest.approx(0.10)
    assert m.expire(0.0999) == [] and m.targets[:4] == [6400] * 4
    assert wired(m.expire(0.10)) == [(ch, 4000) for ch in range(4)]     # home: 1000 us, the arms Ignore
    assert m.targets[:6] == [4000] * 4 + [6000, 6000]
    assert m.error_register & ERROR_SERIAL_TIMEOUT and m.timeouts == 1 and m.timeout_at == math.inf
    assert m.expire(0.5) == [] and m.timeouts == 1                      # once per silence
    m.feed(hover_frame(), 0.6)
    assert m.targets[:4] == [6400] * 4 and m.timeout_at == pytest.approx(0.7)
    m.feed(bytes([0xA1]), 0.65)                                          # Get Errors clears the register
    assert m.error_register == 0 and m.timeout_at == pytest.approx(0.75)


def test_garbage_is_not_a_valid_command_and_an_error_sends_every_channel_home(settings):
    m = Maestro(12, settings)
    m.feed(hover_frame(), 0.0)
    out = m.feed(bytes([0x01, 0x02, 0x7F]), 0.05)                   # data bytes with no command
    assert wired(out) == [(ch, 4000) for ch in range(4)] and m.error_register & ERROR_SERIAL_PROTOCOL
    assert m.timeout_at == pytest.approx(0.10)                      # junk does not keep the watchdog quiet
    out = m.feed(hover_frame() + bytes([0xAA]) + hover_frame([1700.0] * 4 + [1500.0] * 2), 0.06)
    out = wired(out)
    assert out[:6] == [(ch, round(4 * p)) for ch, p in enumerate(HOVER)]
    assert out[6:10] == [(ch, 4000) for ch in range(4)]             # the error, in its place in the stream
    assert m.targets[:4] == [6800] * 4 and m.timeout_at == pytest.approx(0.16)


def test_go_home_and_clamping_to_the_channel_range(settings):
    m = Maestro(12, settings)
    m.feed(set_multiple_targets(0, [2400.0] * 4 + [400.0, 2500.0], 300.0, 2500.0), 0.0)
    assert m.targets[:6] == [8000] * 4 + [1984, 10000]              # ESC max 2000 us, servo min 496 us
    assert wired(m.feed(fw_maestro.GO_HOME, 0.01)) == [(ch, 4000) for ch in range(4)]
    assert m.decoder.errors == 0 and m.timeout_at == pytest.approx(0.11)


def test_without_settings_the_emulation_has_no_timeout_and_turns_channels_off_on_errors():
    m = Maestro(12)
    m.feed(hover_frame(), 0.0)
    assert m.timeout_at == math.inf and m.expire(100.0) == []
    assert m.feed(bytes([0x00]), 1.0) == [(ch, 0) for ch in range(12)]


def test_the_actuator_board_cuts_the_motors_at_the_timeout(settings, vehicle):
    board = ActuatorBoard(vehicle, settings)
    assert board.feed(hover_frame(), 1.0) and min(board.thrusts) > 0
    arms = list(board.arm_angles)
    assert board.timeout_at == pytest.approx(1.10)
    assert board.expire(1.10) and board.thrusts == [0.0] * 4 and board.arm_angles == arms


@pytest.mark.parametrize("text, why", [
    ('<UscSettings version="1"><SerialTimeout>10</SerialTimeout>', "malformed XML"),
    ('<?xml version="1.0"?><!DOCTYPE l [<!ENTITY a "aaaaaaaaaa"><!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;">]>'
     '<UscSettings version="1"><SerialTimeout>&b;</SerialTimeout></UscSettings>', "document type"),
    ('<UscSettings version="2"><SerialTimeout>10</SerialTimeout></UscSettings>', "version"),
    ('<UscSettings version="1"><SerialMode>UART_FIXED_BAUD_RATE</SerialMode></UscSettings>', "SerialTimeout"),
    ('<UscSettings version="1">\n<SerialTimeout>-3</SerialTimeout></UscSettings>', ":2: SerialTimeout"),
    ('<UscSettings version="1"><SerialTimeout>\u00b2</SerialTimeout></UscSettings>', "SerialTimeout"),
    ('<UscSettings version="1"><SerialTimeout>10</SerialTimeout><Channels>'
     + '<Channel mode="Servo" min="3968" max="8000" homemode="Goto" home="4000"/>' * 11
     + '</Channels></UscSettings>', "11 <Channel>"),
    ('<UscSettings version="1"><SerialTimeout>10</SerialTimeout><Channels>'
     + '<Channel mode="Servo" min="3968" max="8000" homemode="Later" home="4000"/>' * 12
     + '</Channels></UscSettings>', "homemode"),
    ('<UscSettings version="1"><SerialTimeout>10</SerialTimeout><Channels>'
     + '<Channel mode="Servo" min="9000" max="8000" homemode="Off" home="0"/>' * 12
     + '</Channels></UscSettings>', "min 9000"),
    ("<a>" * 50 + "</a>" * 50, "nested"),
    ("\x00\xff\xfe garbage", "malformed XML"),
])
def test_malformed_settings_files_are_refused_with_file_and_line(tmp_path, text, why):
    path = tmp_path / "maestro.xml"
    path.write_bytes(text.encode("utf-8", errors="surrogateescape") if isinstance(text, str) else text)
    with pytest.raises(MaestroSettingsError) as err:
        load_settings(path)
    assert str(err.value).startswith(str(path)) and why in str(err.value), err.value


def test_vt3s_maestro_cuts_its_escs_at_the_serial_timeout_and_holds_its_tilt_servos():
    """params/maestro/vt3.xml on the emulated board of the vector-thrust family: the firmware's hover frame
    (3 ESCs, 6 tilt servos on a Mini Maestro 12) is taken, and 0.10 s of silence sends the ESCs to motors
    off while every servo holds its angle (a servo's home is Ignore: the arms keep their tilt)."""
    from firmware.vt_outputs import VtMaestroActuators
    from sitl.devices.vt_actuator_board import VtActuatorBoard

    class Port:
        def write(self, data: bytes) -> int:
            self.data = data
            return len(data)
    v = params.load_vehicle("vt3")
    s = load_settings(ROOT / "params" / "maestro" / "vt3.xml")
    assert len(s.channels) == 12 and [c.home_mode for c in s.channels[:9]] == ["goto"] * 3 + ["ignore"] * 6
    board, port = VtActuatorBoard(v, s), Port()
    angles = [0.3, -0.2, 0.1, -0.4, 0.25, 0.05]
    VtMaestroActuators(port, v).write([1.7, 1.6, 1.5], angles)
    assert board.feed(port.data, 0.0) and board.timeout_at == pytest.approx(SERIAL_TIMEOUT_S)
    np.testing.assert_allclose(board.thrusts, [1.7, 1.6, 1.5], atol=0.01)
    np.testing.assert_allclose(board.arm_angles, angles, atol=0.005)
    assert not board.expire(SERIAL_TIMEOUT_S - 1e-4) and min(board.thrusts) > 1.4
    assert board.expire(SERIAL_TIMEOUT_S)
    assert board.thrusts == [0.0] * 3
    np.testing.assert_allclose(board.arm_angles, angles, atol=0.005)
