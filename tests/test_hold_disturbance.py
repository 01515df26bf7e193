"""The disturbance the contact law engages with is the one the ARC's hold met (ground/position_loop.py).

drill-vision's mark_2 hole was 1.3 mm from its (good) vision target: the position ARC's estimate
R Theta^_H2:4 / Theta^_H1 was 0.04 N off the lateral force the align's hold needed (the ARC's stiff
feedback carried the rest at 0.8 mm of position error), and the selective impedance law, engaged
with that estimate, left it on K_x = 30 N/m as a 1.3 mm offset of the tip.  Here a point mass
with a small constant force is held by the real PositionLoop whose estimate starts 0.04 N off, with
mocap's noise; the hold's force must come out right, and the law must take it at engage (the old
engage took the estimate, 0.022 N off here: 0.7 mm on K_x).
"""
from __future__ import annotations

import numpy as np

from ground.control.pitch_filter import PitchFilter
from ground.control.position_arc import PositionArc
from ground.position_loop import PositionLoop
from ground.trajectories import Setpoint
from ground.work.contact import ContactLaw
from ground.work.target import RegisteredBoard
from params import flown_mass, load_gains, load_scene, load_vehicle
from params.physics import GRAVITY

V = load_vehicle("hquad_drill")
GAINS = load_gains("hquad_drill")
MASS = flown_mass(V, True)
DT = 1.0 / 120.0
TRUE_FORCE = np.array([0.005, -0.003, 0.0])      # N in {e}: what the hold really meets
ESTIMATE_ERROR = np.array([0.08, 0.0, 0.0])     # N: the ARC's estimate at the start, off by this
HOME = np.array([0.0, 0.55, 1.0])


def hold(seconds: float, seed: int = 3):
    """The loop holding the point mass at HOME for ``seconds`` (mocap noise 0.2 mm); the loop."""
    rng = np.random.default_rng(seed)
    arc = PositionArc.from_gains(GAINS, mass0=MASS)
    th = arc.theta_hat
    arc.reset([th[0], *((TRUE_FORCE + ESTIMATE_ERROR) / MASS)])    # body = {e} here (level, heading 0)
    loop = PositionLoop(arc, PitchFilter.from_gains(GAINS))
    pos, vel = HOME.copy(), np.zeros(3)
    sp = Setpoint(pos=HOME.copy(), vel=np.zeros(3), acc=np.zeros(3), roll=np.zeros(3), yaw=np.zeros(3))
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    for k in range(round(seconds / DT)):
        out = loop.step(k * DT, pos + rng.normal(0.0, 2e-4, 3), quat, sp)
        acc = (out.mu + np.array([0.0, 0.0, -MASS * GRAVITY]) + TRUE_FORCE) / MASS
        vel = vel + acc * DT
        pos = pos + vel * DT
    return loop


def test_the_hold_shows_the_force_the_estimate_has_not_learnt_yet():
    loop = hold(2.5)                                               # an align's hold
    th = loop.arc.theta_hat
    estimate = th[1:4] / th[0]
    assert abs(estimate[0] - TRUE_FORCE[0]) > 0.015                # the ARC's estimate is still off (0.022) ...
    held = loop.hold_disturbance(1.0 / th[0])
    np.testing.assert_allclose(held[:2], TRUE_FORCE[:2], atol=0.003)   # ... the hold's force is not (0.001)


def test_the_contact_law_engages_with_the_hold_and_a_thrust_override_forgets_it():
    loop = hold(2.5)
    board = RegisteredBoard(load_scene("board").board)
    law = ContactLaw(V, GAINS, board.target("mark_2", 0.0), 0.0, 0.0, np.pi / 2)
    law.engage(loop.arc.theta_hat, np.eye(3), 0.05, loop)
    np.testing.assert_allclose(law.f_delta_e, loop.hold_disturbance(law.mass), atol=1e-12)
    assert abs(law.f_delta_e[0] - TRUE_FORCE[0]) < 0.003
    sp = Setpoint(pos=HOME.copy(), vel=np.zeros(3), acc=np.zeros(3), roll=np.zeros(3), yaw=np.zeros(3))
    loop.step(2.0, HOME, np.array([1.0, 0.0, 0.0, 0.0]), sp, thrust=np.array([0.0, 0.0, MASS * GRAVITY]))
    assert loop.hold_disturbance(law.mass) is None                 # the ARC did not fly that cycle
    other = ContactLaw(V, GAINS, board.target("mark_2", 0.0), 0.0, 0.0, np.pi / 2)
    other.engage(loop.arc.theta_hat, np.eye(3), 0.05, loop)        # no hold: the ARC's estimate
    th = loop.arc.theta_hat
    np.testing.assert_allclose(other.f_delta_e, th[1:4] / th[0], atol=1e-12)
