"""The chapter-5 mission guided by vision, without the programs: the vision guide's checks on
``vision/target`` (fresh, tracked, this mark, certain), and the mission's answers to it -- hold, re-aim,
approach the vision target, abort without contact when there is none, retreat when it is lost
before the touch.  The vehicle is kinematic here: it follows its setpoint through a first-order lag."""
from __future__ import annotations

import numpy as np
import pytest

from firmware.frames import quat_from_rot, rot_be
from ground.control.target_frame import TargetFrame
from ground.scenarios import build
from ground.work import mission as M
from ground.work.target import Target
from ground.work.vision_guide import VisionGuide
from params import camera_wire as wire
from params import load_scene

RATE = 120.0
LAG = 1.0      # s, the kinematic vehicle's position lag (its approach to the board takes ~1 s)


class FakeGuide:
    """Answers with the registered mark moved by ``offset`` (m, in {e}) while ``seen(t)``."""

    def __init__(self, board, offset=(0.0, 0.0, 0.0), seen=lambda t: True):
        from ground.work.target import RegisteredBoard
        self.board, self.offset, self.seen = RegisteredBoard(board), np.asarray(offset), seen

    def target(self, name, t_ns):
        if not self.seen(t_ns * 1e-9):
            return None, "vision: lost"
        reg = self.board.target(name, 0.0)
        return Target(TargetFrame(reg.frame.origin + self.offset, reg.frame.rot_te), name, t_ns * 1e-9, "vision",
                      3e-4), ""


class Link:
    def arm(self):
        return None

    def disarm(self):
        return None


class Loop:
    class arc:
        theta_hat = np.array([1.0 / 1.68, 0.0, 0.0, 0.0])

    @staticmethod
    def hold_disturbance(mass):   # no hold recorded: the law takes the ARC's estimate
        return None


def fly(mission, until: float, stop=None):
    """Step the mission at 120 Hz with the vehicle following its setpoint; the events with their times."""
    events, t = [], 0.0
    pos = np.array(mission.start_position, dtype=float)
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    while t < until:
        st = mission.update(t, {"position": pos, "quat": quat, "t_ns": round(t * 1e9)}, Loop, Link())
        events += [(t, e) for e in mission.take_events()]
        sp = st.setpoint
        pos = pos + (1.0 - np.exp(-1.0 / (RATE * LAG))) * (np.asarray(sp.pos, dtype=float) - pos)
        quat = quat_from_rot(rot_be(float(sp.roll[0]), 0.0, float(sp.yaw[0])))
        if stop is not None and stop(mission):
            break
        t += 1.0 / RATE
    return events


@pytest.fixture
def mission():
    exp = build("drill-vision", 35.0, "hquad_drill")
    return exp.mission, load_scene(exp.scene).board


def _phases(events):
    return [e.split()[1] for _, e in events]


def test_no_vision_target_holds_the_align_then_aborts_without_contact(mission):
    m, board = mission
    m.guide = FakeGuide(board, seen=lambda t: False)
    events = fly(m, 40.0, stop=lambda m: m.phase == M.Phase.LAND)
    phases = _phases(events)
    assert "APPROACH" not in phases and "WORK" not in phases, events
    (t_abort, text), = [(t, e) for t, e in events if "RETURN" in e]
    t_align = next(t for t, e in events if "ALIGN" in e)
    assert "no vision target" in text
    assert t_abort >= t_align + M.ALIGN_TIME + M.VISION_WAIT - 0.02      # held first, then gave up


def test_a_moved_mark_is_re_aimed_and_approached_at_the_vision_target(mission):
    m, board = mission
    offset = np.array([0.004, 0.0, -0.003])
    m.guide = FakeGuide(board, offset)
    registered = m.flight.target.frame.origin.copy()
    events = fly(m, 40.0, stop=lambda m: m.phase == M.Phase.APPROACH)
    assert any("re-aimed by vision: 5.0 mm" in e for _, e in events), events
    assert m.phase == M.Phase.APPROACH
    assert np.allclose(m.flight.target.frame.origin, registered + offset, atol=1e-9)
    assert np.allclose(m.flight.align, m.flight.law.body_for_tip(np.array([0.0, 0.0, M.STANDOFF])))


def test_vision_lost_in_the_approach_retreats_before_the_touch(mission):
    m, board = mission
    state = {"t_approach": None}

    def seen(t):
        return state["t_approach"] is None or t < state["t_approach"]

    m.guide = FakeGuide(board, seen=seen)

    def stop(m):
        if m.phase == M.Phase.APPROACH and state["t_approach"] is None:
            state["t_approach"] = m.t_phase
        return m.phase == M.Phase.RETRACT
    events = fly(m, 40.0, stop=stop)
    assert "WORK" not in _phases(events), events
    t_retract, text = events[-1]
    assert "vision lost before the touch" in text
    assert t_retract - state["t_approach"] <= M.VISION_GRACE + 2.0 / RATE


class _Session:
    def declare_subscriber(self, key, callback):
        class Sub:
            def undeclare(self):
                pass
        return Sub()


def _payload(status, t_exp_ns, target, track_id=1, sigma=3e-4):
    cov = np.eye(3) * sigma ** 2 / 3.0
    return wire.encode_target(status, 1, t_exp_ns, t_exp_ns + 1, target if status == wire.OK else None,
                              np.array([0.0, -1.0, 0.0]) if status == wire.OK else None,
                              cov if status == wire.OK else None, 0.9, None, 1, track_id)


def test_the_guide_answers_only_a_fresh_tracked_certain_target_of_this_mark():
    board = load_scene("board").board
    guide = VisionGuide(_Session(), "hquad_drill", board)
    mark = guide.board.target("mark_2", 0.0).frame.origin
    assert guide.target("mark_2", 0)[0] is None                         # nothing yet
    for k in range(5):
        guide.receive(_payload(wire.OK, k * 100_000_000, mark + [0.002 * (k % 2), 0.0, 0.0]))
    found, why = guide.target("mark_2", 450_000_000)
    assert why == "" and np.allclose(found.frame.origin, mark + [0.0008, 0.0, 0.0], atol=1e-12)   # the mean
    assert found.source == "vision" and 0.0 < found.sigma < 3e-4
    assert "old" in guide.target("mark_2", 1_000_000_000)[1]           # stale: the process died or hung
    assert "rough place" in guide.target("mark_1", 450_000_000)[1]     # the cross tracked is another mark
    guide.receive(_payload(wire.LOST, 500_000_000, None))
    assert guide.target("mark_2", 550_000_000) == (None, "vision: lost")   # the newest says lost
    guide.receive(_payload(wire.OK, 600_000_000, mark, sigma=5e-3))
    assert "sigma" in guide.target("mark_2", 650_000_000)[1]
    guide.receive(b"\x01" * 10)
    guide.receive(_payload(wire.OK, 100, mark))                         # older than the newest: refused
    bad = bytearray(_payload(wire.OK, 700_000_000, mark))
    bad[0] = 9
    guide.receive(bytes(bad))
    assert guide.refused == {"length": 1, "order": 1, "version": 1}
