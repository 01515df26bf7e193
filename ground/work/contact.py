"""One operation's high-level law in contact (seed 5.4.2): the selective impedance on the tool tip in {t}.

Per ground cycle, from the mocap sample of the body (position, R_b^e) and the commanded
manipulator angle q (5.3.1: the arm is fast and still, its dynamics left out as the seed does):

    tip^t  = R_e^t (lambda + <R_b^e r_tip^b(q)> - lambda_t)        (5.17) on the tip (TargetFrame)
    tip^t, tip^t'  <- alpha-beta filter (the position loop's AlphaBeta)
    z_d^t  = z^t - F_d / K_z  while pushing, latched when not (NormalForce), or a retreat
             trajectory (value, rate, acceleration) back to the stand-off
    F_p^t  = -F_g^t(m^) - F_Delta^t + M lambda_d'' - C e' - K e     (5.19) without F_c
    mu     = F_p^e = R_t^e F_p^t                                     (5.21) -> the position loop's split

<.> is a first-order low-pass (LEVER_TAU) of the tip's lever in {e}: the law corrects the
tip for the attitude's steady error (0.1 deg of yaw is 0.7 mm at the 0.41 m tip), but not
for its wobble.  Fed back unfiltered, the yaw's response to the pitch the law commands (the
H-quad's pitch and yaw share the arms and the rotor pairs) moves the tip across X^t at the
lever's 0.41 m, which the law answers with more pitch: in SITL the X^t loop rang up at about
22 rad/s within a second of the switch (K_x 30 N/m); the position ARC regulates the body
origin and never sees that loop.

A retreat is a position task, not a force task: along Z^t it follows its trajectory with the
tangential stiffness K_y (and C from the same damping ratio) instead of the soft K_z, so that the
law can brake the vehicle's lunge after a breakthrough (with C_z alone, 5.8 N s/m, a 0.1 m/s
lunge coasts 29 mm; the chuck is 6 mm behind the bit's point).

The law's mass m^ and disturbance F_Delta^e come from the position ARC when the operation
engages (:meth:`engage`: Theta_H = [1/m, d_F^b / m], so m^ = 1 / Theta_H1; F_Delta^e the force
the ARC's hold met, -<mu - m^ lambda_d''> - F_g(m^) over its last second, ground/position_loop.py,
or else R_b^e Theta_H2:4 / Theta_H1 at that instant) and are held until the operation ends: in
contact the ARC does not run, and the contact force is no disturbance to learn.
The roll phi_d is the operation's, the heading psi_d = heading(frame, side) (target_frame.py).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware.frames import rot_be
from params.schema import tool_tip

from ..control.impedance import ImpedanceGains, NormalForce, SelectiveImpedance
from ..position_loop import AlphaBeta
from .target import Target

ZERO3 = np.zeros(3)
LEVER_TAU = 0.5    # s, the low-pass of the tip's lever R_b^e r_tip^b (module docstring)


@dataclass(frozen=True)
class ContactStep:
    """One cycle of the law: the thrust mu = F_p^e to fly, and what it was computed from (in {t})."""
    mu: np.ndarray
    tip: np.ndarray          # measured (filtered) tool tip
    tip_vel: np.ndarray
    tip_d: np.ndarray        # desired: x_d = y_d = 0 (the tip on the target normal), z_d
    thrust_t: np.ndarray     # F_p^t
    body_d: np.ndarray       # the body origin in {e} that puts the tip at tip_d (the level pose phi_d, psi_d)
    force_law: float         # K_z (z^t - z_d^t): the push the law commands (Figure 5.4's F_d)


class ContactLaw:
    def __init__(self, vehicle, gains, target: Target, roll: float, yaw: float, arm_angle: float,
                 screw_loaded: bool = True):
        imp = ImpedanceGains.from_gains(gains)
        self.target = target
        self.frame = target.frame
        self.law = SelectiveImpedance(imp, self.frame)
        k = np.array([imp.stiffness[0], imp.stiffness[1], imp.stiffness[1]], dtype=float)
        zeta = imp.damping / (2.0 * np.sqrt(imp.stiffness * imp.mass))
        self.retreat_law = SelectiveImpedance(ImpedanceGains(k, 2.0 * zeta * np.sqrt(k * imp.mass), imp.mass),
                                              self.frame)
        self.normal = NormalForce(float(imp.stiffness[2]))
        self.roll, self.yaw, self.arm_angle = float(roll), float(yaw), float(arm_angle)
        self.tip_b = tool_tip(vehicle.manipulator, arm_angle, screw_loaded=screw_loaded)
        self.velocity = AlphaBeta()
        self.mass: float | None = None
        self.f_delta_e = ZERO3
        self._lever: np.ndarray | None = None
        self._lever_t: float | None = None

    def engage(self, theta_hat_H, rot_meas, z_hold: float, loop=None) -> None:
        """Take the position ARC's estimate (held from now on) and hold the tip at z^t = ``z_hold``.

        With the position ``loop`` the disturbance is the one its hold met (PositionLoop.hold_disturbance,
        at this mass), when it has one: the ARC's slowly adapting estimate alone left the tip 1.3 mm off
        the target on the soft K_x (module docstring of ground/position_loop.py)."""
        th = np.asarray(theta_hat_H, dtype=float)
        self.mass = 1.0 / float(th[0])
        held = loop.hold_disturbance(self.mass) if loop is not None else None
        self.f_delta_e = np.asarray(rot_meas, dtype=float) @ th[1:4] / float(th[0]) if held is None else held
        self.normal.hold_at(z_hold)

    def tip_in_target(self, position, rot_meas) -> np.ndarray:
        """The tip in {t} with the measured attitude (no filter: what the tip is, for the log)."""
        return self.frame.tip_in_target(position, rot_meas, self.tip_b)

    def lever(self, t: float, rot_meas) -> np.ndarray:
        """The low-passed lever <R_b^e r_tip^b> in {e} after the sample at ``t``."""
        r = np.asarray(rot_meas, dtype=float) @ self.tip_b
        if self._lever is None or self._lever_t is None or t <= self._lever_t:
            self._lever = r if self._lever is None else self._lever
        else:
            self._lever = self._lever + (1.0 - math.exp(-(t - self._lever_t) / LEVER_TAU)) * (r - self._lever)
        self._lever_t = t
        return self._lever

    def carry_lever(self, other: "ContactLaw") -> None:
        """Take ``other``'s low-passed lever (a law re-planned on a moved target, the same arm and attitude)."""
        self._lever, self._lever_t = other._lever, other._lever_t

    def body_for_tip(self, tip_t) -> np.ndarray:
        return self.frame.body_for_tip(tip_t, rot_be(self.roll, 0.0, self.yaw), self.tip_b)

    def step(self, t: float, position, rot_meas, force: float, retreat=None) -> ContactStep:
        """The law for the sample (t, position, R_b^e) pushing with ``force`` (N along -Z^t), or following
        ``retreat`` = (z_d, z_d', z_d'') (the push then 0 and z_d latched where the retreat leaves it)."""
        if self.mass is None:
            raise RuntimeError("ContactLaw.step before engage: the law needs the ARC's mass and disturbance")
        tip, tip_vel = self.velocity.update(t, self.frame.to_target(np.asarray(position, dtype=float)
                                                                    + self.lever(t, rot_meas)))
        if retreat is None:
            z_d, vel_d, acc_d = self.normal.setpoint(float(tip[2]), force), ZERO3, ZERO3
        else:
            z_d, vz, az = (float(x) for x in retreat)
            self.normal.hold_at(z_d)
            vel_d, acc_d = np.array([0.0, 0.0, vz]), np.array([0.0, 0.0, az])
        tip_d = np.array([0.0, 0.0, z_d])
        law = self.law if retreat is None else self.retreat_law
        thrust_t = law.thrust_force(tip, tip_vel, tip_d, vel_d, acc_d, mass=self.mass, disturbance_e=self.f_delta_e)
        return ContactStep(self.frame.rot_te @ thrust_t, tip, tip_vel, tip_d, thrust_t, self.body_for_tip(tip_d),
                           self.normal.commanded_force(float(tip[2]), z_d))
