"""The scripted chapter-5 flights (seed 5.6.2): one operation a flight, on a cross mark of the board.

Each flight, on the ground loop's clock (the mocap capture times)::

    GROUND    at rest, disarmed; arm at ARM_AT, take off at TAKEOFF_AT (from the flight's start)
    TAKEOFF   minimum-jerk climb to the work height                          position ARC
    TRANSIT   to the align pose: the tip STANDOFF in front of the mark on its normal, the
              operation's roll phi_d, the heading psi_d (target_frame.heading); the arm swings
              from its stow angle to q = tool_angle_level(phi_d, eps, side) (5.3.1)        ARC
    ALIGN     hold there (the ARC's mass and disturbance estimates settle)             ARC
    APPROACH  selective impedance (ground/work/contact.py) with the estimate frozen; the force
              profile's light pulses drive the tip to the surface (Figure 5.8); spindle on
    WORK      from the touch: the profile's ramp and strong push until the tip says done
              (drilled through, screw seated) or its time is up                  impedance
    RETRACT   the push released; z_d^t back to STANDOFF (minimum jerk); the drill keeps
              turning, the screwdriver stops                                     impedance
    RETURN    to the landing point behind the align pose, level, the arm stowed         ARC
    LAND      minimum-jerk descent; disarm once on the ground; the next flight starts after
              GROUND_WAIT (a screwdriver gets its next screw meanwhile: sitl/work_cell.py)

The target comes from a :class:`~ground.work.target.TargetSource` (the registered board),
read every cycle until the approach starts and frozen from then to the end of the retreat.
With a vision ``guide`` (ground/work/vision_guide.py) the source only gives each mark's rough
place, where the flight aligns first; at the end of the align the mission takes the guide's
target: none yet, it holds the align pose up to VISION_WAIT s more, then aborts the flight
(RETURN, no contact); one more than REAIM_TOL from the aimed one, it re-aims and holds the new
align pose (at most MAX_REAIMS times); else it approaches the vision target.  From then to the
touch the guide must go on seeing the mark there (within APPROACH_DRIFT): VISION_GRACE s
without it and the approach retreats.  It never drills on a stale, lost or moved target.  Every phase change is an event text ("mark_1 WORK (touch) at 12.34 s")
for the ground's event topic; :meth:`WorkMission.record` is the cycle's ``ground/work``
sample.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from firmware.frames import rot_from_quat
from params import standing_height

from ..control.force_profile import Phase as ForcePhase
from ..control.force_profile import touching
from ..control.target_frame import feed_elevation, tool_angle_level
from ..control.tool_reach import Reach, check_reach
from ..trajectories import Pose, Setpoint, _min_jerk, take_off, land, waypoints
from .contact import ContactLaw, ContactStep
from .target import Target, TargetSource

ARM_AT = 0.3          # s after a flight's start
TAKEOFF_AT = 0.8
TAKEOFF_TIME = 3.0
TRANSIT_TIME = 3.0
ALIGN_TIME = 2.5
APPROACH_MAX = 12.0   # s of pulses without a touch: give up, retreat
RETRACT_TIME = 2.0
RETRACT_HOLD = 0.5
RETURN_TIME = 3.0
LAND_TIME = 3.0
DISARM_AFTER = 1.0    # s on the ground after the descent
GROUND_WAIT = 1.5     # s disarmed before the next flight arms
STANDOFF = 0.05       # m: z^t of the tip at the align pose and after the retreat
BEHIND = 0.25         # m: the take-off / landing point behind the align pose, along Z^t
VISION_WAIT = 4.0     # s the align is held past its time for a vision target, then the flight is aborted
REAIM_TOL = 1e-3      # m: a vision target this far from the aimed one re-aims the align (another hold)
MAX_REAIMS = 3
VISION_GRACE = 0.3    # s without a good vision target in the approach before the touch: retreat
APPROACH_DRIFT = 3e-3  # m: the vision target moving this far from the frozen one in the approach: retreat


class Phase(enum.IntEnum):
    GROUND = 0
    TAKEOFF = 1
    TRANSIT = 2
    ALIGN = 3
    APPROACH = 4
    WORK = 5
    RETRACT = 6
    RETURN = 7
    LAND = 8
    FINISHED = 9


IMPEDANCE_PHASES = (Phase.APPROACH, Phase.WORK, Phase.RETRACT)


@dataclass
class Operation:
    """One flight's work: the mark, the roll to do it at, the spindle, the force command and when it is done.

    ``profile``: an object with ``force(t, touch, done) -> N``, ``phase`` (a force_profile.Phase)
    and ``t_touch`` (Figure 5.8's ForceProfile, or the contact-force test's steps); ``done(z^t,
    z^t')`` says from the tip when the work is finished (drilled_through, screw_seated)."""
    mark: str
    roll: float
    profile: object
    done: Callable[[float, float], bool]
    spindle: float = 0.0
    spindle_retract: float = 0.0
    screw_loaded: bool = False
    reach: Reach | None = None
    ease: Callable[[float], float] | None = None    # z^t of the tip -> the most it may push (N; force_profile.Ease)
    dwell: float = 0.0         # s the work goes on once the tip says done (a screw's last turn, seating)
    release: float = 0.0       # s over which the push ramps down once done (0: at once, as at a breakthrough)


@dataclass
class Flight:
    """The fixed points of one flight, worked out when it starts (in {e})."""
    op: Operation
    target: Target
    law: ContactLaw
    start: np.ndarray          # take-off point (body origin on the ground)
    align: np.ndarray          # body origin at the align pose
    home: np.ndarray           # landing point
    yaw: float
    arm: float                 # q, rad


@dataclass
class MissionState:
    """What the cycle produced (read by the flight loop and the log)."""
    setpoint: Setpoint | None = None
    thrust: np.ndarray | None = None          # F_p^e of the impedance law, None: the position ARC flies
    manipulator: float = 0.0
    spindle: float = 0.0
    force: float = 0.0                        # F_d commanded (N)
    step: ContactStep | None = None
    tip: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    touch: bool = False


class WorkMission:
    """Flights over ``operations`` (one each) of ``vehicle`` with ``gains`` on targets from ``source``."""

    def __init__(self, vehicle, gains, source: TargetSource, operations: list[Operation]):
        self.v, self.gains, self.source = vehicle, gains, source
        self.ops = operations
        self.m = vehicle.manipulator
        self.z_stand = standing_height(vehicle)
        self.touch_tol = float(gains.impedance.touch_tolerance)
        self.k = 0                       # the flight under way
        self.phase = Phase.GROUND
        self.t_phase = 0.0               # mission time the phase began
        self.t_flight = 0.0
        self.flight: Flight | None = None
        self.state = MissionState()
        self.events: list[str] = []
        self._traj = None
        self._armed_requested = False
        self._retreat = None             # (z from, z to) of the retract
        self._done_seen: float | None = None   # when the tip first said the work is done
        self._release: tuple[float, float] | None = None   # (t, F) the push began ramping down
        self._last_force = 0.0
        self.guide = None                # vision (ground/work/vision_guide.py); None: the source's target
        self._t_ns = 0                   # the cycle's mocap capture time (the guide's clock)
        self._reaims = 0
        self._unseen_since: float | None = None
        self.flight = self._plan(0, None)
        self.state.setpoint = self._ground_setpoint()
        self.state.manipulator = self.m.stow

    # ------------------------------------------------------------------ planning
    def _plan(self, k: int, t: float | None, start=None, target: Target | None = None) -> Flight:
        op = self.ops[k]
        target = target or self.source.target(op.mark, t or 0.0)
        if target is None:
            raise ValueError(f"target {op.mark} is not known to {type(self.source).__name__}")
        reach = op.reach or check_reach(self.v, target.frame, op.roll)
        if not reach.ok:
            raise ValueError(f"{op.mark} at roll {math.degrees(op.roll):.0f} deg: {reach.reason}")
        q = tool_angle_level(op.roll, feed_elevation(target.frame), reach.side)
        law = ContactLaw(self.v, self.gains, target, op.roll, reach.yaw, q, screw_loaded=op.screw_loaded)
        align = law.body_for_tip(np.array([0.0, 0.0, STANDOFF]))
        home = align + BEHIND * _horizontal(target.frame.normal)
        home[2] = self.z_stand
        if start is None:
            start = home if self.flight is None or k == 0 else self.flight.home.copy()
        return Flight(op, target, law, start, align, home, reach.yaw, q)

    @property
    def start_position(self) -> np.ndarray:
        """The first flight's take-off point (where SITL places the vehicle)."""
        return self.flight.start

    # ------------------------------------------------------------------ per cycle
    def update(self, t: float, pose: dict, loop, link) -> MissionState:
        """Advance to the mocap sample (t, pose); ``loop`` the position loop (its ARC's estimate is
        taken at the approach), ``link`` the vehicle link (arm, disarm)."""
        position = np.asarray(pose["position"], dtype=float)
        self._t_ns = int(pose.get("t_ns", 0))
        rot = rot_from_quat(np.asarray(pose["quat"], dtype=float))
        st = MissionState(manipulator=self._arm(t), tip=self.flight.law.tip_in_target(position, rot))
        self.flight.law.lever(t, rot)       # its low-pass runs before the law engages
        st.touch = bool(np.isfinite(st.tip[2]) and touching(float(st.tip[2]), self.touch_tol))
        self._advance(t, position, rot, loop, link, st)
        self.state = st
        return st

    def _advance(self, t, position, rot, loop, link, st: MissionState) -> None:
        f, p = self.flight, self.phase
        dt = t - self.t_phase
        if p in (Phase.GROUND, Phase.FINISHED):
            st.setpoint = self._ground_setpoint()
            if p == Phase.FINISHED:
                return
            if not self._armed_requested and t - self.t_flight >= ARM_AT:
                link.arm()
                self._armed_requested = True
            if t - self.t_flight >= TAKEOFF_AT:
                self._traj = take_off(f.start[0], f.start[1], self.z_stand, f.align[2], TAKEOFF_TIME)
                self._enter(Phase.TAKEOFF, t)
                st.setpoint = self._traj.sample(0.0)
            return
        if p in (Phase.TAKEOFF, Phase.TRANSIT, Phase.ALIGN, Phase.RETURN, Phase.LAND):
            st.setpoint = self._traj.sample(dt)
            if dt < self._traj.duration:
                return
            if p == Phase.TAKEOFF:
                self._traj = waypoints(Pose(f.start[0], f.start[1], f.align[2], 0.0, 0.0),
                                       [(Pose(*f.align, f.op.roll, f.yaw), TRANSIT_TIME)])
                self._enter(Phase.TRANSIT, t)
            elif p == Phase.TRANSIT:
                hold = Pose(*f.align, f.op.roll, f.yaw)
                self._traj = waypoints(hold, [(hold, ALIGN_TIME)])
                self._enter(Phase.ALIGN, t)
                self._refresh_target(t)
            elif p == Phase.ALIGN:
                if self.guide is not None and not self._guided(t):
                    return
                f = self.flight
                f.law.engage(loop.arc.theta_hat, rot, STANDOFF, loop)
                self._enter(Phase.APPROACH, t, f"(mass {f.law.mass:.3f} kg, F_Delta "
                                               f"{np.round(f.law.f_delta_e, 3).tolist()} N)")
                self._contact(t, position, rot, st)
                return
            elif p == Phase.RETURN:
                self._traj = land(f.home[0], f.home[1], f.align[2], self.z_stand, LAND_TIME, yaw=f.yaw)
                self._enter(Phase.LAND, t)
            elif p == Phase.LAND:
                if dt >= self._traj.duration + DISARM_AFTER:
                    link.disarm()
                    self._next_flight(t)
            return
        if p in IMPEDANCE_PHASES:
            self._contact(t, position, rot, st)

    def _contact(self, t, position, rot, st: MissionState) -> None:
        f, op = self.flight, self.flight.op
        prof = op.profile
        if self.phase in (Phase.APPROACH, Phase.WORK):
            tip_z, tip_vz = (float(x) for x in (f.law.velocity.x[2], f.law.velocity.v[2])) \
                if f.law.velocity.x is not None else (STANDOFF, 0.0)
            if self._done_seen is None and self.phase == Phase.WORK and op.done(tip_z, tip_vz):
                self._done_seen = t
            done = self._done_seen is not None and t - self._done_seen >= op.dwell
            force = prof.force(t, st.touch, done)
            if op.ease is not None:
                force = min(force, op.ease(tip_z))
            if self.phase == Phase.APPROACH and prof.phase is not ForcePhase.APPROACH:
                self._enter(Phase.WORK, t, "(touch)")
            elif self.phase == Phase.APPROACH and t - self.t_phase > APPROACH_MAX:
                self._start_retreat(t, tip_z, "(no contact)")
                force = 0.0
            elif self.phase == Phase.APPROACH and self._unseen(t):
                self._start_retreat(t, tip_z, "(vision lost before the touch)")
                force = 0.0
            if prof.phase is ForcePhase.DONE and self.phase == Phase.WORK:
                if self._release is None:
                    self._release = (t, self._last_force)
                t0, f0 = self._release
                force = f0 * max(0.0, 1.0 - (t - t0) / op.release) if op.release > 0.0 else 0.0
                if force <= 0.0:
                    self._start_retreat(t, tip_z, "(done)" if done else "(time up)")
            self._last_force = force
        if self.phase == Phase.RETRACT:
            dt = t - self.t_phase
            if dt >= RETRACT_TIME + RETRACT_HOLD:
                self._traj = waypoints(Pose(*f.law.body_for_tip(np.array([0.0, 0.0, STANDOFF])), op.roll, f.yaw),
                                       [(Pose(f.home[0], f.home[1], f.align[2], 0.0, f.yaw), RETURN_TIME)])
                self._enter(Phase.RETURN, t)
                st.setpoint = self._traj.sample(0.0)
                return
            z0, z1 = self._retreat
            b, b1, b2 = _min_jerk(dt, RETRACT_TIME)
            step = f.law.step(t, position, rot, 0.0, retreat=(z0 + b * (z1 - z0), b1 * (z1 - z0), b2 * (z1 - z0)))
            st.spindle = op.spindle_retract
            st.force = 0.0
        else:
            step = f.law.step(t, position, rot, force)
            st.spindle = op.spindle
            st.force = force
        st.step, st.thrust = step, step.mu
        st.setpoint = Setpoint(pos=step.body_d, vel=np.zeros(3), acc=np.zeros(3),
                               roll=np.array([op.roll, 0.0, 0.0]), yaw=np.array([f.yaw, 0.0, 0.0]))

    def _guided(self, t: float) -> bool:
        """At the align's end with a vision guide: True to approach the (re-planned) vision target now;
        False while holding for one, re-aiming at it, or after aborting the flight (module docstring)."""
        f = self.flight
        found, why = self.guide.target(f.op.mark, self._t_ns)
        if found is None:
            if t - self.t_phase > ALIGN_TIME + VISION_WAIT:
                self._abort(t, f"(no vision target: {why})")
            return False
        moved = float(np.linalg.norm(found.frame.origin - f.target.frame.origin))
        if moved > REAIM_TOL:
            if self._reaims >= MAX_REAIMS:
                self._abort(t, f"(the vision target still moves {moved * 1000:.1f} mm after {MAX_REAIMS} re-aims)")
                return False
            self._reaims += 1
            self.flight = self._plan(self.k, t, start=f.start, target=found)
            new = self.flight
            new.law.carry_lever(f.law)
            self._traj = waypoints(Pose(*f.align, f.op.roll, f.yaw), [(Pose(*new.align, new.op.roll, new.yaw), ALIGN_TIME)])
            self._enter(Phase.ALIGN, t, f"(re-aimed by vision: {moved * 1000:.1f} mm)")
            return False
        self.flight = self._plan(self.k, t, start=f.start, target=found)
        self.flight.law.carry_lever(f.law)
        self.events.append(f"{f.op.mark} vision target {np.round(found.frame.origin * 1000, 2).tolist()} mm "
                           f"(sigma {found.sigma * 1000:.2f} mm)")
        return True

    def _unseen(self, t: float) -> bool:
        """In the approach with a vision guide: the mark not seen at the frozen target for VISION_GRACE s."""
        if self.guide is None:
            return False
        found, _ = self.guide.target(self.flight.op.mark, self._t_ns)
        if found is not None and np.linalg.norm(found.frame.origin - self.flight.target.frame.origin) <= APPROACH_DRIFT:
            self._unseen_since = None
            return False
        if self._unseen_since is None:
            self._unseen_since = t
        return t - self._unseen_since > VISION_GRACE

    def _abort(self, t: float, why: str) -> None:
        """From the align pose straight to the landing point: no contact."""
        f = self.flight
        self._traj = waypoints(Pose(*f.align, f.op.roll, f.yaw), [(Pose(f.home[0], f.home[1], f.align[2], 0.0, f.yaw),
                                                                    RETURN_TIME)])
        self._enter(Phase.RETURN, t, why)

    def _start_retreat(self, t: float, tip_z: float, why: str) -> None:
        self._retreat = (tip_z, STANDOFF)
        self._enter(Phase.RETRACT, t, why)

    def _refresh_target(self, t: float) -> None:
        """A moving source (vision) may know the target better by the align: re-aim the operation at it."""
        old = self.flight
        found = self.source.target(old.op.mark, t)
        if found is None or (np.allclose(found.frame.origin, old.target.frame.origin, atol=1e-6)
                             and np.allclose(found.frame.rot_te, old.target.frame.rot_te, atol=1e-9)):
            return
        self.flight = self._plan(self.k, t, start=old.start)
        new = self.flight
        self._traj = waypoints(Pose(*old.align, old.op.roll, old.yaw),
                               [(Pose(*new.align, new.op.roll, new.yaw), ALIGN_TIME)])

    def _next_flight(self, t: float) -> None:
        if self.k + 1 >= len(self.ops):
            self._enter(Phase.FINISHED, t)
            return
        self.k += 1
        self._done_seen = self._release = self._unseen_since = None
        self._reaims = 0
        self.flight = self._plan(self.k, t)
        self.t_flight = t + GROUND_WAIT - ARM_AT
        self._armed_requested = False
        self._enter(Phase.GROUND, t)

    def _enter(self, phase: Phase, t: float, why: str = "") -> None:
        self.phase, self.t_phase = phase, t
        self.events.append(f"{self.flight.op.mark} {phase.name}{(' ' + why) if why else ''}")

    # ------------------------------------------------------------------ references
    def _ground_setpoint(self) -> Setpoint:
        p = self.flight.start if self.phase != Phase.FINISHED else self.flight.home
        return Setpoint(pos=np.array([p[0], p[1], self.z_stand]), vel=np.zeros(3), acc=np.zeros(3),
                        roll=np.zeros(3), yaw=np.zeros(3))

    def _arm(self, t: float) -> float:
        f, p = self.flight, self.phase
        stow = self.m.stow
        if f is None or p in (Phase.GROUND, Phase.TAKEOFF, Phase.LAND, Phase.FINISHED):
            return stow
        b = _min_jerk(t - self.t_phase, TRANSIT_TIME if p == Phase.TRANSIT else RETURN_TIME)[0]
        if p == Phase.TRANSIT:
            return stow + b * (f.arm - stow)
        if p == Phase.RETURN:
            return f.arm + b * (stow - f.arm)
        return f.arm

    def record(self, t_ns: int, spindle_us: float) -> dict:
        """The cycle's ``ground/work`` sample (ground/topics.py WORK); ``spindle_us`` the firmware's
        reported spindle pulse (SERVO_OUTPUT_RAW servo8), turned back into its command."""
        st, f = self.state, self.flight
        step = st.step
        nan3 = np.full(3, np.nan)
        fw = spindle_command(self.m.tool.driver, spindle_us)
        return {"t_ns": t_ns, "flight": self.k, "phase": int(self.phase), "law": int(step is not None),
                "touch": int(st.touch), "tip_t": step.tip if step else st.tip,
                "tip_vel_t": step.tip_vel if step else nan3, "tip_d_t": step.tip_d if step else nan3,
                "force_cmd": st.force, "force_law": step.force_law if step else math.nan,
                "thrust_t": step.thrust_t if step else nan3, "spindle_cmd": st.spindle, "spindle_fw": fw,
                "manipulator": st.manipulator, "roll_d": f.op.roll, "yaw_d": f.yaw,
                "mass": f.law.mass if f.law.mass is not None else math.nan, "f_delta_e": f.law.f_delta_e}

    def take_events(self) -> list[str]:
        out, self.events = self.events, []
        return out


def spindle_command(driver, pulse_us: float) -> float:
    """The spindle command (-1..1) a pulse of the tool's driver means (NaN: no pulse reported)."""
    if not pulse_us > 0:
        return math.nan
    neutral = driver.pwm_neutral * 1e6
    if pulse_us >= neutral:
        return (pulse_us - neutral) / (driver.pwm_forward * 1e6 - neutral)
    return (pulse_us - neutral) / (neutral - driver.pwm_reverse * 1e6)


def _horizontal(v) -> np.ndarray:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else h
