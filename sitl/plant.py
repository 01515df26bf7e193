"""The PyBullet plant of the H-configuration tilt-rotor.

One :class:`Plant` is one PyBullet client (DIRECT by default, GUI on request)
holding the vehicle multibody built from the vehicle file (:mod:`sitl.urdf`),
a ground plane, and whatever scene is added to it.  Each :meth:`Plant.step`
advances one physics step of ``1/physics_hz``:

1. the actuator models advance (:mod:`sitl.actuators`): rotor thrusts with
   their motor lag, arm angles with servo range, slew rate and lag;
2. the arm joints are driven to the servo angles (a stiff position motor, so
   the body feels the arms' reaction; in ideal mode the joints are set
   exactly);
3. the rotor wrench is computed from the *actual* arm angles: thrust F_i
   along the arm's axis at the rotor centre, drag torque D_i k F_i about it
   (4.3); body drag from the air-relative velocity; all of it is applied to
   the base as one force at the base's CoM and one torque, both in the
   world frame (old PyBullet flipped LINK/WORLD torques on a multibody base,
   bullet3 #1949: a test proves the frame on this install);
4. PyBullet integrates (gravity, contacts, joints).

The base pose and velocity and the joint angles are read from PyBullet once
per step and shared by :meth:`Plant.state` and the wrench (each PyBullet state
query copies its whole ~30 kB state buffer: three of them cost more than the
physics step itself).

Time is an integer nanosecond count, ``round(n * 1e9 / physics_hz)``.
"""
from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pybullet as pb

from params import GRAVITY, Tree

from .actuators import Rotors, Servo
from .aero import Wind
from .model import MassModel, mass_model, rotor_positions
from .state import VehicleState
from .urdf import JOINT_ALPHA, JOINT_BETA, JOINT_MANIPULATOR, vehicle_urdf


def _qmul(a, b):
    """Hamilton product of quaternions in PyBullet's (x, y, z, w) order."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def _qrot(q, v):
    """Rotate 3-vector v by quaternion q (x, y, z, w)."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class Plant:
    """The vehicle in a PyBullet world.  See the module docstring for one step."""

    def __init__(self, vehicle: Tree, *, physics_hz: float = 1200.0, ideal: bool = False,
                 gui: bool = False, z0: float = 1.0, with_manipulator: bool = False,
                 wind: Wind | None = None, gravity: float = GRAVITY, ground: bool = True):
        if physics_hz < 100.0:
            raise ValueError(f"physics rate {physics_hz} Hz is too low (at least 100 Hz; 1200 Hz is the default)")
        self.vehicle = vehicle
        self.physics_hz = float(physics_hz)
        self.dt = 1.0 / self.physics_hz
        self.ideal = ideal
        self.gravity = gravity
        self.wind = None if ideal else wind
        self.step_index = 0
        self.mass_model: MassModel = mass_model(vehicle, with_manipulator)
        self.with_manipulator = self.mass_model.manipulator is not None
        self._open_world(gui, ground, vehicle_urdf(vehicle, self.mass_model), z0)

        r = vehicle.rotors
        s = vehicle.arms.servo
        self.rotors = Rotors(r.time_constant, r.thrust_min, r.thrust_max, ideal=ideal)
        self.servos = [Servo(s.angle_min, s.angle_max, s.slew_rate, s.time_constant, ideal=ideal)
                       for _ in range(2)]
        self.manipulator_servo = None
        if self.with_manipulator:
            m = vehicle.manipulator
            self.manipulator_servo = Servo(m.angle_min, m.angle_max, m.slew_rate, m.time_constant, ideal=ideal,
                                           angle=m.stow)
        self._rotor_pos = tuple(map(tuple, rotor_positions(vehicle.geometry.l1, vehicle.geometry.l2).tolist()))
        self._spin_k = tuple(d * r.k for d in r.spin_dirs)
        self._drag = (0.0, 0.0) if ideal else (vehicle.aero.drag_linear, vehicle.aero.drag_quadratic)
        self.extra_wrench = None  # optional callable(plant) -> (force_e, torque_e about base CoM), tests/scenes
        self._joints = [JOINT_ALPHA, JOINT_BETA] + ([JOINT_MANIPULATOR] if self.with_manipulator else [])
        self._joint_servos = self.servos + ([self.manipulator_servo] if self.with_manipulator else [])
        self._last_targets = None
        self._snap = None
        self.set_pose((0.0, 0.0, z0), (1.0, 0.0, 0.0, 0.0))

    def _open_world(self, gui: bool, ground: bool, urdf: str, z0: float) -> None:
        """A PyBullet client with gravity, the optional ground plane and the vehicle from ``urdf``."""
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        if self.client < 0:
            raise RuntimeError("cannot start PyBullet (GUI needs a display; use DIRECT)")
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0.0, 0.0, -self.gravity, physicsClientId=c)
        pb.setPhysicsEngineParameter(fixedTimeStep=self.dt, numSubSteps=0, deterministicOverlappingPairs=1,
                                     physicsClientId=c)
        self.ground_id = -1
        if ground:
            plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
            self.ground_id = pb.createMultiBody(0.0, plane, physicsClientId=c)
        fd, path = tempfile.mkstemp(prefix=f"arcflight-{self.vehicle.name}-", suffix=".urdf")
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(urdf)
            self.body_id = pb.loadURDF(path, [0.0, 0.0, z0], flags=pb.URDF_USE_INERTIA_FROM_FILE,
                                       physicsClientId=c)
        finally:
            os.unlink(path)
        self._n_joints = pb.getNumJoints(self.body_id, physicsClientId=c)
        for link in range(-1, self._n_joints):
            pb.changeDynamics(self.body_id, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0,
                              maxJointVelocity=100.0, physicsClientId=c)
        info = pb.getDynamicsInfo(self.body_id, -1, physicsClientId=c)
        self._com_local = tuple(info[3])            # base CoM in the base link frame
        self._orn_local = tuple(info[4])            # base inertial frame orientation in the link frame
        self._orn_local_inv = (-self._orn_local[0], -self._orn_local[1], -self._orn_local[2], self._orn_local[3])

    # ------------------------------------------------------------------ pose and state
    def set_pose(self, position, quat_wxyz, velocity=(0.0, 0.0, 0.0), body_rates=(0.0, 0.0, 0.0)) -> None:
        """Place the body frame at ``position`` with attitude ``quat_wxyz`` (R_b^e), at rest or moving."""
        w, x, y, z = quat_wxyz
        q_body = (x, y, z, w)
        q_com = _qmul(q_body, self._orn_local)
        com = tuple(p + d for p, d in zip(position, _qrot(q_body, self._com_local)))
        c = self.client
        pb.resetBasePositionAndOrientation(self.body_id, com, q_com, physicsClientId=c)
        omega_e = _qrot(q_body, body_rates)
        v_com = tuple(v + d for v, d in zip(velocity, _cross(omega_e, _qrot(q_body, self._com_local))))
        pb.resetBaseVelocity(self.body_id, v_com, omega_e, physicsClientId=c)
        for j, servo in zip((JOINT_ALPHA, JOINT_BETA), self.servos):
            pb.resetJointState(self.body_id, j, servo.angle, 0.0, physicsClientId=c)
        if self.with_manipulator:
            pb.resetJointState(self.body_id, JOINT_MANIPULATOR, self.manipulator_servo.angle, 0.0,
                               physicsClientId=c)
        self._snap = None
        self._last_targets = None
        self._drive_joints()

    def _snapshot(self):
        """(body origin in {e}, body quaternion xyzw, base CoM in {e}, CoM velocity, omega in {e},
        joint angles) now: read from PyBullet once per step and kept until the state changes
        (a physics step, :meth:`set_pose`, an ideal joint reset)."""
        snap = self._snap
        if snap is None:   # (the physics client id passed by position: ~0.2 us a call less)
            c, b = self.client, self.body_id
            com, q_com = pb.getBasePositionAndOrientation(b, c)
            v_com, omega_e = pb.getBaseVelocity(b, c)
            joints = tuple([j[0] for j in pb.getJointStates(b, self._joints, c)])
            q_body = _qmul(q_com, self._orn_local_inv)
            off = _qrot(q_body, self._com_local)
            pos = (com[0] - off[0], com[1] - off[1], com[2] - off[2])
            snap = self._snap = (pos, q_body, com, v_com, omega_e, joints)
        return snap

    def _body_pose(self):
        """(body origin in {e}, body quaternion xyzw, base CoM in {e}) from PyBullet's base CoM frame."""
        return self._snapshot()[:3]

    def base_velocity(self) -> tuple[float, float, float]:
        """The base link's CoM velocity in {e} now (PyBullet's getBaseVelocity, from the snapshot)."""
        return self._snapshot()[3]

    def base_com(self) -> tuple[float, float, float]:
        """The base link's centre of mass in {e} now (the point :attr:`extra_wrench` torques are about)."""
        return self._snapshot()[2]

    def body_point(self, offset_b) -> tuple[tuple, tuple, tuple]:
        """(position, velocity) in {e} of the point at ``offset_b`` in {b} moving with the body, and the
        body's rotation as a function of {b} vectors -> {e} (floats; cheaper than :meth:`state`)."""
        pos, q, com, v_com, omega_e, _ = self._snapshot()
        r = _qrot(q, offset_b)
        p = (pos[0] + r[0], pos[1] + r[1], pos[2] + r[2])
        w = _cross(omega_e, (p[0] - com[0], p[1] - com[1], p[2] - com[2]))
        return p, (v_com[0] + w[0], v_com[1] + w[1], v_com[2] + w[2]), lambda v_b: _qrot(q, v_b)

    def manipulator_angle(self) -> float:
        """The manipulator joint's angle now (0 without a manipulator)."""
        return self._snapshot()[5][2] if self.with_manipulator else 0.0

    def arm_angles(self) -> tuple[float, float]:
        joints = self._snapshot()[5]
        return joints[0], joints[1]

    @property
    def t_ns(self) -> int:
        return round(self.step_index * 1e9 / self.physics_hz)

    @property
    def t(self) -> float:
        return self.step_index / self.physics_hz

    def state(self) -> VehicleState:
        """The true state now (see :class:`sitl.state.VehicleState`)."""
        pos, q, com, v_com, omega_e, joints = self._snapshot()
        r = (pos[0] - com[0], pos[1] - com[1], pos[2] - com[2])
        wxr = _cross(omega_e, r)
        vel = (v_com[0] + wxr[0], v_com[1] + wxr[1], v_com[2] + wxr[2])
        q_inv = (-q[0], -q[1], -q[2], q[3])
        rates = _qrot(q_inv, omega_e)
        manip = joints[2] if self.with_manipulator else 0.0
        return VehicleState(
            t=self.t, position=np.array(pos), quat=np.array([q[3], q[0], q[1], q[2]]),
            velocity=np.array(vel), body_rates=np.array(rates), arm_angles=np.array(joints[:2]),
            thrusts=np.array(self.rotors.thrust), manipulator_angle=manip)

    # ------------------------------------------------------------------ commands
    def command(self, thrusts, arm_angles, manipulator_angle: float | None = None) -> None:
        """Set the actuator commands: F1..F4 (N), [alpha, beta] (rad), optional manipulator angle (rad)."""
        self.rotors.set_command(thrusts)
        self.servos[0].set_command(arm_angles[0])
        self.servos[1].set_command(arm_angles[1])
        if manipulator_angle is not None and self.manipulator_servo is not None:
            self.manipulator_servo.set_command(manipulator_angle)
        if self.ideal:
            self._drive_joints()

    def _drive_joints(self) -> None:
        """Joint motors to the servo models' angle and rate (skipped while nothing changed)."""
        c, b = self.client, self.body_id
        joints = self._joints
        servos = self._joint_servos
        targets = [(s.angle, s.rate) for s in servos]
        if targets == self._last_targets:
            return
        self._last_targets = targets
        if self.ideal:
            for j, s in zip(joints[:2], servos[:2]):
                pb.resetJointState(b, j, s.angle, 0.0, physicsClientId=c)
            self._snap = None
        n = len(joints)
        pb.setJointMotorControlArray(
            b, joints, pb.POSITION_CONTROL, targetPositions=[t[0] for t in targets],
            targetVelocities=[t[1] for t in targets], forces=[20.0] * n,
            positionGains=[0.1] * n, velocityGains=[1.0] * n, physicsClientId=c)

    # ------------------------------------------------------------------ stepping
    def rotor_wrench(self):
        """Rotor + drag (+ extra) force in {e} and torque about the base CoM in {e}, from the actual state.

        The rotor sums are formed in {b} from the cross products of (4.3),
        sum r_i x F_i u_i + D_i k F_i u_i (not from the closed forms (4.4)),
        then rotated into {e} once and moved from the body origin to the CoM.
        """
        pos, q, com, v_com, _, joints = self._snapshot()
        alpha, beta = joints[0], joints[1]
        sa, ca, sb, cb = math.sin(alpha), math.cos(alpha), math.sin(beta), math.cos(beta)
        f1, f2, f3, f4 = self.rotors.thrust
        (x1, y1, _), (x2, y2, _), (x3, y3, _), (x4, y4, _) = self._rotor_pos
        k1, k2, k3, k4 = self._spin_k
        # per rotor, axis u = (0, s, c), F = f u, r = (x, y, 0):
        #   r x F = (y f c, -x f c, x f s),  drag = D k f u
        fy = (f1 + f4) * sa + (f2 + f3) * sb
        fz = (f1 + f4) * ca + (f2 + f3) * cb
        fx = 0.0
        tx = (y1 * f1 + y4 * f4) * ca + (y2 * f2 + y3 * f3) * cb
        ty = (-(x1 * f1 + x4 * f4) * ca + (k1 * f1 + k4 * f4) * sa
              - (x2 * f2 + x3 * f3) * cb + (k2 * f2 + k3 * f3) * sb)
        tz = ((x1 * f1 + x4 * f4) * sa + (k1 * f1 + k4 * f4) * ca
              + (x2 * f2 + x3 * f3) * sb + (k2 * f2 + k3 * f3) * cb)
        return self._world_wrench(pos, q, com, v_com, (fx, fy, fz), (tx, ty, tz))

    def _world_wrench(self, pos, q, com, v_com, body_force, body_torque):
        """The rotor force and torque about O in {b} -> force in {e} and torque about the CoM
        in {e}, plus body drag (air-relative) and the extra wrench.

        The rotations are :func:`_qrot`'s and the moment :func:`_cross`'s, the drag
        :func:`sitl.aero.body_drag`'s, written out here (the same operations in the same order,
        so the same bits): this runs in every physics step."""
        x, y, z, w = q
        bx, by, bz = body_force
        ux, uy, uz = 2.0 * (y * bz - z * by), 2.0 * (z * bx - x * bz), 2.0 * (x * by - y * bx)
        fx, fy, fz = bx + w * ux + y * uz - z * uy, by + w * uy + z * ux - x * uz, bz + w * uz + x * uy - y * ux
        bx, by, bz = body_torque
        ux, uy, uz = 2.0 * (y * bz - z * by), 2.0 * (z * bx - x * bz), 2.0 * (x * by - y * bx)
        # torque about the CoM: tau_c = tau_o + (o - c) x F
        rx, ry, rz = pos[0] - com[0], pos[1] - com[1], pos[2] - com[2]
        torque = [bx + w * ux + y * uz - z * uy + (ry * fz - rz * fy),
                  by + w * uy + z * ux - x * uz + (rz * fx - rx * fz),
                  bz + w * uz + x * uy - y * ux + (rx * fy - ry * fx)]
        c1, c2 = self._drag
        if c1 > 0.0 or c2 > 0.0:
            ax, ay, az = self.wind.step(self.dt) if self.wind is not None else (0.0, 0.0, 0.0)
            vx, vy, vz = v_com[0] - ax, v_com[1] - ay, v_com[2] - az
            k = -(c1 + c2 * math.sqrt(vx * vx + vy * vy + vz * vz))
            fx += k * vx; fy += k * vy; fz += k * vz
        force = [fx, fy, fz]
        if self.extra_wrench is not None:
            ef, et = self.extra_wrench(self)
            for k in range(3):
                force[k] += ef[k]; torque[k] += et[k]
        return force, torque, com

    def step(self) -> None:
        """Advance one physics step (see the module docstring)."""
        dt = self.dt
        self.rotors.step(dt)
        for s in self._joint_servos:     # the arm servos, then the manipulator's
            s.step(dt)
        self._drive_joints()
        force, torque, com = self.rotor_wrench()
        # WORLD_FRAME torques on a multibody base are right in pybullet >= 3.2 (bullet3 #1949 fixed by
        # #3950); tests/test_plant.py proves the frame on this install.
        c, b = self.client, self.body_id
        pb.applyExternalForce(b, -1, force, com, pb.WORLD_FRAME, c)
        pb.applyExternalTorque(b, -1, torque, pb.WORLD_FRAME, c)
        pb.stepSimulation(c)
        self._snap = None
        self.step_index += 1

    # ------------------------------------------------------------------ model facts
    def _mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(mass, CoM in {b}, inertia about the CoM in {b}) from PyBullet's own link data now."""
        c, b = self.client, self.body_id
        pos, q, _ = self._body_pose()
        q_inv = (-q[0], -q[1], -q[2], q[3])
        parts = []
        links = [-1] + list(range(self._n_joints))
        for link in links:
            info = pb.getDynamicsInfo(b, link, physicsClientId=c)
            mass, diag = info[0], info[2]
            if link == -1:
                com_w, orn_w = pb.getBasePositionAndOrientation(b, physicsClientId=c)
            else:
                ls = pb.getLinkState(b, link, computeForwardKinematics=True, physicsClientId=c)
                com_w, orn_w = ls[0], ls[1]
            rel = _qrot(q_inv, tuple(a - p for a, p in zip(com_w, pos)))
            rot = np.array(pb.getMatrixFromQuaternion(_qmul(q_inv, orn_w))).reshape(3, 3)
            parts.append((mass, np.array(rel), rot @ np.diag(diag) @ rot.T))
        m = sum(p[0] for p in parts)
        com = sum(p[0] * p[1] for p in parts) / m
        inertia = np.zeros((3, 3))
        for mass, c_i, i_i in parts:
            d = c_i - com
            inertia += i_i + mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
        return m, com, inertia

    def describe(self) -> dict:
        """The model simulated, from PyBullet's own link data at the current joint angles."""
        m, com, inertia = self._mass_properties()
        v = self.vehicle
        return {
            "mass_kg": m, "inertia_kg_m2": inertia.tolist(), "com_m": com.tolist(),
            "l1_m": v.geometry.l1, "l2_m": v.geometry.l2, "k_m": v.rotors.k,
            "spin_dirs": list(v.rotors.spin_dirs), "gravity_m_s2": self.gravity,
        }

    def close(self) -> None:
        if self.client is not None and self.client >= 0:
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass
            self.client = -1

    def __enter__(self) -> "Plant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
