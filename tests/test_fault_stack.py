"""Two faults of the matrix (ground/fault_matrix.py) in the full lockstep stack, judged as `make experiments`
judges them, with the physical numbers checked here against their own bounds.

* kill -9 of the firmware hovering at 1 m: the Maestro holds the last pulses for its serial timeout, then
  every rotor stops (tests/experiments/firmware_kill9_realtime.py's bound, here in sim time), the vehicle falls, the ground
  says "vehicle lost", and the world went on without the dead participant.
* a 2 s radio blackout: the firmware's uplink failsafe levels the vehicle, descends at FS_DESC_RATE and
  disarms on the ground, and says so once the downlink is back.
"""
from __future__ import annotations

import json

import pytest

import params
from firmware.hal.maestro_settings import SERIAL_TIMEOUT_S
from ground.fault_criteria import LEVEL_DEG, reported_s
from ground.launcher import launch
from ground.summary import LANDING_SPEED_MAX
from ground.vehicle_link import VEHICLE_LOST_S

pytestmark = pytest.mark.timeout(300)
FRAME_S, TRUTH_S = 1 / 300, 1 / 120


def _fault_run(tmp_path, fault: str) -> tuple[dict, dict, dict]:
    summary = launch("hover", seed=3, out=tmp_path / "run", faults=(fault,), quiet=True)
    sitl = json.loads((tmp_path / "run" / "sitl.json").read_text())
    (verdict,) = summary["faults"]
    print(json.dumps(verdict["checks"], indent=1))
    return summary, verdict, sitl


def test_kill_9_of_the_firmware_in_flight_ends_in_motors_off_and_a_lost_vehicle(tmp_path):
    summary, verdict, sitl = _fault_run(tmp_path, "firmware-kill@6")
    m = verdict["measured"]
    tau = params.load_vehicle("hquad").rotors.time_constant
    assert verdict["pass"] and summary["failure"] is None, verdict["checks"]
    assert m["height_at_fault_m"] > 0.9                        # it was flying
    # held for the serial timeout (the kill alone does not stop the motors), then off within 3 tau
    assert SERIAL_TIMEOUT_S - FRAME_S <= m["motors_off_s"] <= SERIAL_TIMEOUT_S + FRAME_S + 3 * tau + TRUTH_S + 0.02
    assert m["touchdown_speed_m_s"] > 3.0 and m["max_tilt_deg"] < 10.0     # fell level, motors off
    lost = reported_s(m, ("vehicle lost",))
    assert lost is not None and VEHICLE_LOST_S - 1.0 < lost <= VEHICLE_LOST_S + 1.0
    assert "firmware" in sitl["faults"]["participants_dropped"] and sitl["sim_s"] == pytest.approx(13.3)
    assert sitl["faults"]["injected"][0]["signal"] == "SIGKILL"


def test_a_radio_blackout_in_flight_ends_in_the_failsafe_landing(tmp_path):
    summary, verdict, sitl = _fault_run(tmp_path, "radio-blackout@6,for=2")
    m = verdict["measured"]
    assert verdict["pass"] and summary["failure"] is None, verdict["checks"]
    up = sitl["links"]["radio_up"]
    assert up["packets_lost"] >= 200                           # 2 s of setpoints at 120 Hz, every one lost
    assert m["max_tilt_deg"] < LEVEL_DEG and m["excursion_m"] < 0.1
    # FS_UPLINK_TO 0.5 s, then down from 1 m at FS_DESC_RATE 0.5 m/s: about 2.5 s to the ground
    assert 2.0 < m["touchdown_s"] < 4.0 and m["touchdown_speed_m_s"] <= LANDING_SPEED_MAX
    assert m["motors_off_at_end"] and m["motors_off_s"] < m["touchdown_s"] + 3.0
    assert reported_s(m, ("failsafe descent on the ground: disarmed",)) is not None
