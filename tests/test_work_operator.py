"""The operator's chapter-5 mode (ground/work/operator.py) on its own: targets refused with their reasons, the
align, the law engaged with the ARC's estimate, the operator's push as F_d, the retreat, the stop on disarm.

The guidance and the tool are the ground's own; the vehicle is held exactly where the mode asks (the
pose is fed back; in contact it stays where it touched), so the test sees the mode's decisions, not a plant's."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

import params
from firmware.frames import quat_from_rot, rot_be
from ground.guidance import Guidance, Phase
from ground.tool import Tool
from ground.work.mission import RETRACT_TIME, STANDOFF
from ground.work.operator import OperatorWork, Stage, operator_work
from ground.work.target import RegisteredBoard

V = params.load_vehicle("hquad_drill")
G = params.load_gains("hquad_drill")
BOARD = params.load_scene("board")
DT = 1.0 / 120.0


class Rig:
    def __init__(self):
        z0 = params.standing_height(V)
        self.g = Guidance(z0)
        self.tool = Tool(V.manipulator, z0, force_max=float(V.manipulator.tool.force_max))
        self.work = OperatorWork(V, G, RegisteredBoard(BOARD.board), self.g, self.tool)
        mass = params.flown_mass(V, True)
        self.loop = SimpleNamespace(arc=SimpleNamespace(theta_hat=np.array([1.0 / mass, 0.01, 0.0, -0.02])),
                                    vel=np.zeros(3), hold_disturbance=lambda mass: None)
        self.link = SimpleNamespace(view=SimpleNamespace(armed=True))
        self.t = 0.0
        self.position = np.array([0.0, 0.3, z0])
        self.g.reset(self.position, 0.0)

    def fly_to(self, z: float) -> None:
        assert self.g.takeoff(z - self.g.z_ground)[0]
        for _ in range(int(8.0 / DT)):
            self.step()
        assert self.g.phase == Phase.HOLD

    def step(self):
        sp = self.g.step(self.t, self.position, 0.0)
        pose = {"position": self.position, "quat": quat_from_rot(rot_be(self.g.roll, 0.0, self.g.yaw))}
        st = self.work.update(self.t, pose, self.loop, self.link)
        if st.thrust is None:                  # the position loop flies the guidance's reference
            self.position = sp.pos.copy()       # (in contact the board holds the tool where it touched)
        self.tool.step(self.t)
        self.t += DT
        return st


def test_targets_are_refused_with_their_reasons_and_nothing_changes():
    rig = Rig()
    assert rig.work.set_target(0.0, 0.0, 0.0) == (False, "Target denied: on_ground, not flying")
    assert rig.work.set_target(0.5, 0.0, 0.0)[1] == "Target denied: (500, 0) mm is off the board"
    assert rig.work.set_target(0.0, 0.285, 0.0)[1].endswith("off the board")      # within 30 mm of the edge
    assert rig.work.set_target(0.0, 0.0, math.radians(70))[1] == "Target denied: roll 70 deg beyond 60 deg"
    assert rig.work.set_target(math.nan, 0.0, 0.0)[1].endswith("is not a number")
    assert rig.work.stage == Stage.IDLE and rig.tool.angle_target == V.manipulator.stow and rig.g.roll_target == 0.0


def test_a_target_flies_to_the_align_pose_then_the_operators_push_is_the_laws_f_d():
    rig = Rig()
    rig.fly_to(1.0)
    roll = math.radians(15.0)
    assert rig.work.set_target(0.15, 0.0, roll) == (True, "")                        # mark_3
    assert rig.work.stage == Stage.ALIGN and rig.tool.angle_target == pytest.approx(math.pi / 2 - roll)
    for _ in range(int(12.0 / DT)):
        rig.step()
        if rig.work.stage == Stage.CONTACT:
            break
    assert rig.work.stage == Stage.CONTACT
    law = rig.work.law
    assert law.mass == pytest.approx(params.flown_mass(V, True))                  # the ARC's, held
    tip = law.tip_in_target(rig.position, rot_be(roll, 0.0, law.yaw))
    np.testing.assert_allclose(tip, [0.0, 0.0, STANDOFF], atol=0.006)             # the tip on the mark's normal
    assert rig.work.set_force(9.0) == (False, "Tool force 9.0 N beyond the tool's 8 N")
    assert rig.work.set_force(4.0) == (True, "")
    forces = [rig.step().step.force_law for _ in range(int(3.0 / DT))]
    assert forces[-1] == pytest.approx(4.0, abs=1e-9)                           # K_z (z - z_d) = the ramped push
    assert rig.tool.force == pytest.approx(4.0)
    assert rig.work.set_target(0.0, 0.0, 0.0)[1] == "Target denied: in contact (clear the target first)"
    rig.work.clear()
    assert rig.work.stage == Stage.RETREAT and rig.tool.force == 0.0
    for _ in range(int((RETRACT_TIME + 0.1) / DT)):
        rig.step()
    assert rig.work.stage == Stage.IDLE and rig.g.phase == Phase.HOLD
    np.testing.assert_allclose(rig.g.p, law.body_for_tip(np.array([0.0, 0.0, STANDOFF])), atol=1e-6)


def test_disarm_or_landing_stops_the_work_at_once():
    rig = Rig()
    rig.fly_to(1.0)
    assert rig.work.set_target(0.0, 0.0, 0.0)[0]
    rig.step()
    assert rig.tool.set_spindle(1.0, True, True)[0] and rig.step().spindle == 1.0
    rig.link.view.armed = False
    st = rig.step()
    assert rig.work.stage == Stage.IDLE and st.thrust is None and st.spindle == 0.0 and rig.tool.spindle == 0.0


def test_only_a_tool_vehicle_over_a_board_takes_work_targets():
    assert operator_work(V, G, BOARD) is not None
    assert operator_work(params.load_vehicle("hquad"), params.load_gains("hquad"), BOARD) is None
    assert operator_work(V, G, params.load_scene("open")) is None
