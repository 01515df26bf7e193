"""Schema and loader of the controller gains files (params/gains/*.yaml).

A gains file names its vehicle (``vehicle``: the vehicle file's ``name``); a program
refuses gains made for another vehicle than the one it flies.  :func:`load_gains`
validates the file with :func:`params.loader.load`, checks the bounds against each
other and against the vehicle (the initial estimates, taken from the vehicle file,
must lie inside the adaptation bounds), and adds the derived vectors the controllers use:

* ``attitude.theta_L_min``, ``theta_L_max``, ``theta_L0``: Theta_L of (4.8),
  [Ixx, Iyy, Izz, Ixy, Iyz, Ixz, d_tau_x, d_tau_y, d_tau_z] (kg m^2, N m);
* ``position.theta_H_min``, ``theta_H_max``: the bounds of Theta_H of (4.8),
  [1/m, d_Fx/m, d_Fy/m, d_Fz/m] (1/kg, m/s^2).  Its initial estimate is the flown mass's
  [1/m, 0, 0, 0] (params.physics.flown_mass: with or without the manipulator), which the
  ground sets; both masses must lie inside the mass bounds.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .impedance_schema import IMPEDANCE, derive_impedance
from .loader import Optional_, ParamError, Qty, Str, Tree, load, resolve
from .physics import flown_mass
from .schema import load_vehicle

THETA_L_NAMES = ("Ixx", "Iyy", "Izz", "Ixy", "Iyz", "Ixz", "d_tau_x", "d_tau_y", "d_tau_z")
"""Theta_L of (4.8), in order."""

_VEHICLE_INERTIA_KEYS = ("xx", "yy", "zz", "xy", "yz", "xz")   # the vehicle file's names, (4.8) order
_THETA_H_D_NAMES = ("d_Fx_over_m", "d_Fy_over_m", "d_Fz_over_m")

_INERTIA_RANGE = Qty("kg*m^2", -10.0, 10.0, shape=(2,))
_TORQUE_RANGE = Qty("N*m", -100.0, 100.0, shape=(2,))
_ACCEL_RANGE = Qty("m/s^2", -100.0, 100.0, shape=(2,))

GAINS = {
    "schema": Str(choices=("arcflight.gains/1",)),
    "vehicle": Str(),
    "attitude": {
        "variant": Str(choices=("full", "disturbance_only")),
        "k_eta1": Qty("1/s", 1e-3, 1000.0, shape=(3,)),
        "k_eta2": Qty("N*m*s/rad", 1e-6, 100.0, shape=(3,)),
        "gamma_L": Qty("1", 0.0, 1e6, shape=(9,)),
        "eps_eta": Qty("W", 1e-9, 1e12),
        "k_ps2_max": Qty("N*m*s/rad", 0.0, 100.0, shape=(3,)),
        "torque_lag": Qty("s", 1e-4, 1.0),
        "ahrs_crossover": Qty("rad/s", 0.01, 1000.0),
        "delta_tau": Qty("N*m", 0.0, 100.0),
        "theta_L_bounds": {
            **{k: _INERTIA_RANGE for k in THETA_L_NAMES[:6]},
            **{k: _TORQUE_RANGE for k in THETA_L_NAMES[6:]},
        },
    },
    "position": {
        "k_lambda1": Qty("1/s", 1e-3, 1000.0, shape=(3,)),
        "k_lambda2": Qty("1/s", 1e-6, 1000.0, shape=(3,)),
        "gamma_H": Qty("1", 0.0, 1e6, shape=(4,)),
        "eps_lambda": Qty("1", 1e-9, 1e12),
        "gamma_lambda": Qty("1", 0.0, 10.0),
        "delta_F": Qty("N", 0.0, 1000.0),
        "theta_H_bounds": {
            "mass": Qty("kg", 0.01, 100.0, shape=(2,)),
            **{k: _ACCEL_RANGE for k in _THETA_H_D_NAMES},
        },
    },
    "pitch_filter": {
        "zeta": Qty("1", 0.05, 5.0),
        "omega_n": Qty("rad/s", 0.1, 10_000.0),
    },
    "velocity_estimator": {   # ground/control/velocity_estimator.py
        "position_noise": Qty("m", 1e-6, 0.1),
        "accel_noise": Qty("m/s^1.5", 1e-6, 100.0),
        "bias_walk": Qty("m/s^2.5", 1e-6, 100.0),
        "input_delay": Qty("s", 0.0, 1.0),
        "input_lag": Qty("s", 0.0, 1.0),
        "innovation_window": Qty("1", 1, 10_000, integer=True),
        "innovation_gate": Qty("1", 1.0, 1e9),
        "bias_reopen": Qty("m/s^2", 0.0, 100.0),
    },
    "impedance": Optional_(IMPEDANCE),   # seed 5.4.2, the tool vehicles (params/impedance_schema.py)
}


def _ordered(bounds: Tree, names: tuple[str, ...], section: str, fail) -> tuple[np.ndarray, np.ndarray]:
    lo = np.array([bounds[k][0] for k in names])
    hi = np.array([bounds[k][1] for k in names])
    for k, a, b in zip(names, lo, hi):
        if a >= b:
            raise fail(f"{section}.{k}", f"[min, max] = [{a:g}, {b:g}]: min must be below max")
    return lo, hi


def _inside(names, lo, hi, value, section: str, what: str, fail) -> None:
    for k, a, b, x in zip(names, lo, hi, value):
        if not a <= x <= b:
            raise fail(f"{section}.{k}", f"{what} {x:g} is outside the bounds [{a:g}, {b:g}]")


def _with(tree: Tree, path: str, **extra) -> Tree:
    return Tree({**dict(tree), **extra}, path)


def load_gains(path: str | Path, vehicle: Tree | None = None) -> Tree:
    """Load and validate a gains file (a path, or a bare name under params/gains/).

    ``vehicle``: the loaded vehicle file in use; the gains must name it (ParamError otherwise) and
    are checked against it.  None: against the vehicle file the gains name (params/vehicles/).
    """
    p = resolve(path, "gains")
    g = load(p, GAINS)

    def fail(key: str, msg: str) -> ParamError:
        return ParamError(f"{p}: {key}: {msg}")

    if vehicle is None:
        vehicle = load_vehicle(g.vehicle)
    elif g.vehicle != vehicle.name:
        raise fail("vehicle", f"these gains are for vehicle '{g.vehicle}', not for '{vehicle.name}' "
                              f"(the vehicle in use)")

    att = g.attitude
    if att.torque_lag > vehicle.rotors.time_constant:
        raise fail("attitude.torque_lag", f"{att.torque_lag:g} s is slower than the rotors' own "
                                          f"{vehicle.rotors.time_constant:g} s (vehicle '{vehicle.name}' "
                                          f"rotors.time_constant): the compensation only speeds the torque up")
    sec = "attitude.theta_L_bounds"
    lo_l, hi_l = _ordered(att.theta_L_bounds, THETA_L_NAMES, sec, fail)
    theta_l0 = np.array([vehicle.inertia[k] for k in _VEHICLE_INERTIA_KEYS] + [0.0, 0.0, 0.0])
    _inside(THETA_L_NAMES, lo_l, hi_l, theta_l0, sec,
            f"the initial estimate (vehicle '{vehicle.name}' inertia, zero disturbance)", fail)

    pos = g.position
    sec = "position.theta_H_bounds"
    mass = pos.theta_H_bounds.mass
    if mass[0] >= mass[1]:
        raise fail(f"{sec}.mass", f"[min, max] = [{mass[0]:g}, {mass[1]:g}] kg: min must be below max")
    for m in {flown_mass(vehicle), flown_mass(vehicle, with_manipulator=True)}:
        if not mass[0] <= m <= mass[1]:
            raise fail(f"{sec}.mass", f"vehicle '{vehicle.name}' flown mass {m:g} kg is outside "
                                      f"[{mass[0]:g}, {mass[1]:g}] kg")
    lo_d, hi_d = _ordered(pos.theta_H_bounds, _THETA_H_D_NAMES, sec, fail)
    _inside(_THETA_H_D_NAMES, lo_d, hi_d, np.zeros(3), sec, "the initial estimate", fail)

    def frozen(a: np.ndarray) -> np.ndarray:
        a.flags.writeable = False
        return a

    att = _with(att, "attitude", theta_L_min=frozen(lo_l), theta_L_max=frozen(hi_l),
                theta_L0=frozen(theta_l0))
    pos = _with(pos, "position",
                theta_H_min=frozen(np.concatenate([[1.0 / mass[1]], lo_d])),
                theta_H_max=frozen(np.concatenate([[1.0 / mass[0]], hi_d])))
    imp = derive_impedance(g.impedance, vehicle, str(p)) if g.impedance is not None else None
    return _with(g, "", attitude=att, position=pos, impedance=imp)
