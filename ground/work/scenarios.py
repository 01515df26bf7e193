"""Chapter 5's experiments (seed 5.6.2) as ground scripts: ``contact-force``, ``drill``, ``screw``.

* ``drill`` (vehicle hquad_drill): three holes, one flight each, on the board's cross marks
  mark_1, mark_2, mark_3 at rolls +20, 0, -20 deg; Figure 5.8's drilling profile, eased for the
  last millimetres of the board (a driller's habit): EASE = ((depth before the back face, the
  most it pushes there), ...).  The push in flight when the bit breaks through accelerates the
  vehicle for the ~0.1 s the ground needs to see it and the thrust to follow, and the lunge grows
  with that push (docs/chapter5.md: at 5 N the chuck, 6 mm behind the point, knocks the board at
  ~42 N).  Easing further (1.3 N for the last 0.5 mm) took 4.5 s longer (through in 13.4 s, the
  aim is 15 s) and still let the chuck touch (14 N): the latency, not the push, sets the lunge.
  The drill turns from the approach until the tool is back at its stand-off.
* ``screw`` (hquad_screw): three screws, one flight each (a screw a flight), the screwing
  profile; once the tip says the screw is in (force_profile.screw_seated, 0.5 mm early on
  purpose) the driver goes on pushing and turning for SEAT_DWELL s, the head seats and stalls
  it (the driver's stall torque is below the seated screw's), then it stops and backs out.
* ``contact-force`` (hquad_drill, its spindle off): Figure 5.4, one flight on mark_2 level:
  light pulses to the board, then F_d in steps of 1, 3, 5 N held STEP_HOLD s each, so that the
  commanded F_d = K_z (z^t - z_d^t) can be set against the board's F/T reading.

``duration`` (s) keeps the flights that fit in it (at least one: the short versions of the
tests).  Before anything flies every
operation's touch pose is checked (ground/control/tool_reach.check_reach): a vehicle whose
tool cannot reach a mark at its roll refuses to start with the reason (:class:`ReachError`).
``drill-vision`` is ``drill`` aimed by the camera (seed 5.5; docs/vision.md).
contact-force with a duration holds 3 and 5 N only (at 1 N the F/T sensor's own 0.04 N noise is
4 % of F_d).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from params import Tree, load_gains, load_scene

from ..control.force_profile import Breakthrough, Ease, ForceProfile, ProfileParams, screw_seated
from ..control.force_profile import Phase as ForcePhase
from ..control.tool_reach import check_reach
from . import mission as M
from .mission import Operation, WorkMission
from .target import RegisteredBoard

MARK_ROLLS = (("mark_1", 20.0), ("mark_2", 0.0), ("mark_3", -20.0))    # deg
STEP_FORCES = (1.0, 3.0, 5.0)   # N, Figure 5.4's steps
STEP_HOLD = 4.0                 # s each
WORK_ALLOWANCE = {"drill": 12.0, "screwdriver": 6.0, "press": None}   # s from the approach's start to done
RELEASE = 0.5                   # s: a push that is not ended by a breakthrough ramps down (the roll's
                                # disturbance estimate follows the contact torque as it goes)
SEAT_DWELL = 0.4                # s: a 280 rpm driver turns 1.9 times, 2.5 mm of thread at 1.35 mm a turn
EASE = ((0.0015, 2.0),)         # (m before the back face, N)
SCENE = "board"
VEHICLES = {"drill": "hquad_drill", "screw": "hquad_screw", "contact-force": "hquad_drill",
            "drill-vision": "hquad_drill"}
#: drill-vision: the marks drawn up to this far from the scene file's (the ground knows only those), the
#: camera's rendered rate, and the time a flight may spend on vision (holding for a target, re-aiming)
MARK_SPREAD = 0.012   # m along u and v
CAMERA_RATE = 5.0     # Hz
VISION_ALLOWANCE = 2 * M.ALIGN_TIME + 1.0


class ReachError(ValueError):
    """The vehicle's tool cannot reach a target at its roll: the scenario does not start."""


class ForceSteps:
    """Figure 5.4's command: the profile's approach pulses until the touch, then F_d in steps (after
    ``ramp`` s at the first one), then DONE; the interface of force_profile.ForceProfile."""

    def __init__(self, params: ProfileParams, steps: tuple[tuple[float, float], ...]):
        self.p, self.steps = params, steps          # ((force N, hold s), ...)
        self.phase = ForcePhase.APPROACH
        self.t_start = self.t_touch = self.t_done = None

    def force(self, t: float, touch: bool, done: bool = False) -> float:
        if self.t_start is None:
            self.t_start = t
        if self.phase is ForcePhase.APPROACH:
            if not touch:
                p = self.p
                return p.pulse_force if (t - self.t_start) % p.pulse_period < p.pulse_on else 0.0
            self.phase, self.t_touch = ForcePhase.WORK, t
        if self.phase is ForcePhase.DONE:
            return 0.0
        elapsed = t - self.t_touch
        for force, hold in self.steps:
            if elapsed < hold:
                return force
            elapsed -= hold
        self.phase, self.t_done = ForcePhase.DONE, t
        return 0.0

    def windows(self) -> list[tuple[float, float, float]]:
        """(from, to, F) of each step, mission time (after the touch)."""
        out, t = [], self.t_touch
        for force, hold in self.steps:
            out.append((t, t + hold, force))
            t += hold
        return out


@dataclass
class WorkExperiment:
    """An Experiment (ground/experiments.py) whose cycles the chapter-5 mission flies."""
    name: str
    vehicle: str
    mission: WorkMission
    duration: float
    score_from: float
    score_to: float
    scene: str = SCENE
    with_manipulator: bool = True
    force_y: object = None
    planned_contacts: tuple = ("ground",)     # the board is touched through the tool model only
    auto_arm: bool = False                    # the mission arms each flight itself
    # from the first flight's align on, the flights land and take off again (one operation a flight):
    # a ground contact at touch-down speed from then on is one of theirs (ground/summary.py)
    landing_from: float | None = None
    notes: dict = field(default_factory=dict)
    vision: bool = False                      # guided by the ground vision process (drill-vision)

    @property
    def work(self) -> WorkMission:
        return self.mission

    def setpoint(self, t: float):
        return self.mission.state.setpoint

    def push(self, t: float, position, velocity):
        return None

    def manipulator(self, t: float) -> float:
        return self.mission.state.manipulator


def _flight_time(allowance: float) -> float:
    """Nominal sim seconds of one flight with ``allowance`` s from the approach's start to done."""
    return (M.TAKEOFF_AT + M.TAKEOFF_TIME + M.TRANSIT_TIME + M.ALIGN_TIME + allowance + M.RETRACT_TIME
            + M.RETRACT_HOLD + M.RETURN_TIME + M.LAND_TIME + M.DISARM_AFTER + M.GROUND_WAIT - M.ARM_AT)


def _checked(vehicle: Tree, board: RegisteredBoard, ops: list[Operation]) -> list[Operation]:
    if vehicle.manipulator is None or vehicle.manipulator.tool is None:
        raise ReachError(f"vehicle {vehicle.name} carries no tool: chapter 5's scenarios need hquad_drill "
                         f"or hquad_screw")
    for op in ops:
        target = board.target(op.mark, 0.0)
        if target is None:
            raise ReachError(f"the board has no mark {op.mark}")
        op.reach = check_reach(vehicle, target.frame, op.roll)
        if not op.reach.ok:
            raise ReachError(f"{vehicle.name} cannot work on {op.mark} at roll {math.degrees(op.roll):.0f} deg: "
                             f"{op.reach.reason}")
    return ops


def _experiment(name: str, vehicle: Tree, ops: list[Operation], allowance: float,
                notes: dict) -> WorkExperiment:
    gains = load_gains(vehicle.name, vehicle)
    board = RegisteredBoard(load_scene(SCENE).board)
    mission = WorkMission(vehicle, gains, board, _checked(vehicle, board, ops))
    flight = _flight_time(allowance)
    t_align = M.TAKEOFF_AT + M.TAKEOFF_TIME + M.TRANSIT_TIME     # the first flight's align hold
    return WorkExperiment(name, vehicle.name, mission, len(ops) * flight + 1.0, t_align + 0.5,
                          t_align + M.ALIGN_TIME, notes={**notes, "flight_s": flight}, landing_from=t_align)


def _profile_ops(kind: str, vehicle: Tree, duration: float | None) -> tuple[list[Operation], float]:
    tool = vehicle.manipulator.tool if vehicle.manipulator is not None else None
    gains = load_gains(vehicle.name, vehicle)
    params = ProfileParams.from_gains(gains) if gains.impedance is not None else None
    allowance = WORK_ALLOWANCE[tool.kind if tool is not None else "drill"]
    n = len(MARK_ROLLS) if duration is None else max(1, min(len(MARK_ROLLS), int(duration // _flight_time(allowance))))
    thickness = float(load_scene(SCENE).board.thickness)
    ops = []
    for mark, roll in MARK_ROLLS[:n]:
        if kind == "drill":
            done = Breakthrough(thickness)
            ops.append(Operation(mark, math.radians(roll), ForceProfile(params) if params else None, done,
                                 spindle=1.0, spindle_retract=1.0, ease=Ease(thickness, EASE)))
        else:
            length = tool.screw.length if tool is not None and tool.screw is not None else 0.0
            ops.append(Operation(mark, math.radians(roll), ForceProfile(params) if params else None,
                                 lambda z, vz, length=length: screw_seated(z, length), spindle=1.0,
                                 spindle_retract=0.0, screw_loaded=True, dwell=SEAT_DWELL, release=RELEASE))
    return ops, allowance


def drill(vehicle: Tree, duration: float | None = None) -> WorkExperiment:
    ops, allowance = _profile_ops("drill", vehicle, duration)
    return _experiment("drill", vehicle, ops, allowance, {"operation": "drill"})


def drill_vision(vehicle: Tree, duration: float | None = None) -> WorkExperiment:
    """``drill`` with the marks where the world drew them (up to MARK_SPREAD from the scene file's) and
    each hole aimed by the vision guide (ground/work/vision_guide.py, mission.py's vision steps)."""
    ops, allowance = _profile_ops("drill", vehicle, duration)
    exp = _experiment("drill-vision", vehicle, ops, allowance + VISION_ALLOWANCE,
                      {"operation": "drill", "mark_spread_m": MARK_SPREAD, "camera_rate_hz": CAMERA_RATE})
    exp.vision = True
    return exp


def screw(vehicle: Tree, duration: float | None = None) -> WorkExperiment:
    ops, allowance = _profile_ops("screw", vehicle, duration)
    return _experiment("screw", vehicle, ops, allowance, {"operation": "screw"})


def contact_force(vehicle: Tree, duration: float | None = None) -> WorkExperiment:
    gains = load_gains(vehicle.name, vehicle)
    if gains.impedance is None:
        raise ReachError(f"the gains of {vehicle.name} have no impedance section")
    forces = STEP_FORCES if duration is None else STEP_FORCES[1:]
    hold = STEP_HOLD if duration is None else 3.0
    steps = tuple((f, hold) for f in forces)
    profile = ForceSteps(ProfileParams.from_gains(gains), steps)
    op = Operation("mark_2", 0.0, profile, lambda z, vz: False, release=RELEASE)
    allowance = 4.0 + hold * len(steps) + RELEASE
    return _experiment("contact-force", vehicle, [op], allowance,
                       {"operation": "press", "steps_N": [f for f, _ in steps], "step_hold_s": hold})


WORK_EXPERIMENTS = {"contact-force": contact_force, "drill": drill, "screw": screw, "drill-vision": drill_vision}


def default_vehicle(scenario: str) -> str | None:
    """The vehicle file a chapter-5 scenario flies (None: not one of them)."""
    return VEHICLES.get(scenario)
