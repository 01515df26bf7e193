"""The vector-thrust vehicle flown by standard clients in the running SITL stack, and its failsafes there,
in real time (`make experiments`).

vt3 in an idle run in real time (tests/realtime_stack.py: world, logger, firmware, ground.vt_flight with
its PX4-persona endpoint, each its own process group).  Measured on the world's own state (sim/truth on
the bus: pose, the rotors' actual thrusts), in this order on one stack:

* MAVSDK as PX4 users fly it (tests/test_gcs_stack.py's calls): discovery, health, parameters, arm,
  offboard position setpoints with yaw, HOLD, land, auto-disarm.  The body reaches each setpoint, and
  -- a fully actuated vehicle -- translates and turns level: roll and pitch stay within 3 deg.
* A pymavlink GCS takes off to 1 m; SIGKILL of the ground in the hover: nothing more on the uplink.
  The firmware holds its pose on the last state for FS_UPLINK_TO (0.5 s), then its failsafe
  (firmware/vt_firmware.py) levels at the held yaw and descends at FS_DESC_RATE on the flight
  controller's climb rate, lands, and disarms once it has stopped for the landed time
  (firmware/commander.py): motors off on the ground, as the H-quad's.
* A second ground program, a second take-off, then MAV_CMD_DO_FLIGHTTERMINATION: motors off within
  the command's round trip and the motor lag, and the vehicle falls.

The stack runs in real time, so this needs a machine that keeps up: on the 2-core machine shared at a
load of 13-18 the starved firmware froze its output for ~200 ms at vt3's take-off (theta0 puts the CoM
at O, so the lift-off tips the body until r_g is learned) and the vehicle tipped over; it has not been
seen passing there.  The file name keeps it out of `make test`; the same failsafes in a deterministic
closed loop are tests/test_vt_failsafe.py.
"""
from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest
from pymavlink import mavutil

import params
from firmware.commander import Limits
from firmware.frames import euler_from_rot, flip_yz, rot_from_quat, wrap_pi
from tests.netutil import wait_for, wait_until
from tests.realtime_stack import Stack, Watch, px4_command

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.offboard.offboard import Offboard, PositionNedYaw  # noqa: E402
from mavsdk.plugins.param.param import Param  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import FlightMode, LandedState, Telemetry  # noqa: E402

pytestmark = pytest.mark.timeout(420)
VEHICLE = "vt3"
M = mavutil.mavlink


def tilt_deg(state) -> float:
    roll, pitch, _ = euler_from_rot(rot_from_quat(state.quat))
    return math.degrees(max(abs(roll), abs(pitch)))


def connect(port: int):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245, source_component=190,
                                      dialect="common")
    wait_until(lambda: (m := conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)) is not None
               and m.autopilot == M.MAV_AUTOPILOT_PX4, 90.0, 0.0, "the vehicle's heartbeat")
    return conn


def take_off(conn, watch: Watch, z_ground: float) -> None:
    """Arm (until the rotors spin), take off to MIS_TAKEOFF_ALT (1 m), hover 2 s."""
    def armed() -> bool:            # until the firmware has the ground's setpoints and takes the arm
        px4_command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        _, s = watch.latest()
        return s is not None and sum(s.thrusts) > 0.1
    wait_until(armed, 30.0, 0.5, "armed, rotors spinning")
    tries = []

    def took_off() -> bool:
        tries.append(px4_command(conn, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7))
        return tries[-1][0] == M.MAV_RESULT_ACCEPTED
    wait_until(took_off, 10.0, 0.5, f"take-off accepted ({tries[-1:]})")
    wait_until(lambda: watch.latest()[1].position[2] > z_ground + 0.95, 40.0, 0.1, "1 m up")
    time.sleep(2.0)


@pytest.fixture(scope="module")
def vt_stack(tmp_path_factory):
    out = tmp_path_factory.mktemp("vt-failsafe")
    stack = Stack(out, VEHICLE)
    watch = Watch(stack.bus, VEHICLE)
    try:
        yield stack, watch
    finally:
        watch.close()
        stack.stop()


def test_mavsdk_flies_vt3_level_through_offboard_setpoints(vt_stack):
    stack, watch = vt_stack
    v = params.load_vehicle(VEHICLE)
    z_ground = params.standing_height(v)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpin://127.0.0.1:{stack.api}")
        system = sdk.first_autopilot(60.0)
        assert system is not None, "MAVSDK did not discover the vehicle"
        tel, action, param, offboard = Telemetry(system), Action(system), Param(system), Offboard(system)
        assert system.autopilot_type().name.lower() == "px4"
        wait_for(lambda: tel.health_all_ok(), 30.0, "health all ok (mocap position, flight controller)")
        assert not tel.armed() and tel.landed_state() == LandedState.ON_GROUND
        assert param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(1.0)
        wait_for(lambda: "FS_UPLINK_TO" in {p.name for p in param.get_all_params().float_params}, 20.0,
                 "the firmware's parameters through the ground")
        action.arm()
        wait_for(lambda: tel.armed(), 10.0, "armed")
        offboard.set_position_ned(PositionNedYaw(0.0, 0.0, 0.0, 0.0))
        offboard.start()
        wait_for(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 2.0, "offboard")
        t_start = watch.latest()[1].t
        for n, e, d, yaw in ((0.0, 0.0, -1.0, 0.0), (0.6, 0.0, -1.0, 90.0), (0.6, 0.8, -1.2, -45.0)):
            offboard.set_position_ned(PositionNedYaw(n, e, d, yaw))
            target = flip_yz((n, e, d)) + (0.0, 0.0, z_ground)      # {e}, Z up, of the body origin
            psi = -math.radians(yaw)                                   # NED yaw -> the seed's yaw

            def there() -> bool:
                s = watch.latest()[1]
                err_yaw = abs(wrap_pi(euler_from_rot(rot_from_quat(s.quat))[2] - psi))
                return np.linalg.norm(s.position - target) < 0.05 and err_yaw < math.radians(3.0)
            wait_until(there, 30.0, 0.05, f"the body at offboard setpoint {(n, e, d, yaw)} (truth)")
        flown = watch.since(t_start)
        offboard.stop()
        wait_for(lambda: tel.flight_mode() == FlightMode.HOLD, 5.0, "hold after offboard.stop()")
        action.land()
        wait_for(lambda: tel.landed_state() == LandedState.ON_GROUND and not tel.armed(), 40.0,
                 "landed and disarmed")
    finally:
        sdk.destroy()
    hover = v.mass * params.GRAVITY
    tilt = max(tilt_deg(s) for s in flown if s.position[2] > z_ground + 0.2)
    print(f"\nMAVSDK flight of vt3: {len(flown)} truth samples, max roll/pitch in the air {tilt:.2f} deg")
    assert tilt < 3.0                      # translated and turned by tilting the rotors, not the body
    refused = [text for _, text in watch.events if "stamp not believed" in text]
    assert not refused, refused            # the ground's stamps on the vehicle's clock (ground/bus_clock.py)
    wait_until(lambda: max(watch.latest()[1].thrusts) < 0.02 * hover, 5.0, 0.05, "motors off after landing")
    assert watch.latest()[1].position[2] < z_ground + 0.03


def test_ground_silent_in_flight_levels_descends_lands_and_stops_the_motors(vt_stack):
    stack, watch = vt_stack
    v = params.load_vehicle(VEHICLE)
    hover = v.mass * params.GRAVITY
    z_ground = params.standing_height(v)
    lim = Limits()                                 # the store's defaults: FS_UPLINK_TO, FS_DESC_RATE
    conn = connect(stack.gcs)
    try:
        take_off(conn, watch, z_ground)
    finally:
        conn.close()
    wall, state = watch.latest()
    os.kill(stack.procs["ground"].pid, signal.SIGKILL)
    t_kill = state.t + (time.monotonic() - wall)   # sim time (real-time factor ~1)
    stack.procs["ground"].wait(10)
    assert sum(state.thrusts) > 0.8 * hover, state.thrusts
    x0, z0 = state.position[:2].copy(), float(state.position[2])

    def stopped() -> bool:
        s = watch.latest()[1]
        return s.t > t_kill + 2.0 and max(s.thrusts) < 0.02 * hover
    wait_until(stopped, 30.0, 0.1, "motors off after the failsafe landing")
    time.sleep(0.5)
    after = watch.since(t_kill)
    t = np.array([s.t for s in after])
    z = np.array([s.position[2] for s in after])
    vz = np.array([s.velocity[2] for s in after])
    total = np.array([sum(s.thrusts) for s in after])
    t_fs = t_kill + lim.uplink_timeout
    holding = t < t_fs - 0.05
    assert np.all(np.abs(z[holding] - z0) < 0.05), z[holding]          # the last state held, not a drop
    t_down = t[np.argmax(z < z_ground + 0.03)]                          # touch-down
    t_off = t[np.argmax(np.array([max(s.thrusts) for s in after]) < 0.02 * hover)]
    steady = (t > t_fs + 0.8) & (t < t_down - 0.2)                       # the descent, its start flown out
    print(f"\nvt3 uplink lost: failsafe from {t_fs - t_kill:.2f} s, touch-down {t_down - t_kill:.2f} s, motors "
          f"off {t_off - t_kill:.2f} s after the kill; descent {np.mean(vz[steady]):.3f} m/s "
          f"(FS_DESC_RATE {lim.descent_rate}), max tilt {max(tilt_deg(s) for s in after):.1f} deg, drift "
          f"{max(np.linalg.norm(s.position[:2] - x0) for s in after):.3f} m")
    assert steady.sum() >= 60, (t_down - t_kill)                        # >= 0.5 s of steady descent at 120 Hz
    assert np.mean(vz[steady]) == pytest.approx(-lim.descent_rate, abs=0.1)
    assert np.max(np.abs(vz[steady] + lim.descent_rate)) < 0.2
    assert max(tilt_deg(s) for s in after) < 5.0                        # level all the way down
    assert max(np.linalg.norm(s.position[:2] - x0) for s in after) < 0.3
    assert np.all(total[t < t_down] > 0.5 * hover)                      # flown down, not dropped
    # on the ground: stopped for the landed time (after the failsafe's first second), then disarmed
    assert t_down < t_off <= t_down + lim.landed_time + 1.5
    assert all(max(s.thrusts) < 0.02 * hover for s in after if s.t > t_off + 0.1)
    assert abs(after[-1].velocity[2]) < 0.05 and after[-1].position[2] < z_ground + 0.03


def test_kill_in_flight_cuts_the_motors(vt_stack):
    stack, watch = vt_stack
    v = params.load_vehicle(VEHICLE)
    hover = v.mass * params.GRAVITY
    z_ground = params.standing_height(v)
    if stack.procs["ground"].poll() is not None:        # after the uplink-loss test: a new ground program
        stack.start_ground("ground2")
    conn = connect(stack.gcs)
    try:
        take_off(conn, watch, z_ground)
        wall, state = watch.latest()
        assert sum(state.thrusts) > 0.8 * hover, state.thrusts
        t_send = time.monotonic()
        result, _ = px4_command(conn, M.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
        t_ack = time.monotonic()
    finally:
        conn.close()
    assert result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_IN_PROGRESS), result
    t_cmd = state.t + (t_send - wall)
    wait_until(lambda: watch.latest()[1].t > t_cmd + 2.0, 20.0, 0.05, "2 s of sim after the kill")
    after = watch.since(t_cmd)
    off = next(s.t for s in after if max(s.thrusts) < 0.05 * hover / v.geometry.arms)
    print(f"\nvt3 kill: ACK after {1e3 * (t_ack - t_send):.0f} ms, every rotor < 5 % of hover "
          f"{1e3 * (off - t_cmd):.0f} ms after the command")
    assert off - t_cmd <= (t_ack - t_send) + 0.25          # the radio's latency, a cycle, the motor lag
    assert all(max(s.thrusts) < 0.05 * hover / v.geometry.arms for s in after if s.t > off)   # stays off
    assert min(s.velocity[2] for s in after) < -2.0 and after[-1].position[2] < z_ground + 0.1   # fell
