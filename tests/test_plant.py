"""The PyBullet plant's own physics facts (the rigid-body agreement is in test_plant_vs_reference.py)."""
from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from firmware.frames import rot_from_quat
from params import GRAVITY as G, flown_mass, inertia_matrix
from params.schema import MANIPULATOR_TIP_MASS
from sitl.aero import Wind
from sitl.payload import point_payload
from sitl.plant import Plant


def test_simulated_mass_properties_are_the_vehicle_files(vehicle):
    """URDF generation, PyBullet's diagonal inertia and the link split reassemble the file's totals."""
    with Plant(vehicle, ideal=True) as plant:
        d = plant.describe()
    assert d["mass_kg"] == pytest.approx(vehicle.mass, abs=1e-12)
    np.testing.assert_allclose(d["inertia_kg_m2"], inertia_matrix(vehicle.inertia), atol=1e-12)
    np.testing.assert_allclose(d["com_m"], vehicle.com, atol=1e-12)


def test_tilting_the_arms_leaves_the_inertia_unchanged(vehicle):
    with Plant(vehicle, ideal=True) as plant:
        plant.command([0, 0, 0, 0], [math.radians(70), math.radians(-40)])
        d = plant.describe()
    np.testing.assert_allclose(d["inertia_kg_m2"], inertia_matrix(vehicle.inertia), atol=1e-9)


def test_manipulator_adds_its_mass(vehicle):
    """The plant flies the mass the controllers assume (params.physics.flown_mass): the manipulator's
    rod and magnet tip together weigh the vehicle file's manipulator.mass, nothing on top."""
    with Plant(vehicle, ideal=True, with_manipulator=True) as plant:
        d = plant.describe()
        masses = [pb.getDynamicsInfo(plant.body_id, link, physicsClientId=plant.client)[0]
                  for link in range(-1, pb.getNumJoints(plant.body_id, physicsClientId=plant.client))]
        mm = plant.mass_model
    assert d["mass_kg"] == pytest.approx(flown_mass(vehicle, with_manipulator=True), abs=1e-12)
    assert d["mass_kg"] == pytest.approx(vehicle.mass + vehicle.manipulator.mass, abs=1e-12) == mm.mass
    assert masses[-2:] == pytest.approx([vehicle.manipulator.mass - MANIPULATOR_TIP_MASS, MANIPULATOR_TIP_MASS])
    assert d["com_m"][2] < 0.0   # the arm hangs below the body


def test_applied_torque_acts_in_the_world_frame(vehicle):
    """Old PyBullet flipped WORLD/LINK torques on a multibody base: prove the frame on this install."""
    q = np.array([math.cos(0.6), 0.3 * math.sin(0.6), -0.4 * math.sin(0.6), math.sqrt(0.75) * math.sin(0.6)])
    q /= np.linalg.norm(q)
    tau = np.array([0.02, -0.01, 0.015])
    with Plant(vehicle, ideal=True, gravity=0.0, ground=False) as plant:
        plant.set_pose((0, 0, 1), q)
        plant.extra_wrench = lambda p: ((0.0, 0.0, 0.0), tuple(tau))
        n = 12
        for _ in range(n):
            plant.step()
        s = plant.state()
    r = rot_from_quat(s.quat)
    i_world = r @ inertia_matrix(vehicle.inertia) @ r.T
    omega_e = r @ s.body_rates
    expected = np.linalg.solve(i_world, tau) * n * plant.dt
    np.testing.assert_allclose(omega_e, expected, rtol=2e-3, atol=1e-6)


def test_motor_follows_first_order_lag_exactly(vehicle):
    tm = vehicle.rotors.time_constant
    with Plant(vehicle) as plant:
        plant.command([4.0, 2.0, 0.0, 8.0], [0, 0])
        for n in range(1, 121):
            plant.step()
            expected = np.array([4.0, 2.0, 0.0, 8.0]) * (1.0 - math.exp(-n * plant.dt / tm))
            np.testing.assert_allclose(plant.rotors.thrust, expected, rtol=1e-9, atol=1e-12)


def test_thrust_command_is_clamped_to_the_rotor_range(vehicle):
    with Plant(vehicle, ideal=True) as plant:
        plant.command([-3.0, 100.0, 1.0, 1.0], [0, 0])
        assert plant.rotors.thrust == [vehicle.rotors.thrust_min, vehicle.rotors.thrust_max, 1.0, 1.0]


def test_servo_slew_range_and_lag(vehicle):
    """Arms slew no faster than the servo's rate, stop at +-90 deg, and the joints track the servo model."""
    s = vehicle.arms.servo
    with Plant(vehicle, z0=3.0, gravity=0.0, ground=False) as plant:
        plant.command([0.0] * 4, [math.radians(150), math.radians(-60)])
        prev = plant.arm_angles()
        worst_track = 0.0
        for _ in range(int(0.8 * plant.physics_hz)):
            plant.step()
            now = plant.arm_angles()
            for k in range(2):
                assert abs(now[k] - prev[k]) <= s.slew_rate * plant.dt * 1.15  # the joint motor's one-step catch-up
            worst_track = max(worst_track, *(abs(now[k] - plant.servos[k].angle) for k in range(2)))
            prev = now
        assert now[0] == pytest.approx(s.angle_max, abs=math.radians(0.5))
        assert now[1] == pytest.approx(math.radians(-60), abs=math.radians(0.5))
    assert worst_track < math.radians(0.5)


def test_payload_step_changes_the_vertical_acceleration_as_newton_says(vehicle):
    m, dm = vehicle.mass, 0.2
    with Plant(vehicle, ideal=True, z0=3.0) as plant:
        plant.command([m * G / 4] * 4, [0, 0])
        for _ in range(120):
            plant.step()
        z0 = plant.state().position[2]
        point_payload(plant, dm, (0.0, 0.0, -0.05))
        t = 1.0
        for _ in range(round(t * plant.physics_hz)):
            plant.step()
        s = plant.state()
    drop = z0 - s.position[2]
    expected = 0.5 * G * dm / (m + dm) * t * t
    assert drop == pytest.approx(expected, rel=0.01)
    # the mass sits under the CoM: no torque, the attitude stays level
    assert abs(s.body_rates).max() < 1e-3


def test_same_seed_same_wind_same_run(vehicle):
    def run(seed):
        wind = Wind(mean=(1.0, 0.0, 0.0), gust_std=0.8, gust_tau=0.5, rng=np.random.default_rng(seed))
        with Plant(vehicle, z0=2.0, wind=wind) as plant:
            plant.command([vehicle.mass * G / 4] * 4, [0.1, 0.1])
            for _ in range(600):
                plant.step()
            s = plant.state()
            return np.concatenate([s.position, s.quat, s.velocity])
    a, b, c = run(7), run(7), run(8)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_body_drag_opposes_the_air_relative_velocity(vehicle):
    with Plant(vehicle, z0=5.0, gravity=0.0, ground=False) as plant:
        plant.set_pose((0, 0, 5), (1, 0, 0, 0), velocity=(3.0, 0.0, 0.0))
        for _ in range(120):
            plant.step()
        v = plant.state().velocity[0]
    c1, c2 = vehicle.aero.drag_linear, vehicle.aero.drag_quadratic
    m_total = vehicle.mass
    # v' = -(c1 v + c2 v^2)/m ; integrate numerically with a fine Euler as the check
    x, dt = 3.0, 1e-5
    for _ in range(round(0.1 / dt)):
        x -= (c1 * x + c2 * x * x) / m_total * dt
    assert v == pytest.approx(x, rel=2e-3)


def test_base_velocity_is_pybullets_after_each_step(vehicle):
    """Plant.base_velocity (the snapshot's) is exactly what PyBullet's own query gives now, after
    steps of a tumbling, tilting vehicle and after a new pose (what the contact monitor used to read)."""
    with Plant(vehicle, z0=2.0) as plant:
        plant.set_pose((0.1, 0.2, 2.0), (math.cos(0.2), math.sin(0.2), 0.0, 0.0), velocity=(0.5, -0.3, 1.0),
                       body_rates=(0.4, -1.0, 2.0))
        plant.command([1.0, 2.0, 3.0, 4.0], [0.3, -0.2])
        for k in range(50):
            if k == 20:
                plant.set_pose((0.0, 0.0, 3.0), (1.0, 0.0, 0.0, 0.0), velocity=(0.0, 0.0, -2.0))
            plant.step()
            got = plant.base_velocity()
            assert got == pb.getBaseVelocity(plant.body_id, physicsClientId=plant.client)[0]
        assert got[2] < -2.0      # falling faster than it was set going down
