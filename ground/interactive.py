"""Scenario ``idle``: no script; a GCS or API client flies the vehicle through the PX4-persona endpoint.

The vehicle waits on the ground, disarmed.  Each ground cycle polls the endpoint
(UDP 127.0.0.1:14550 for a GCS, :14540 for MAVSDK), updates the backend with the
mocap state, and asks the guidance for the reference the position loop follows.  All of
it runs on the ground's own clock, not the mocap stamps: a cycle without a good sample
still polls the endpoint (:meth:`Interactive.idle`), so telemetry and the offboard-loss
timer go on and the local-position health turns false once the pose is 0.5 s old.
A landing that has touched down disarms the vehicle, as PX4's land detector does.
The operator's tool commands (manipulator angle, drilling force, spindle: ground/tool.py) come
through the endpoint as well; a tool vehicle over the board also takes a work target, and then
flies chapter 5's mode with the operator's force (ground/work/operator.py).
"""
from __future__ import annotations

import logging

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from .gcs import GcsEndpoint, GcsListen
from .gcs.stack_backend import StackBackend
from .guidance import Guidance, Phase
from .position_loop import GAP_S
from .tool import Tool
from .trajectories import Setpoint
from .vehicle_link import VehicleLink


class _Refusals(logging.Handler):
    """The ground's warnings (the endpoint's refusals, offboard loss, termination; the tool guard)
    kept for the run's log."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.lines: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append(f"{record.name}: {record.getMessage()}")


class Interactive:
    name = "idle"
    scene = "open"
    auto_arm = False
    guidance_class = Guidance          # a vehicle family's own (ground/vt_interactive.py)
    backend_class = StackBackend

    def __init__(self, link: VehicleLink, z_ground: float, gcs: GcsListen = GcsListen(),
                 manipulator=None, work=None):
        """``manipulator``: the vehicle file's manipulator when the vehicle carries it, else None;
        ``work(guidance, tool)``: builds the chapter-5 mode (ground/work/operator.py) for a tool vehicle
        over a registered board (None: no work targets)."""
        self.link = link
        self.with_manipulator = manipulator is not None
        self.guidance = self.guidance_class(z_ground)
        tool = manipulator.get("tool") if manipulator is not None else None
        self.tool = Tool(manipulator, z_stand=z_ground, **({"force_max": float(tool.force_max)} if tool else {}))
        self.work = work(self.guidance, self.tool) if work is not None else None
        self.backend = self.backend_class(self.guidance, link, self.tool,
                                          *((self.work,) if self.work is not None else ()))
        self.endpoint = GcsEndpoint(self.backend, links=gcs.links(), signing_key=gcs.signing_key)
        self.refusals = _Refusals()
        logging.getLogger("ground").addHandler(self.refusals)
        self._was_armed = False
        self._params_requested = False
        self._last_step: float | None = None

    def step(self, now: float, position, velocity, eta, omega) -> Setpoint:
        """One ground cycle with a good mocap sample (``now``: the ground's own clock): the endpoint's
        traffic, then the reference for the position loop."""
        if self._last_step is not None and now - self._last_step > GAP_S:
            self.guidance.rejoin(position)
        self._last_step = now
        self.backend.update(now, position, velocity, eta, omega)
        self._poll(now)
        if self.guidance.touched_down(now):
            self.link.disarm()
            self.guidance.disarmed()
        if self.guidance.phase not in (Phase.HOLD, Phase.OFFBOARD):
            self.tool.stop()                  # pushing only in hovering flight
        if self.guidance.phase == Phase.LAND:
            self.tool.stow()                  # the arm folds before it could touch the ground
        self.tool.step(now)
        speed = float(np.linalg.norm(velocity))
        sp = self.guidance.step(now, position, speed)
        if self.work is not None and self.work.state.setpoint is not None:
            return self.work.state.setpoint       # in contact: the body reference of the impedance law's tip
        return sp

    def idle(self, now: float) -> None:
        """A ground cycle without a good mocap sample: the endpoint goes on at ``now`` (telemetry, the
        offboard-loss timer), the position it reports ages and its health turns false."""
        self.backend.tick(now)
        self._poll(now)

    def _poll(self, now: float) -> None:
        if not self._params_requested and self.link.view.heartbeat_t is not None:
            self.link.request_params()        # the firmware's parameters, for the GCS's list
            self._params_requested = True
        self.endpoint.poll(now)
        armed = self.link.view.armed
        if self._was_armed and not armed and self.guidance.phase != Phase.ON_GROUND:
            self.guidance.disarmed()          # disarmed or killed by the firmware (failsafe, kill)
        self._was_armed = armed

    def idle_on_ground(self) -> bool:
        """Armed and waiting on the ground for a take-off: the rotors idle (PX4's armed-on-ground idle).
        The position loop's law there asks for hover thrust (its reference is where the vehicle stands),
        which lifts the weight off the skids: a tool vehicle, its drill's weight off the centre, tipped
        over within 1.5 s of arming in SITL."""
        return self.guidance.phase == Phase.ON_GROUND and self.link.view.armed

    def manipulator(self, t: float) -> float:
        return self.tool.angle

    def push(self, t: float, position, velocity) -> tuple[np.ndarray, float] | None:
        if self.work is not None and self.work.engaged:
            return None                           # the operator's force is the impedance law's F_d
        out = self.tool.push(self.guidance.yaw, velocity)
        while self.tool.events:
            self.backend.relay(self.tool.events.pop(0))
        return out

    def take_events(self) -> list[str]:
        """What the endpoint logged since the last call (the ground puts it on ground/events)."""
        out, self.refusals.lines = self.refusals.lines, []
        for text in self.work.take_events() if self.work is not None else ():
            self.backend.relay(text, mavlink.MAV_SEVERITY_INFO)    # the operator hears the stages
            out.append(text)
        return out

    def close(self) -> None:
        logging.getLogger("ground").removeHandler(self.refusals)
        self.endpoint.close()
