"""A kinematic stand-in for the vehicle behind the GCS endpoint (ground/gcs/backend.py's protocol).

The endpoint, MAVSDK, MAVProxy, the CLI and the teleop session are tested against it
(:func:`fake_vehicle` puts it behind an endpoint polled by a thread, in wall-clock or in
simulated time: :class:`SimClock`), and tools/bench_gcs.py measures the endpoint over it;
the real vehicle is ground/gcs/stack_backend.py.
"""
from __future__ import annotations

import contextlib
import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from ground.gcs import GcsEndpoint, LinkConfig, PollThread
from ground.gcs.backend import Battery, Health, LoopTiming, RadioQuality, ToolState, Vec3, VehicleStatus
from ground.gcs.parameters import BoundedParam, ParamTable
from ground.px4 import AUTO_LAND, AUTO_LOITER, AUTO_TAKEOFF, OFFBOARD, AutoSubMode, MainMode, mode_name
from params import GRAVITY
from tests.netutil import free_udp_port


def _fake_params() -> ParamTable:
    return ParamTable({   # PX4 names for what the kinematic vehicle uses; MPC_XY_CRUISE is what MAVSDK reads
        "MPC_TKO_SPEED": BoundedParam(1.0, 0.2, 3.0),        # m/s climb in takeoff
        "MPC_LAND_SPEED": BoundedParam(0.8, 0.2, 2.0),       # m/s descent in land
        "MPC_XY_VEL_MAX": BoundedParam(2.0, 0.2, 5.0),       # m/s horizontal limit
        "MPC_Z_VEL_MAX_UP": BoundedParam(1.0, 0.2, 3.0),     # m/s vertical limit (both ways here)
        "MPC_XY_CRUISE": BoundedParam(1.0, 0.2, 5.0),
        "MPC_YAWRAUTO_MAX": BoundedParam(90.0, 5.0, 360.0),  # deg/s
        "SDLOG_MODE": BoundedParam(0, -1, 4),                # int param (the logger's mode)
        "TOOL_F_MAX": BoundedParam(6.0, 0.5, 10.0),          # N, the push at DO_SET_ACTUATOR force 1.0
        "TOOL_ARM_MIN": BoundedParam(-90.0, -90.0, -90.0),   # deg, the manipulator at actuator -1 (fixed)
        "TOOL_ARM_MAX": BoundedParam(90.0, 90.0, 90.0),      # deg, at +1
    })


@dataclass
class FakeBackend:
    """Kinematic multirotor: velocity tracks a first-order command (tau), attitude follows the
    acceleration (tilt = atan(a/g)), ground at z = 0.  Step it with :meth:`step`.  It arms,
    takes off at MPC_TKO_SPEED then holds, follows offboard position setpoints (P gain,
    speed-limited), lands at MPC_LAND_SPEED, disarms, and falls when killed in the air."""
    position_gain: float = 2.0          # 1/s, position error -> velocity command
    tau_s: float = 0.15                 # velocity response time constant
    health: Health = field(default_factory=Health)
    battery: Battery = field(default_factory=lambda: Battery(16.2, 0.8, 4.0))
    params: ParamTable = field(default_factory=_fake_params)
    roll_limit: float = math.radians(60.0)   # the H-quad's independent roll range
    loops: LoopTiming = field(default_factory=LoopTiming)   # what the fake reports as its loops
    radio: RadioQuality | None = None                      # and as its radio

    def __post_init__(self):
        self._lock = threading.RLock()
        self._t: float | None = None
        self._armed = False
        self._mode = AUTO_LOITER
        self._landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        self._p = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._rpy = [0.0, 0.0, 0.0]
        self._rates = (0.0, 0.0, 0.0)
        self._target = (0.0, 0.0, 0.0)  # hold / takeoff / offboard position target
        self._yaw_target: float | None = None
        self._setpoint: tuple[Vec3, float | None] | None = None
        self.roll_target = 0.0
        self.arm_angle = math.radians(90.0)    # stowed along +Y^b, as the H-quad's
        self.push_force = 0.0
        self.spindle = 0.0

    # ------------------------------------------------------------------ protocol
    def status(self) -> VehicleStatus:
        with self._lock:
            return VehicleStatus(self._t or 0.0, self._armed, int(self._mode[0]), int(self._mode[1]),
                                 self._landed, tuple(self._p), tuple(self._v), tuple(self._rpy),
                                 self._rates, self.battery, self.health, self.loops,
                                 ToolState(self.arm_angle, self.push_force, self.push_force, self.spindle, 0.0),
                                 self.radio)

    def arm(self, force: bool = False) -> tuple[bool, str]:
        with self._lock:
            if self._armed:
                return True, ""
            if not (self.health.prearm_ok or force):
                return False, "Arming denied: pre-arm checks failed"
            self._armed = True
            self._hold_here()
            return True, ""

    def disarm(self, force: bool = False) -> tuple[bool, str]:
        with self._lock:
            if self._landed != mavlink.MAV_LANDED_STATE_ON_GROUND and not force:
                return False, "Disarm denied: not landed"
            self._disarm()
            return True, ""

    def kill(self) -> None:
        with self._lock:
            self._disarm()

    def takeoff(self, altitude_m: float) -> tuple[bool, str]:
        with self._lock:
            if not self._armed:
                return False, "Takeoff denied: disarmed"
            if self._landed != mavlink.MAV_LANDED_STATE_ON_GROUND:
                return False, "Takeoff denied: not on ground"
            self._mode = AUTO_TAKEOFF
            self._landed = mavlink.MAV_LANDED_STATE_TAKEOFF
            self._target = (self._p[0], self._p[1], -float(altitude_m))
            return True, ""

    def land(self) -> tuple[bool, str]:
        with self._lock:
            if not self._armed or self._landed == mavlink.MAV_LANDED_STATE_ON_GROUND:
                return False, "Land denied: on ground"
            self._mode = AUTO_LAND
            self._landed = mavlink.MAV_LANDED_STATE_LANDING
            self._target = (self._p[0], self._p[1], 0.0)
            return True, ""

    def hold(self) -> tuple[bool, str]:
        with self._lock:
            self._hold_here()
            return True, ""

    def set_mode(self, main: int, sub: int) -> tuple[bool, str]:
        with self._lock:
            if (main, sub) == OFFBOARD:
                if self._setpoint is None:
                    return False, "Offboard denied: no setpoint"
                self._mode = OFFBOARD
                return True, ""
            if main in (MainMode.MANUAL, MainMode.ALTCTL, MainMode.POSCTL, MainMode.ACRO,
                        MainMode.STABILIZED, MainMode.RATTITUDE):
                return False, f"{mode_name(main, sub)} denied: no manual input"
            if (main, sub) == (MainMode.AUTO, AutoSubMode.MISSION):
                return False, "Mission denied: no mission"
            return False, f"{mode_name(main, sub)} not supported"

    def offboard_setpoint(self, t: float, position_ned: Vec3, yaw: float | None) -> None:
        with self._lock:
            self._setpoint = (tuple(position_ned), yaw)

    def set_roll(self, roll: float) -> tuple[bool, str]:
        """The H-quad's independent roll (optional in the protocol): kept as the roll target."""
        with self._lock:
            if abs(roll) > self.roll_limit:
                return False, f"Roll {math.degrees(roll):.0f} deg beyond the vehicle's {math.degrees(self.roll_limit):.0f} deg"
            self.roll_target = roll
            return True, ""

    def set_tool(self, arm: float | None, force: float | None, spindle: float | None = None) -> tuple[bool, str]:
        """DO_SET_ACTUATOR's normalized manipulator (-1..1), push force (0..1) and spindle (-1..1), kept as given."""
        with self._lock:
            if spindle is not None:
                if spindle != 0.0 and not self._armed:
                    return False, "Spindle denied: disarmed"
                self.spindle = spindle
            if force is not None and force > 0.0 and self._landed == mavlink.MAV_LANDED_STATE_ON_GROUND:
                return False, "Tool force denied: not flying"
            if arm is not None:
                lo, hi = self._param("TOOL_ARM_MIN"), self._param("TOOL_ARM_MAX")
                self.arm_angle = math.radians(lo + 0.5 * (arm + 1.0) * (hi - lo))
            if force is not None:
                self.push_force = force * self._param("TOOL_F_MAX")
            return True, ""

    def list_params(self) -> dict[str, float | int]:
        with self._lock:
            return self.params.values()

    def get_param(self, name: str):
        with self._lock:
            return self.params.get(name)

    def set_param(self, name: str, value):
        with self._lock:
            return self.params.set(name, value)

    # ------------------------------------------------------------------ kinematics
    def _hold_here(self) -> None:
        self._mode = AUTO_LOITER
        self._target = (self._p[0], self._p[1], min(self._p[2], 0.0))
        self._yaw_target = None

    def _disarm(self) -> None:
        self._armed = False
        self._mode = AUTO_LOITER

    def _param(self, name: str) -> float:
        return float(self.params[name])

    def step(self, now: float) -> None:
        """Advance the vehicle to time `now` (s)."""
        with self._lock:
            if self._t is None:
                self._t = now
                return
            dt = min(now - self._t, 0.1)
            self._t = now
            if dt <= 0.0:
                return
            v_cmd = self._velocity_command()
            a = [(c - v) / self.tau_s for c, v in zip(v_cmd, self._v)] if self._armed else [0.0, 0.0, GRAVITY]
            self._v = [v + ai * dt for v, ai in zip(self._v, a)]
            self._p = [p + v * dt for p, v in zip(self._p, self._v)]
            if self._p[2] >= 0.0:                             # the ground
                self._p[2] = 0.0
                self._v[2] = min(self._v[2], 0.0)
                if not self._armed:
                    self._v = [0.0, 0.0, 0.0]
                    a = [0.0, 0.0, 0.0]
            self._attitude(a, dt)
            self._landed_state()

    def _velocity_command(self) -> list[float]:
        if self._mode == OFFBOARD and self._setpoint is not None:
            self._target, self._yaw_target = self._setpoint
        elif self._landed == mavlink.MAV_LANDED_STATE_ON_GROUND and self._mode != OFFBOARD:
            return [0.0, 0.0, 0.0]
        v = [self.position_gain * (t - p) for t, p in zip(self._target, self._p)]
        vxy_max, vz_max = self._param("MPC_XY_VEL_MAX"), self._param("MPC_Z_VEL_MAX_UP")
        if self._mode == AUTO_TAKEOFF:
            vz_max = self._param("MPC_TKO_SPEED")
        elif self._mode == AUTO_LAND:
            v[2] = vz_max = self._param("MPC_LAND_SPEED")
        vxy = math.hypot(v[0], v[1])
        if vxy > vxy_max:
            v[0], v[1] = v[0] * vxy_max / vxy, v[1] * vxy_max / vxy
        v[2] = max(-vz_max, min(vz_max, v[2]))
        return v

    def _attitude(self, a: list[float], dt: float) -> None:
        yaw = self._rpy[2]
        if self._armed and self._yaw_target is not None:
            step = self._param("MPC_YAWRAUTO_MAX") * math.pi / 180.0 * dt
            err = (self._yaw_target - yaw + math.pi) % (2 * math.pi) - math.pi
            yaw = yaw + max(-step, min(step, err))
        c, s = math.cos(yaw), math.sin(yaw)
        a_fwd, a_right = c * a[0] + s * a[1], -s * a[0] + c * a[1]
        thrust = GRAVITY - a[2] if self._armed else GRAVITY
        rpy = [math.atan2(a_right, thrust), -math.atan2(a_fwd, thrust), (yaw + math.pi) % (2 * math.pi) - math.pi]
        if not self._armed or self._landed == mavlink.MAV_LANDED_STATE_ON_GROUND:
            rpy[0] = rpy[1] = 0.0
        self._rates = tuple(((n - o + math.pi) % (2 * math.pi) - math.pi) / dt for n, o in zip(rpy, self._rpy))
        self._rpy = rpy

    def _landed_state(self) -> None:
        airborne = self._p[2] < -0.05
        if self._landed == mavlink.MAV_LANDED_STATE_TAKEOFF:
            if self._p[2] <= self._target[2] + 0.05:
                self._landed = mavlink.MAV_LANDED_STATE_IN_AIR
                self._hold_here()
        elif self._landed == mavlink.MAV_LANDED_STATE_LANDING:
            if self._p[2] >= 0.0:
                self._landed = mavlink.MAV_LANDED_STATE_ON_GROUND
        else:
            self._landed = mavlink.MAV_LANDED_STATE_IN_AIR if airborne else mavlink.MAV_LANDED_STATE_ON_GROUND
        if not self._armed and not airborne:
            self._landed = mavlink.MAV_LANDED_STATE_ON_GROUND


class SimClock:
    """Simulated seconds for a :class:`~ground.gcs.endpoint.PollThread` (``clock=sim.now``, with
    :meth:`mark` as its last step): the test moves time with :meth:`advance`, which returns once
    the thread has stepped the vehicle and polled the endpoint at the new time.  A client's
    wall-clock timeouts then only bound how long a reply may take, never what the vehicle does."""

    def __init__(self, t0: float = 100.0, step: float = 0.01):
        self.t, self.step = t0, step
        self._polled = -math.inf
        self._cv = threading.Condition()

    def now(self) -> float:
        return self.t

    def mark(self, now: float) -> None:
        with self._cv:
            self._polled = now
            self._cv.notify_all()

    def advance(self, seconds: float) -> None:
        """Move time on by ``seconds`` in steps of at most ``step``, each one polled."""
        end = self.t + seconds
        while self.t < end - 1e-9:
            self.t = min(end, self.t + self.step)
            with self._cv:
                assert self._cv.wait_for(lambda: self._polled >= self.t, timeout=5.0), "the poll thread stalled"

    def run_until(self, pred, seconds: float, what: str) -> float:
        """Advance until ``pred()`` holds; fails after ``seconds`` simulated.  Returns the seconds it took."""
        t0 = self.t
        while not pred():
            assert self.t - t0 < seconds, f"not within {seconds:g} simulated s: {what}"
            self.advance(self.step)
        return self.t - t0

    def during(self, call, seconds: float = 10.0):
        """``call()`` (a client blocking until telemetry arrives, e.g. a heartbeat) in a worker
        thread while time moves on; its result."""
        with ThreadPoolExecutor(1) as pool:
            future = pool.submit(call)
            t0 = self.t
            while not future.done():
                assert self.t - t0 < seconds, f"{call} still waiting after {seconds:g} simulated s"
                self.advance(self.step)
            return future.result()


@contextlib.contextmanager
def fake_vehicle(sim: SimClock | None = None, rate_hz: float = 200.0, signing_key: bytes | None = None):
    """A :class:`FakeBackend` behind a :class:`~ground.gcs.endpoint.GcsEndpoint` sending to two free
    loopback ports (a client listens with ``udpin:127.0.0.1:<port>``), polled by a thread: in wall-clock
    time, or in ``sim``'s; with ``signing_key`` both links require MAVLink 2 signing, as beyond
    loopback.  Yields ``(fake, endpoint, gcs_port, api_port)``."""
    gcs_port, api_port = free_udp_port(), free_udp_port()
    fake = FakeBackend()
    signed = signing_key is not None
    endpoint = GcsEndpoint(fake, links=[LinkConfig("gcs", gcs_port, signing=signed),
                                        LinkConfig("api", api_port, signing=signed)], signing_key=signing_key)
    thread = (PollThread(fake.step, endpoint.poll, rate_hz=rate_hz) if sim is None
              else PollThread(fake.step, endpoint.poll, sim.mark, rate_hz=rate_hz, clock=sim.now))
    thread.start()
    try:
        yield fake, endpoint, gcs_port, api_port
    finally:
        thread.stop()
        endpoint.close()
