"""The real-arm implementation (ground/rig/ur_arm.py: UR RTDE + ATI Net F/T RDT) against stand-ins
that speak those protocols on loopback (tests/ur_standin.py), up to the rig controller on top."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

import params
from ground.rig.controller import STOPPED, RigController
from ground.rig.kinematics import ArmKinematics
from ground.rig.netft import NetFT
from ground.rig.rtde import RtdeClient, RtdeError
from ground.rig.ur_arm import URArm
from params.rig_schema import load_rig

from .conftest import ROOT
from .netutil import wait_until
from .rig_doubles import KillRecorder
from .ur_standin import NetFTStandIn, URStandIn


@pytest.fixture(scope="module")
def ur_rig():
    return load_rig("ur10e")


@pytest.fixture
def rig_pair(ur_rig):
    ur = URStandIn(ur_rig.arm.q_start)
    ft = NetFTStandIn()
    # the stand-ins and this test are Python threads on two loaded cores: host gaps of 50 ms happen here,
    # so the watchdog is 5 Hz and a stall 200 ms (the defaults, 20 Hz and 50 ms, are for a real UR)
    arm = URArm("127.0.0.1", ur_rig, NetFT("127.0.0.1", ft.port), rtde_port=ur.rtde_port, script_port=ur.script_port,
                watchdog_hz=5.0, stall_timeout=0.2)
    try:
        yield ur, ft, arm
    finally:
        arm.close()
        ur.close()
        ft.close()


def _for(arm, seconds, qdot=None):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        arm.read()
        if qdot is not None:
            arm.command(qdot)


def test_rtde_handshake_recipes_and_refusals(ur_rig):
    ur = URStandIn(ur_rig.arm.q_start)
    c = RtdeClient("127.0.0.1", ur.rtde_port)
    try:
        c.connect()
        assert c.controller_version() == (5, 11, 0, 0)
        rec = c.setup_outputs(["timestamp", "actual_q", "robot_mode"], 500.0)
        assert rec.types == ("DOUBLE", "VECTOR6D", "INT32")
        with pytest.raises(RtdeError, match="no RTDE variable 'actual_magic'"):
            c.setup_outputs(["actual_q", "actual_magic"], 500.0)
        c.setup_outputs(["timestamp", "actual_q"], 500.0)
        c.start()
        got = c.receive(timeout=0.5)
        assert got is not None and got["actual_q"] == pytest.approx(tuple(ur_rig.arm.q_start))
    finally:
        c.close()
        ur.close()


def test_the_arm_follows_joint_velocities_through_the_follower_program(rig_pair, ur_rig):
    ur, _, arm = rig_pair
    arm.connect()
    assert ur.script.startswith("def arcflight_rig():") and "speedj(" in ur.script
    assert 'rtde_set_watchdog("input_int_register_24", 5, "stop")' in ur.script
    q0 = arm.read().q
    np.testing.assert_allclose(q0, ur_rig.arm.q_start, atol=1e-9)
    qdot = np.array([0.2, 0.0, -0.1, 0.0, 0.1, 0.0])
    t0 = time.monotonic()
    _for(arm, 0.4, qdot)
    elapsed = time.monotonic() - t0
    moved = arm.read().q - q0
    assert arm.events == [], arm.events[:2]
    np.testing.assert_allclose(moved, qdot * elapsed, atol=0.02)        # ramp at 8 rad/s^2, lag ~ms
    assert arm.read().fault is None


def test_silence_brakes_the_arm_and_the_watchdog_stops_the_program(rig_pair):
    ur, _, arm = rig_pair
    arm.connect()
    _for(arm, 0.2, np.full(6, 0.1))
    time.sleep(0.5)                               # the host goes quiet: speedj's 4 ms run out, then 200 ms
    q1 = arm.read().q
    _for(arm, 0.1)
    assert np.abs(arm.read().q - q1).max() < 1e-3                       # at rest
    assert not ur.program_running
    assert "not playing" in arm.read().fault
    assert not arm.command(np.zeros(6)) and "not playing" in arm.events[-1]


def test_bad_commands_are_refused_and_stop_the_arm(rig_pair, ur_rig):
    ur, _, arm = rig_pair
    arm.connect()
    _for(arm, 0.1, np.full(6, 0.1))
    for bad in ([0.1] * 7, [math.nan] * 6, [0.0, 0.0, 4.0, 0.0, 0.0, 0.0]):
        assert not arm.command(bad)
    assert arm.refused == 3 and "beyond its limit" in arm.events[-1]
    _for(arm, 0.1)
    assert ur.inputs["input_int_register_25"] == 0 and np.abs(ur.qd).max() < 1e-9


def test_netft_counts_bias_status_and_a_lost_stream(rig_pair):
    _, ft, arm = rig_pair
    sensor = arm.ft
    ft.wrench = np.array([1.5, -2.0, 9.81, 0.01, -0.02, 0.003])
    sensor.start()
    s = wait_until(lambda: sensor.poll(), 2.0, what="a first Net F/T record")
    np.testing.assert_allclose(s.wrench, ft.wrench, atol=1e-6)
    sensor.bias()
    wait_until(lambda: np.allclose(sensor.poll().wrench, 0.0, atol=1e-6), 2.0, what="the biased record")
    ft.status = 0x80000000                       # a saturated gauge: records dropped, not passed on
    wait_until(lambda: sensor.poll() is not None and sensor.bad_records > 0, 2.0, what="a dropped record")
    before = sensor.poll()
    wait_until(lambda: sensor.poll() is before and sensor.bad_records > 3, 2.0,   # poll() reads the socket
               what="more dropped records")
    assert sensor.poll() is before
    ft.status = 0
    wait_until(lambda: sensor.poll() is not before, 2.0, what="a good record again")
    ft.lost = True

    def quiet_for(seconds=0.03):                 # no new record over that long: the stream has stopped
        t0 = sensor.poll().t
        time.sleep(seconds)
        return sensor.poll().t == t0
    wait_until(quiet_for, 2.0, what="the stream to stop")
    stalled = sensor.poll().t
    time.sleep(0.05)
    assert sensor.poll().t == stalled            # stale: the controller's timeout sees its age


def test_the_rig_controller_flies_the_ur_and_stops_it_when_the_ft_stream_is_lost(rig_pair, ur_rig, tmp_path):
    ur, ft, arm = rig_pair
    # the F/T stand-in is a Python thread on loaded cores: its gaps reach 10 ms, a real Net F/T's do not
    rig_file = tmp_path / "ur10e.yaml"
    rig_file.write_text((ROOT / "params" / "rig" / "ur10e.yaml").read_text().replace(
        "ft_timeout: {value: 0.010", "ft_timeout: {value: 0.060"))
    ur_rig = load_rig(rig_file)
    quad = params.load_vehicle("quad")
    x_t, _ = ArmKinematics(ur_rig).tool(np.array(ur_rig.arm.q_start))
    region = tmp_path / "ur.yaml"
    lo, hi = x_t - 0.3, x_t + 0.3
    region.write_text("schema: arcflight.region/1\nname: ur\nposition:\n" + "".join(
        f"  {k}: {{value: [{a:.3f}, {b:.3f}], unit: m, source: test}}\n" for k, a, b in zip("xyz", lo, hi))
        + "attitude:\n  roll: {value: [-9, 9], unit: deg, source: test}\n"
          "  pitch: {value: [-9, 9], unit: deg, source: test}\n  yaw: {value: [-90, 90], unit: deg, source: test}\n")
    ft.wrench = np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])      # the vehicle pushes 2 N along X^t
    arm.connect()
    kill = KillRecorder()
    from params.rig_schema import load_region
    ctl = RigController(ur_rig, load_region(region), quad, arm, kill)
    ctl.start()
    ctl.engage()
    x0 = ctl.step().tool_position
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.4:
        status = ctl.step()
    assert status.mode == "follow", ctl.events
    dx = status.tool_position - x0
    assert dx[0] == pytest.approx(0.035 * 2.0 * (time.monotonic() - t0), rel=0.35)      # (3.6): k_t F
    assert abs(dx[1]) < 0.005 and abs(dx[2]) < 0.005
    ft.lost = True
    t_lost = time.monotonic()
    while ctl.mode != STOPPED and time.monotonic() - t_lost < 1.0:
        ctl.step()
    assert ctl.mode == STOPPED and "F/T stream lost" in kill.reasons[0]
    assert time.monotonic() - t_lost < 0.06 + 0.2
    _for(arm, 0.1)
    assert np.abs(ur.qd).max() < 1e-9                                   # braked to rest
