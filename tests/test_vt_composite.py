"""The vector-thrust ARC's inertia estimate: why the direct law missed it, and the composite law.

* The plant against the regressor: on the spiral the PyBullet plant's torque about O is the
  regressor's with the plant's own Theta plus the body drag's torque r_g x F_drag (the drag acts
  at the CoM).  Without that term the filtered torque residual is as large as the inertia's own
  share of the torque (~1e-3 N m); with it, it is the plant's integration noise.
* The estimator on exact data (the independent scalar rows of tests/reference/vector_thrust_body.py,
  the torque applied through the rotors' lag, a drag torque S(v) d): it recovers Theta's torque
  entries and d.
* Closed loop: tests/test_vt_closed_loop.py (20 s of the spiral from the seed's start, noise and
  lags on: the inertia moments within the issue's 10 %, with the tracking, mass and r_g aims).
"""
from __future__ import annotations

import math

import numpy as np

import params
from firmware.control.vt_composite import TorquePredictionError
from firmware.control.vt_dynamics import regressor, skew, theta_of
from firmware.frames import psi_inverse, rot_be, rot_from_quat
from params.vt_schema import inertia_origin_matrix
from sitl.aero import body_drag
from tests.reference.vector_thrust_body import VectorThrustVehicle
from tests.vt_spiral_harness import run

PHYSICS_HZ = 1200.0


def _filters():
    """An estimator used for its filters only: lag 0 (the torque it is given is the one applied)."""
    return TorquePredictionError(np.ones(10), 1.0, filter_rate=1.0, weight=1.0, lag_s=0.0, period=1.0 / PHYSICS_HZ)


def test_the_plant_torque_about_o_is_the_regressor_s_plus_the_drag_torque_at_the_com():
    rotor, drag = _filters(), _filters()
    rows = []
    truth = []

    def probe(plant):
        if not truth:
            d = plant.describe()
            truth.append((theta_of(d["mass_kg"], d["com_m"], np.array(d["inertia_origin_kg_m2"])),
                          np.array(d["com_m"])))
        s = plant.state()
        R = rot_from_quat(s.quat)
        v_b = R.T @ s.velocity
        _, torque_o = plant.body_wrench()
        v_com = s.velocity + R @ np.cross(s.body_rates, truth[0][1])
        drag_b = R.T @ np.array(body_drag(v_com, plant.vehicle.aero.drag_linear, plant.vehicle.aero.drag_quadratic))
        rotor.realised(np.concatenate([np.zeros(3), torque_o]))
        drag.realised(np.concatenate([np.zeros(3), np.cross(truth[0][1], drag_b)]))
        W, tau_f = rotor.regression(R, v_b, s.body_rates)
        _, drag_f = drag.regression(R, v_b, s.body_rates)
        theta = truth[0][0]
        rows.append((s.t, W[:, :10] @ theta, W[:, 4:10] @ theta[4:], tau_f.copy(), drag_f.copy()))

    run("vt3", duration=6.0, score_from=2.0, noise=False, seed_start=False, on_physics_step=probe)
    t = np.array([r[0] for r in rows])
    model, inertia, applied, drag_torque = (np.array([r[k] for r in rows]) for k in (1, 2, 3, 4))
    use = t >= 3.0                                            # the filters (1 rad/s) past their start
    rms = lambda x: float(np.sqrt(np.mean(x[use] ** 2)))      # noqa: E731
    without_drag = rms(model - applied)
    with_drag = rms(model - applied - drag_torque)
    print(f"residual without drag {without_drag:.2e}, with {with_drag:.2e}; inertia's share {rms(inertia):.2e} N m RMS")
    assert without_drag > 0.2 * rms(inertia)         # a quarter of the inertia torque: the bias any estimate saw
    assert with_drag < 0.3 * without_drag and with_drag < 2.5e-4


def _exact_flight(veh: VectorThrustVehicle, drag_d, lag_s: float, hz: float, duration: float):
    """A smooth multi-sine flight evaluated exactly: per cycle (R, v_b, omega) and the realised torque
    whose first-order lag (lag_s, held per cycle) applies the torque the reference rows need."""
    def state(t):
        w = (0.5, 0.9, 1.7)
        eta = np.array([0.6 * math.sin(w[0] * t), 0.5 * math.sin(w[1] * t + 1), 0.8 * math.sin(w[2] * t + 2)])
        deta = np.array([0.6 * w[0] * math.cos(w[0] * t), 0.5 * w[1] * math.cos(w[1] * t + 1),
                         0.8 * w[2] * math.cos(w[2] * t + 2)])
        vel_e = np.array([0.5 * math.cos(0.5 * t), -0.6 * math.sin(0.7 * t), 0.2 * math.cos(1.1 * t)])
        R = rot_be(*eta)
        return R, np.concatenate([R.T @ vel_e, psi_inverse(eta[0], eta[1]) @ deta])

    def applied(t):
        h = 1e-5
        R, nu = state(t)
        nu_dot = (state(t + h)[1] - state(t - h)[1]) / (2 * h)
        zero = np.zeros(3)
        torque = (veh.mass_matrix() @ nu_dot)[3:] - veh.rhs(R, nu, zero, zero)[3:]
        return R, nu, torque - skew(nu[:3]) @ drag_d        # the rotors' share: the drag gives S(v) d

    a = math.exp(-1.0 / (hz * lag_s))
    k = np.arange(round(duration * hz) + 1)
    samples = [applied(i / hz) for i in k]
    # the realised u_k makes the lag's torque at k + 1 the one needed there: tau_{k+1} = a tau_k + (1 - a) u_k
    realised = [(R, nu, (samples[i + 1][2] - a * tau) / (1.0 - a)) for i, (R, nu, tau) in enumerate(samples[:-1])]
    return samples[0][2], realised


def test_the_composite_estimate_recovers_theta_s_torque_entries_and_the_drag_on_exact_data():
    v = params.load_vehicle("vt3")
    theta = theta_of(v.mass, v.com, inertia_origin_matrix(v))
    veh = VectorThrustVehicle(v.mass, np.asarray(v.com), inertia_origin_matrix(v), np.zeros((3, 3)), np.zeros(3),
                              np.ones(3), 0.0, 9.81)
    d_true = np.array([0.004, -0.003, 0.001])
    hz, lag = 300.0, float(v.rotors.time_constant)
    gamma = np.full(10, 1e-4)
    est = TorquePredictionError(gamma, 1e-4, filter_rate=1.0, weight=1e6, lag_s=lag, period=1.0 / hz, hold_s=0.0)
    theta_hat = theta * np.array([1.0, 0.5, 0.5, 0.5, 0.8, 0.0, 0.0, 0.8, 0.0, 0.8])     # CoM and inertia off
    tau0, flight = _exact_flight(veh, d_true, lag, hz, 30.0)
    est.realised(np.concatenate([np.zeros(3), tau0]) / (1.0 - est.a_lag))     # the rotors at tau0 from the start
    for R, nu, u in flight:
        theta_hat = est.update(theta_hat, regressor(np.zeros(6), R, nu[:3], nu[3:]), np.zeros(6), np.zeros(6),
                               R, nu[:3], nu[3:], 1.0 / hz, True)
        est.realised(np.concatenate([np.zeros(3), u]))
    print("theta_hat", theta_hat, "d_hat", est.drag)
    assert theta_hat[0] == theta[0]                                   # the mass is not in the torque rows
    np.testing.assert_allclose(theta_hat[1:4], theta[1:4], atol=1e-5)   # kg m: r_g to 0.02 mm
    np.testing.assert_allclose(theta_hat[4:], theta[4:], atol=5e-5)       # kg m^2: 0.6 % of Ixx
    np.testing.assert_allclose(est.drag, d_true, atol=1e-4)
    assert np.max(np.abs(est.eps)) < 1e-4                              # N m, of ~0.2 N m applied


def test_a_non_finite_sample_leaves_the_estimate_and_the_gain_as_they_were_and_the_next_one_counts():
    est = TorquePredictionError(np.full(10, 1e-4), 1e-4, filter_rate=1.0, weight=1e6, lag_s=0.02, period=1 / 300,
                                hold_s=0.0)
    theta = np.array([0.5, 0.01, 0.01, 0.0, 0.008, 0.0, 0.0, 0.008, 0.0, 0.016])
    R, v, w = rot_be(0.1, 0.2, 0.3), np.array([0.3, 0.1, 0.0]), np.array([0.2, -0.1, 0.3])
    Y = regressor(np.zeros(6), R, v, w)
    theta = est.update(theta, Y, np.zeros(6), np.zeros(6), R, v, w, 1 / 300, True)
    P = est.P.copy()
    out = est.update(theta, Y, np.zeros(6), np.zeros(6), R, v, np.array([np.nan, 0.0, 0.0]), 1 / 300, True)
    np.testing.assert_array_equal(out, theta)
    np.testing.assert_array_equal(est.P, P)
    after = est.update(theta, Y, np.zeros(6), np.zeros(6), R, v, w, 1 / 300, True)     # the filters restarted
    assert np.all(np.isfinite(after)) and np.all(np.isfinite(est.P)) and not np.array_equal(est.P, P)
