"""A vector-thrust run's own summary fields: the onboard ARC's estimates against the file's truth, the power figure.

Added to summary.json (:func:`ground.summary.summarise`) when the log has ``vt_estimate``:

* ``mass_estimate_kg``, ``com_estimate_m``, ``inertia_estimate`` -- the last Theta_hat the firmware sent
  (DEBUG_FLOAT_ARRAY "THETA_L", 5 Hz), Theta = [m, m r_g, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (inertia about O);
* ``mass_true_kg``, ``com_error_m`` = |r_g_hat - r_g|, ``inertia_error_max_rel`` = the largest relative
  error of the moments Ixx, Iyy, Izz (the products are near 0 in the file: a relative error means nothing there),
  against the vehicle file (params.vt_schema.inertia_origin_matrix); the whole tensor, products included, as
  ``inertia_error_tensor_rel`` = ||I_hat - I||_2 / ||I||_2 (spectral norms: the largest error of the torque
  I w over unit w, relative to the largest moment's), and ``inertia_product_error_max_kg_m2``;
* the power figure of seed 2.5 (Figure 2.10, firmware/allocation/power.py) over the scored window, on the
  plant's *true* rotor states (sim/truth, 120 Hz): E1 = sum_i F_i of this vehicle, and E2 of a one-axis tilting
  tricopter making the same wrench B = A U (U_i = F_i d_i(alpha_i, beta_i) of the true angles):
  ``energy_e1_J``, ``energy_e2_J``, ``e1_below_e2_fraction`` (three arms only: E2's six inputs are then unique);
* ``saturated_fraction``: share of the scored telemetry samples whose allocation saturated (SYS_STATUS).
"""
from __future__ import annotations

import numpy as np

from firmware.allocation.power import one_axis_matrix, one_axis_power, power_figures
from firmware.allocation.vector_thrust import VectorThrustGeometry, rotor_directions, wrench
from firmware.control.vt_dynamics import THETA_NAMES, inertia_from_theta, theta_of
from params import load_vehicle
from params.vt_schema import inertia_origin_matrix

MOMENTS = (0, 3, 5)        # Ixx, Iyy, Izz in Theta's inertia block
PRODUCTS = (1, 2, 4)       # Ixy, Ixz, Iyz


def estimate_metrics(theta_hat: np.ndarray, vehicle) -> dict:
    """The estimates ``theta_hat`` (10) against ``vehicle``'s file."""
    truth = theta_of(vehicle.mass, vehicle.com, inertia_origin_matrix(vehicle))
    com = theta_hat[1:4] / theta_hat[0]
    i_true, i_est = truth[4:], theta_hat[4:]
    return {"mass_estimate_kg": float(theta_hat[0]), "mass_true_kg": float(vehicle.mass),
            "com_estimate_m": com.tolist(), "com_error_m": float(np.linalg.norm(com - np.asarray(vehicle.com))),
            "inertia_estimate": dict(zip(THETA_NAMES[4:], i_est.tolist())),
            "inertia_error_max_rel": float(np.max(np.abs(i_est[list(MOMENTS)] - i_true[list(MOMENTS)])
                                                  / np.abs(i_true[list(MOMENTS)]))),
            "inertia_error_tensor_rel": float(np.linalg.norm(inertia_from_theta(theta_hat) - inertia_from_theta(truth), 2)
                                              / np.linalg.norm(inertia_from_theta(truth), 2)),
            "inertia_product_error_max_kg_m2": float(np.max(np.abs(i_est[list(PRODUCTS)] - i_true[list(PRODUCTS)])))}


def power_series(thrusts: np.ndarray, angles: np.ndarray, vehicle) -> tuple[np.ndarray, np.ndarray] | None:
    """(E1, E2) per sample (see the module docstring) of true thrusts (N x n) and angles (N x 2n: alpha,
    then beta); None unless the vehicle has three arms."""
    g = VectorThrustGeometry.from_vehicle(vehicle)
    n = g.n
    if n != 3:
        return None
    A2 = one_axis_matrix(g.positions, g.gamma, g.spin_dirs, g.k)
    e2 = np.array([one_axis_power(A2, wrench(g, f[:, None] * rotor_directions(g.gamma, a[:n], a[n:])))
                   for f, a in zip(thrusts, angles)])
    return thrusts.sum(axis=1), e2


def true_power(t: np.ndarray, thrusts: np.ndarray, angles: np.ndarray, vehicle) -> dict:
    """The power figure of :func:`power_series` over the samples at times ``t``."""
    series = power_series(thrusts, angles, vehicle) if len(t) >= 2 else None
    if series is None:
        return {"energy_e1_J": None, "energy_e2_J": None, "e1_below_e2_fraction": None}
    return power_figures(t, *series)


def vt_metrics(log, truth, exp, sitl: dict) -> dict:
    """The fields of the module docstring for the run of ``log`` (ground.summary.RunLog)."""
    vehicle = load_vehicle(str(log.info.get("vehicle", exp.notes.get("vehicle", "vt3"))))
    theta = log.vec("vt_estimate", "theta_hat", 10)
    heard = np.flatnonzero(np.all(np.isfinite(theta), axis=1))
    out: dict = {"mass_estimate_kg": None, "mass_true_kg": float(vehicle.mass), "com_error_m": None,
                 "inertia_error_max_rel": None}
    if heard.size:
        out.update(estimate_metrics(theta[heard[-1]], vehicle))
    n = vehicle.geometry.arms
    t = log.t("vehicle_truth")
    window = (t >= exp.score_from) & (t <= exp.score_to)
    order = np.argsort(t[window], kind="stable")
    out.update(true_power(t[window][order], log.vec("vehicle_truth", "thrusts", n)[window][order],
                          log.vec("vehicle_truth", "arm_angles", 2 * n)[window][order], vehicle))
    te = log.t("vt_estimate")
    scored = (te >= exp.score_from) & (te <= exp.score_to)
    sat = log.scalar("vt_estimate", "saturated")[scored]
    out["saturated_fraction"] = float(np.mean(sat > 0)) if sat.size else None
    return out
