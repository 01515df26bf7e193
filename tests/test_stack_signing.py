"""The signed radio through the running stack (ground/launcher.py): a second transmitter achieves nothing.

The launcher makes the run's key; the ground flies a hover.  Meanwhile a test thread is a second
transmitter on the radio channel: it writes pymavlink-made frames into the ground's radio pty
(``sitl-devices.json``'s radio-ground, the pty whose bytes SITL sends over the emulated XBee to the
firmware), spoofing the ground's system and component ids: a forced arm before the ground arms,
then, once a simulated second in flight, flight termination, forced disarm, a zero-thrust
setpoint rolled 30 deg and a PARAM_SET (FS_UPLINK_TO 5 s) -- unsigned, signed with another key,
and signed with the run's own key but stamped two minutes ago (a recording played again).  Run
with both programs --unsigned, the same volleys kill the vehicle (0.97 m RMS).  Criteria: the vehicle is not armed before
the ground arms it, stays armed to the end, the hover holds 2 cm RMS, the parameter is not
changed, and the firmware's counts in the ULog (telemetry v3) are the frames that went in.
"""
from __future__ import annotations

import json
import os
import threading
import time

import numpy as np
import pytest
from pyulog import ULog

from firmware.mavlink_codec import signing_timestamp
from ground.experiments import ARM_AT
from ground.launcher import launch
from params.mavlink_dialect import dialect

d = dialect()
VOLLEYS = 6          # of 12 frames (4 of each kind), one a simulated second from ~1.5 s to ~7 s


def attack_frames(mav) -> list[bytes]:
    """One volley: flight termination, forced disarm, zero thrust rolled 30 deg, FS_UPLINK_TO = 5 s."""
    msgs = [d.MAVLink_command_long_message(1, 1, d.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0, 0, 0, 0),
            d.MAVLink_command_long_message(1, 1, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 21196, 0, 0, 0, 0, 0),
            d.MAVLink_arcflight_tilt_setpoint_message(0, 0, 0, [5236, 0, 0], [0, 0, 0], [0, 0, 0], 0, 1, 7, 0),
            d.MAVLink_param_set_message(1, 1, b"FS_UPLINK_TO", 5.0, d.MAV_PARAM_TYPE_REAL32)]
    return [m.pack(mav) for m in msgs]


class SecondTransmitter(threading.Thread):
    """Writes its volleys into the ground's radio pty while the run flies; counts what it sent by kind."""

    def __init__(self, out):
        super().__init__(daemon=True)
        self.out = out
        self.sent = {"unsigned": 0, "bad_signature": 0, "replayed": 0}
        self.error: BaseException | None = None
        self.done = threading.Event()
        self.volleys = 0

    def senders(self):
        unsigned = d.MAVLink(None, 255, 190)
        wrong = d.MAVLink(None, 255, 190)
        wrong.signing.secret_key, wrong.signing.sign_outgoing, wrong.signing.link_id = os.urandom(32), True, 1
        wrong.signing.timestamp = signing_timestamp(time.time())
        old = d.MAVLink(None, 255, 190)
        old.signing.secret_key = (self.out / "signing.key").read_bytes()      # the run's key, 2 minutes ago
        old.signing.sign_outgoing, old.signing.link_id = True, 1
        old.signing.timestamp = signing_timestamp(time.time() - 120.0)
        return {"unsigned": unsigned, "bad_signature": wrong, "replayed": old}

    def run(self):
        try:
            self._run()
        except BaseException as exc:          # surfaced by the test
            self.error = exc
        finally:
            self.done.set()

    def _run(self):
        devices = self.out / "sitl-devices.json"
        deadline = time.monotonic() + 180
        while not devices.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        path = json.loads(devices.read_text())["devices"]["radio-ground"]
        fd = os.open(path, os.O_WRONLY | os.O_NOCTTY)
        try:
            senders = self.senders()
            for kind, mav in senders.items():    # before anything flies: a forced arm of each kind
                os.write(fd, d.MAVLink_command_long_message(1, 1, d.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196,
                                                            0, 0, 0, 0, 0).pack(mav))
                self.sent[kind] += 1
            # then in flight, one volley a second of simulated time (the logger writes log.ulg once a
            # simulated second): the transmitter shares the ground's UART here, so a wall-clock pace
            # would jam the 120 Hz setpoints whenever the loaded machine runs the simulation slowly
            log, size = self.out / "log.ulg", 0
            while self.volleys < VOLLEYS and time.monotonic() < deadline:
                now = log.stat().st_size if log.exists() else 0
                if now <= size or now < 150_000:
                    time.sleep(0.01)
                    continue
                size = now
                for kind, mav in senders.items():
                    for frame in attack_frames(mav):
                        os.write(fd, frame)     # one frame a write: never interleaved with the ground's
                        self.sent[kind] += 1
                self.volleys += 1
        finally:
            os.close(fd)


@pytest.mark.timeout(240)
def test_a_second_transmitter_cannot_arm_kill_move_or_reparameterise_the_signed_stack(tmp_path):
    out = tmp_path / "hover"
    tx = SecondTransmitter(out)
    tx.start()
    # the radio on ptys (carry=False): the second transmitter writes into the ground's
    summary = launch("hover", seed=2, duration=10.0, out=out, quiet=True, carry=False)
    tx.done.wait(10)
    assert tx.error is None, tx.error
    assert tx.volleys == VOLLEYS and sum(tx.sent.values()) == 3 + VOLLEYS * 12

    assert summary["position_rms_m"] <= 0.02, summary                # it flew its hover, unmoved
    assert summary["contacts"] == 0 and summary["scored_samples"] > 100, summary
    assert summary["attitude_max_deg"]["roll"] < 3.0, summary
    params_file = out / "firmware-params.json"                     # FS_UPLINK_TO never set
    assert not params_file.exists() or "FS_UPLINK_TO" not in params_file.read_text()

    log = ULog(str(out / "log.ulg"))
    tel = log.get_dataset("firmware_telemetry").data
    t = tel["timestamp"] * 1e-6                                     # run time (sim), s
    events = [(m.timestamp * 1e-6, m.message) for m in log.logged_messages if "firmware:" in m.message]
    arming = [(te, text) for te, text in events if any(w in text for w in ("arm", "terminat", "FS_UPLINK_TO"))]
    assert [text.split(" ", 1)[1] for _, text in arming] == ["firmware: armed"], events   # once: never disarmed, killed
    assert arming[0][0] >= ARM_AT                                   # by the ground, at its time
    drops = [te for te, text in events if "radio dropped" in text]
    assert drops and drops[0] < ARM_AT, events                      # the forced arms had come before it
    assert tel["armed"][t > ARM_AT + 1.2].all()                     # armed to the end (HEARTBEAT is 1 Hz)
    last = {k: int(tel[f"uplink_{k}"][-1]) for k in tx.sent}          # the firmware counted what went in
    for kind, n in tx.sent.items():                                   # (the emulated XBee loses 0.2 %)
        assert 0.95 * n <= last[kind] <= n, (kind, last, tx.sent)
    assert all(int(tel[f"downlink_{k}"].max()) == 0 for k in tx.sent)    # the downlink was not attacked
    assert np.all(np.diff(tel["uplink_unsigned"]) >= 0)
