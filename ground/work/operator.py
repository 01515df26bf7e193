"""The operator's chapter-5 mode (scenario ``idle``, a tool vehicle): a target on the board, then the push by hand.

The human-guided semi-automated drilling of seed 5.6.2: the operator names a target (the
GCS endpoint's MAV_CMD_ARCFLIGHT_WORK_TARGET, ``arcflight work``), the vehicle flies to its
align pose and holds it (the guidance's reposition, the position ARC), then the
operator's force command -- the tool channel's actuator 2 (DO_SET_ACTUATOR from the CLI, the
gamepad or MAVSDK's set_actuator) ramped by ground/tool.py -- is F_d of the selective
impedance law (ground/work/contact.py), and actuator 3 turns the spindle::

    IDLE --target (on the board, reachable at the roll, flying)--> ALIGN
    ALIGN --at the align pose, still, for SETTLE s--> CONTACT (law engaged, the ARC's estimate held)
    CONTACT --target cleared, land, hold--> RETREAT (z_d^t back to the stand-off) --> IDLE
    any --disarmed, killed, landing--> IDLE at once (the push and the spindle stop)

A target is refused, with the reason for the COMMAND_ACK and STATUSTEXT, when it is off the
board (or too near its edge), when the tool cannot reach it at the roll (check_reach), or
when the vehicle is not flying; nothing then moves.
"""
from __future__ import annotations

import enum
import math

import numpy as np

from firmware.frames import rot_from_quat

from ..control.target_frame import feed_elevation, tool_angle_level
from ..control.tool_reach import check_reach
from ..guidance import Phase as GuidancePhase
from ..trajectories import Setpoint, _min_jerk
from .contact import ContactLaw
from .mission import RETRACT_TIME, STANDOFF, MissionState, Phase, spindle_command
from .target import RegisteredBoard

SETTLE = 1.0          # s at the align pose before the law engages
AT_POSE = 0.005       # m
STILL = 0.02          # m/s
ARM_AT_ANGLE = 0.02   # rad


class Stage(enum.IntEnum):
    IDLE = 0
    ALIGN = 1
    CONTACT = 2
    RETREAT = 3


#: the stage as ground/work's ``phase`` (the scripted mission's numbers: the scoring and figures read them)
LOGGED_PHASE = {Stage.IDLE: Phase.GROUND, Stage.ALIGN: Phase.ALIGN, Stage.CONTACT: Phase.WORK,
                Stage.RETREAT: Phase.RETRACT}


class OperatorWork:
    def __init__(self, vehicle, gains, board: RegisteredBoard, guidance, tool):
        self.v, self.gains, self.board = vehicle, gains, board
        self.g, self.tool = guidance, tool
        self.stage = Stage.IDLE
        self.law: ContactLaw | None = None
        self.align: np.ndarray | None = None
        self.state = MissionState()
        self.events: list[str] = []
        self._since: float | None = None
        self._t_stage = 0.0
        self.now = 0.0                   # the last cycle's time (commands arrive between cycles)
        self._retreat: tuple[float, float] | None = None

    @property
    def engaged(self) -> bool:
        """The operator's force goes to the impedance law (a target is set), not to ground/tool.py's push."""
        return self.stage != Stage.IDLE

    # ------------------------------------------------------------------ commands (GCS endpoint)
    def set_target(self, u: float, v: float, roll: float) -> tuple[bool, str]:
        """Work at face coordinates (u, v) m of the board at roll (rad)."""
        target, reason = self.board.point(u, v)
        if target is None:
            return False, f"Target denied: {reason}"
        reach = check_reach(self.v, target.frame, roll)
        if not reach.ok:
            return False, f"Target denied: {reach.reason}"
        if self.g.phase not in (GuidancePhase.TAKEOFF, GuidancePhase.HOLD, GuidancePhase.OFFBOARD):
            return False, f"Target denied: {self.g.phase.value}, not flying"
        if self.stage in (Stage.CONTACT, Stage.RETREAT):
            return False, "Target denied: in contact (clear the target first)"
        q = tool_angle_level(roll, feed_elevation(target.frame), reach.side)
        ok, why = self.tool.set_angle(q, True)
        if not ok:
            return False, f"Target denied: {why}"
        ok, why = self.g.set_roll(roll)
        if not ok:
            return False, f"Target denied: {why}"
        self.law = ContactLaw(self.v, self.gains, target, roll, reach.yaw, q,
                              screw_loaded=self.v.manipulator.tool.screw is not None)
        self.align = self.law.body_for_tip(np.array([0.0, 0.0, STANDOFF]))
        ok, why = self.g.move_to(self.align, reach.yaw)
        if not ok:
            return False, f"Target denied: {why}"
        self._enter(Stage.ALIGN, self.now, f"target {target.name}: aligning")
        return True, ""

    def clear(self) -> tuple[bool, str]:
        """Back off the surface (or stop aligning); the guidance then holds where the tip is clear."""
        if self.stage == Stage.CONTACT:
            self.tool.stop()
            z = float(self.law.velocity.x[2]) if self.law.velocity.x is not None else STANDOFF
            self._retreat = (z, STANDOFF)
            self._enter(Stage.RETREAT, self.now, "retreating")
        elif self.stage == Stage.ALIGN:
            self.g.hold()
            self._enter(Stage.IDLE, self.now, "target cleared")
        return True, ""

    def set_force(self, force: float) -> tuple[bool, str]:
        """The operator's push F_d (N) once a target is set (the arm is pointed at it, the tool's limit)."""
        limit = float(self.v.manipulator.tool.force_max)
        if not (math.isfinite(force) and 0.0 <= force <= min(limit, self.tool.force_max)):
            return False, f"Tool force {force:.1f} N beyond the tool's {min(limit, self.tool.force_max):g} N"
        self.tool.force_target = float(force)
        return True, ""

    # ------------------------------------------------------------------ per cycle
    def update(self, t: float, pose: dict, loop, link) -> MissionState:
        self.now = t
        st = MissionState(manipulator=self.tool.angle, spindle=self.tool.spindle if link.view.armed else 0.0)
        if not link.view.armed or self.g.phase in (GuidancePhase.ON_GROUND, GuidancePhase.LAND):
            if self.stage != Stage.IDLE:
                self._enter(Stage.IDLE, t, "work stopped: not flying")
            self.tool.stop()
            st.spindle = 0.0
            self.state = st
            return st
        if self.stage == Stage.IDLE:
            self.state = st
            return st
        position = np.asarray(pose["position"], dtype=float)
        rot = rot_from_quat(np.asarray(pose["quat"], dtype=float))
        law = self.law
        law.lever(t, rot)
        st.tip = law.tip_in_target(position, rot)
        if self.stage == Stage.ALIGN:
            near = np.linalg.norm(position - self.align) < AT_POSE and np.linalg.norm(loop.vel) < STILL \
                and abs(self.tool.angle - law.arm_angle) < ARM_AT_ANGLE and abs(self.g.roll - law.roll) < 1e-3
            self._since = (self._since if self._since is not None else t) if near else None
            if self._since is not None and t - self._since >= SETTLE:
                law.engage(loop.arc.theta_hat, rot, STANDOFF, loop)
                self._enter(Stage.CONTACT, t, "aligned: the push is the operator's")
        if self.stage == Stage.CONTACT:
            st.force = self.tool.force
            step = law.step(t, position, rot, st.force)
        elif self.stage == Stage.RETREAT:
            dt = t - self._t_stage
            z0, z1 = self._retreat
            b, b1, b2 = _min_jerk(dt, RETRACT_TIME)
            step = law.step(t, position, rot, 0.0, retreat=(z0 + b * (z1 - z0), b1 * (z1 - z0), b2 * (z1 - z0)))
            if dt >= RETRACT_TIME:
                self.g.reset(step.body_d, law.yaw)   # the guidance takes over where the tip is clear
                self.g.hold()
                self._enter(Stage.IDLE, t, "clear of the surface")
        else:
            self.state = st
            return st
        st.step, st.thrust = step, step.mu
        st.setpoint = Setpoint(pos=step.body_d, vel=np.zeros(3), acc=np.zeros(3),
                               roll=np.array([law.roll, 0.0, 0.0]), yaw=np.array([law.yaw, 0.0, 0.0]))
        st.touch = step.tip[2] <= float(self.gains.impedance.touch_tolerance)
        self.state = st
        return st

    def _enter(self, stage: Stage, t: float, why: str) -> None:
        self.stage, self._t_stage = stage, t
        self._since = None
        self.events.append(f"work: {why}")

    def take_events(self) -> list[str]:
        out, self.events = self.events, []
        return out

    def record(self, t_ns: int, spindle_us: float) -> dict:
        """The cycle's ``ground/work`` sample (as the scripted mission's; flight 0, phase the stage)."""
        nan3 = np.full(3, np.nan)
        st, law, step = self.state, self.law, self.state.step
        return {"t_ns": t_ns, "flight": 0, "phase": int(LOGGED_PHASE[self.stage]), "law": int(step is not None),
                "touch": int(st.touch), "tip_t": step.tip if step else st.tip,
                "tip_vel_t": step.tip_vel if step else nan3, "tip_d_t": step.tip_d if step else nan3,
                "force_cmd": st.force, "force_law": step.force_law if step else math.nan,
                "thrust_t": step.thrust_t if step else nan3, "spindle_cmd": st.spindle,
                "spindle_fw": spindle_command(self.v.manipulator.tool.driver, spindle_us),
                "manipulator": st.manipulator, "roll_d": law.roll if law else math.nan,
                "yaw_d": law.yaw if law else math.nan,
                "mass": law.mass if law is not None and law.mass is not None else math.nan,
                "f_delta_e": law.f_delta_e if law else nan3}


def operator_work(vehicle, gains, scene):
    """The builder Interactive takes (``work(guidance, tool)``) for a tool vehicle over the scene's board;
    None when there is no tool, no impedance gains or no board to work on."""
    m = vehicle.get("manipulator")
    if (m is None or m.get("tool") is None or gains.get("impedance") is None or scene is None
            or scene.get("board") is None):
        return None
    board = RegisteredBoard(scene.board)
    return lambda guidance, tool: OperatorWork(vehicle, gains, board, guidance, tool)
