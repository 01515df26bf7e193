"""The rig experiments of seed 3.4 as data: what each flies, for how long, how it is scored.

=================  ===========================================================================
scenario           what
=================  ===========================================================================
rig-damping        (A): z follows the filtered ramp, then 0.1 sin(pi t / 2) (ground/rig/trajectory.py),
                   x, y and yaw held; damping control (3.6), k_t 0.035, k_r 6
rig-compensation   (B): the same with damping + desired compensation (3.8)
rig-teleop         6-DOF teleop (Figure 3.7) from a scripted Xbox pad (:data:`TELEOP_SCRIPT`) through
                   ground.teleop.mapping and params/teleop/xbox.yaml; (3.8)
rig-motor-failure  hover in the teleop's attitude mode (sticks centred) for 2 s, then rotors 1 and 4
                   (the +Y^b side) at half speed, a quarter of their thrust: the vehicle drifts to
                   +y, the safety module stops the arm at the region's +y face and cuts the motors
rig-hover          position hold at the start pose; (3.8), engaged at 0.5 s (the launcher's vehicle
                   arms first, over its radio)
rig-step           the same, then steps of the position setpoint (:data:`STEPS`: z, then x): the
                   vehicle's cascade (its step response) seen through the rig; (3.8)
=================  ===========================================================================

The motor fault is plain data (rotor, speed fraction, from when) for the SITL side to
inject (sitl.rig.faults); the setpoint sources are the vehicle's, run identically by its
controller and by the rig's desired model (3.12).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from firmware.control.quad_pid import QuadSetpoint
from params import Tree, load_teleop

from ..teleop.mapping import RawInput, TeleopMapper
from .teleop import RigTeleop
from .trajectory import RampSine

#: the scripted gamepad of rig-teleop: (from t, to t, stick values); outside the spans the pad
#: is at rest.  Left stick: ly climb, lx yaw; right stick: ry forward (pitch), rx right (roll).
TELEOP_SCRIPT: tuple[tuple[float, float, dict], ...] = (
    (1.0, 2.0, {"ly": 0.4}),            # climb (0.12 m)
    (2.5, 3.5, {"ly": -0.4}),           # descend
    (4.0, 4.7, {"ry": 0.6}),            # forward ...
    (4.7, 5.4, {"ry": -0.6}),           # ... and stop
    (5.8, 6.5, {"rx": 0.6}),            # right ...
    (6.5, 7.2, {"rx": -0.6}),           # ... and stop
    (7.6, 8.6, {"lx": 0.7}),            # yaw right
    (8.6, 9.6, {"lx": -0.7}),           # and back
    (9.6, 10.6, {"ly": 0.3, "rx": -0.5}),   # climb while sliding left
    (10.6, 11.6, {"ly": -0.3, "rx": 0.5}),  # and back
)


def scripted_pad(t: float) -> RawInput:
    """The pad's state at time ``t`` (s) per :data:`TELEOP_SCRIPT`."""
    sticks: dict = {}
    for t0, t1, values in TELEOP_SCRIPT:
        if t0 <= t < t1:
            sticks.update(values)
    return RawInput(t=t, source="gamepad", **sticks)


#: rig-step's setpoint steps: (from t, dx, dy, dz) off the start pose, m (inside the iiwa14 region)
STEPS: tuple[tuple[float, float, float, float], ...] = ((4.0, 0.0, 0.0, 0.1), (8.0, 0.06, 0.0, 0.1))


def step_offset(t: float) -> tuple[float, float, float]:
    """rig-step's offset of the setpoint from the start at time ``t`` (the last step begun)."""
    offset = (0.0, 0.0, 0.0)
    for t0, *d in STEPS:
        if t >= t0:
            offset = tuple(d)
    return offset


@dataclass(frozen=True)
class MotorFault:
    rotor: int               # 1-based, the vehicle file's numbering
    speed_fraction: float    # of the commanded speed
    t_from: float            # s from the start of the run


@dataclass(frozen=True)
class RigScenario:
    name: str
    compensation: bool
    duration: float          # s
    score_from: float        # s: the residual wrench is scored after take-off
    kind: str                # "ramp-sine", "teleop", "hover" (attitude mode), "hold" or "step" (position)
    motor_faults: tuple[MotorFault, ...] = ()
    engage_at: float = 0.0

    def setpoint_source(self, start: np.ndarray, gains: Tree, teleop: Tree | None = None
                        ) -> Callable[[float], QuadSetpoint]:
        """setpoint(t) for a vehicle starting at ``start`` (its position as the rig measures it)."""
        x0, y0, z0 = (float(c) for c in start)
        if self.kind == "ramp-sine":
            ref = RampSine(z0)

            def ramp_sine(t: float) -> QuadSetpoint:
                z, vz, az = ref(t)
                return QuadSetpoint(z=z, vz=vz, az=az, yaw=0.0, xy=(x0, y0))
            return ramp_sine
        if self.kind in ("hold", "step"):
            steps = self.kind == "step"

            def hold(t: float) -> QuadSetpoint:
                dx, dy, dz = step_offset(t) if steps else (0.0, 0.0, 0.0)
                return QuadSetpoint(z=z0 + dz, yaw=0.0, xy=(x0 + dx, y0 + dy))
            return hold
        teleop = teleop or load_teleop("xbox")
        mapper = TeleopMapper(teleop)
        rig_teleop = RigTeleop(teleop, gains.teleop.tilt_max, z0)
        script = self.kind == "teleop"

        def operator(t: float) -> QuadSetpoint:
            pad = scripted_pad(t) if script else RawInput(t=t, source="gamepad")
            return rig_teleop.setpoint(mapper.step(pad))
        return operator


SCENARIOS: dict[str, RigScenario] = {s.name: s for s in (
    RigScenario("rig-damping", compensation=False, duration=10.0, score_from=2.0, kind="ramp-sine"),
    RigScenario("rig-compensation", compensation=True, duration=10.0, score_from=2.0, kind="ramp-sine"),
    RigScenario("rig-teleop", compensation=True, duration=13.0, score_from=1.0, kind="teleop"),
    RigScenario("rig-motor-failure", compensation=True, duration=5.0, score_from=1.0, kind="hover",
                motor_faults=(MotorFault(1, 0.5, 2.0), MotorFault(4, 0.5, 2.0))),
    RigScenario("rig-hover", compensation=True, duration=8.0, score_from=2.0, kind="hold", engage_at=0.5),
    RigScenario("rig-step", compensation=True, duration=12.0, score_from=2.0, kind="step", engage_at=0.5),
)}

SHORT_DURATION = {"rig-damping": 6.0, "rig-compensation": 6.0, "rig-teleop": 9.0, "rig-motor-failure": 5.0,
                  "rig-hover": 4.0, "rig-step": 8.0}
"""The make-test versions' lengths (s)."""
