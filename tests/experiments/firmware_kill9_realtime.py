"""kill -9 of the firmware in flight, in the running SITL stack: motors off by the Maestro's serial timeout,
and the ground says the vehicle is lost.

The stack as `arcflight sitl --scenario idle --realtime 1` starts it (world, logger, firmware, ground with
its PX4-persona endpoint), each process started here so that the firmware's alone can be killed.  A
pymavlink client on the GCS port arms and takes off to 1 m; once the vehicle hovers, SIGKILL the
firmware.  Measured on the world's own state (sim/truth on the bus, the rotors' actual thrusts):
the Maestro holds the last command for its serial timeout (0.10 s), then sends the ESCs home; the
plant's thrust then decays with the motor time constant (20 ms in params/vehicles/hquad.yaml).
"""
from __future__ import annotations

import math
import os
import signal
import time

import pytest
from pymavlink import mavutil

import params
from firmware.hal.maestro_settings import SERIAL_TIMEOUT_S
from ground.vehicle_link import VEHICLE_LOST_S
from tests.netutil import wait_until
from tests.realtime_stack import Stack, Watch, px4_command

pytestmark = pytest.mark.timeout(240)
FRAME_S = 1 / 300
TRUTH_S = 1 / 120


def test_kill_9_of_the_firmware_in_flight_ends_in_motors_off_and_a_lost_vehicle(tmp_path):
    vehicle = params.load_vehicle("hquad")
    hover_each = vehicle.mass * params.GRAVITY / 4
    tau = vehicle.rotors.time_constant
    stack = Stack(tmp_path)
    watch = conn = None
    try:
        watch = Watch(stack.bus)
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{stack.gcs}", source_system=245, source_component=190,
                                          dialect="common")
        wait_until(lambda: (m := conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)) is not None
                   and m.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4, 90.0, 0.0, "the vehicle's heartbeat")
        M = mavutil.mavlink

        def armed() -> bool:       # until the firmware has the ground's setpoints and takes the arm
            px4_command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            _, s = watch.latest()
            return s is not None and min(s.thrusts) > 0.1
        wait_until(armed, 30.0, 0.5, "armed, rotors spinning")
        tries = []                 # the persona takes off once it has the firmware's armed heartbeat

        def took_off() -> bool:
            tries.append(px4_command(conn, M.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7))
            return tries[-1][0] == M.MAV_RESULT_ACCEPTED
        wait_until(took_off, 10.0, 0.5, f"take-off accepted ({tries[-1:]})")
        wait_until(lambda: (s := watch.latest()[1]) is not None and s.position[2] > 0.9, 40.0, 0.1, "1 m up")
        time.sleep(2.0)                                            # hovering

        wall, state = watch.latest()
        os.kill(stack.procs["firmware"].pid, signal.SIGKILL)
        t_kill_wall = time.monotonic()
        t_kill = state.t + (t_kill_wall - wall)                    # sim time (real-time factor ~1)
        assert sum(state.thrusts) > 0.8 * 4 * hover_each and min(state.thrusts) > 0.1, state.thrusts
        stack.procs["firmware"].wait(10)
        wait_until(lambda: watch.latest()[1].t > t_kill + 1.0, 20.0, 0.05, "1 s of sim after the kill")
        with watch.lock:
            after = [s for _, s in watch.truth if s.t >= t_kill - 0.05]
        falling = next(s.t for s in after if s.t > t_kill and sum(s.thrusts) < 0.9 * 4 * hover_each)
        off = next(s.t for s in after if s.t > t_kill and max(s.thrusts) < 0.05 * hover_each)
        print(f"SIGKILL -> thrust falling {1e3 * (falling - t_kill):.0f} ms, every rotor < 5 % of hover "
              f"{1e3 * (off - t_kill):.0f} ms (serial timeout {1e3 * SERIAL_TIMEOUT_S:.0f} ms, motor tau "
              f"{1e3 * tau:.0f} ms)")
        # held until the timeout (a kill does not stop the motors by itself), then cut
        assert SERIAL_TIMEOUT_S - 2 * FRAME_S - TRUTH_S <= falling - t_kill
        assert falling - t_kill <= SERIAL_TIMEOUT_S + FRAME_S + TRUTH_S + tau + 0.02
        assert off - t_kill <= SERIAL_TIMEOUT_S + FRAME_S + 3 * tau + TRUTH_S + 0.02
        assert min(s.velocity[2] for s in after) < -2.0 and after[-1].position[2] < 0.2    # fell: motors off

        lost = wait_until(lambda: [(t, e) for t, e in list(watch.events) if "vehicle lost" in e],
                          VEHICLE_LOST_S + 10.0, 0.1, "the ground's 'vehicle lost'")
        assert VEHICLE_LOST_S - 1.0 < lost[0][0] - t_kill_wall < VEHICLE_LOST_S + 3.0, lost
        assert "no heartbeat from the firmware" in lost[0][1] and "armed when last heard" in lost[0][1]
    finally:
        if conn is not None:
            conn.close()
        if watch is not None:
            watch.close()
        stack.stop()
    from pyulog import ULog
    texts = [m.message for m in ULog(str(tmp_path / "log.ulg")).logged_messages]
    assert any("vehicle lost: no heartbeat from the firmware" in t for t in texts), texts[-10:]
    assert "vehicle lost" in (tmp_path / "ground.log").read_text()
