"""Schema of the vector-thrust ARC's gains (params/gains/vt*.yaml), (2.16)-(2.26).

Theta = [m, m r_gx, m r_gy, m r_gz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz] (kg, kg m, kg m^2).  Entries
whose unit differs per element are written with unit "1" and their SI units in the source.
:func:`load_vt_gains` checks the bounds against each other, the initial estimate and the
vehicle's truth against the bounds (the projection (2.17) needs Theta inside Omega_Theta).
"""
from __future__ import annotations

import numpy as np

from .loader import Optional_, ParamError, Qty, Str, Tree, load, resolve

VT_GAINS = {
    "schema": Str(choices=("arcflight.gains.vector_thrust/1",)),
    "vehicle": Str(),
    "arc": {
        "k1": Qty("1/s", 1e-3, 1000.0, shape=(6,)),
        "k2": Qty("1", 1e-6, 1000.0, shape=(6,)),
        "gamma": Qty("1", 0.0, 1e6, shape=(10,)),
        "eps": Qty("1", 1e-9, 1e12),
        "k_s2_max": Qty("1", 0.0, 1000.0, shape=(6,)),
        "e_max": Qty("1", 1e-3, 100.0, shape=(6,)),
        "delta": Qty("1", 0.0, 1000.0),
        "theta0": Qty("1", -100.0, 100.0, shape=(10,)),
        "theta_min": Qty("1", -100.0, 100.0, shape=(10,)),
        "theta_max": Qty("1", -100.0, 100.0, shape=(10,)),
        "composite": Optional_({          # firmware/control/vt_composite.py
            "filter_rate": Qty("1/s", 0.01, 100.0),
            "weight": Qty("1", 1e-6, 1e15),
            "drag_gain": Qty("1", 1e-12, 1.0),
        }),
    },
}


def load_vt_gains(path) -> Tree:
    from .schema import load_vehicle
    from .vt_schema import inertia_origin_matrix

    p = resolve(path, "gains")
    g = load(p, VT_GAINS)
    a = g.arc
    if np.any(a.theta_min >= a.theta_max):
        raise ParamError(f"{p}: arc.theta_min: must be below theta_max in every entry")
    v = load_vehicle(g.vehicle)
    I = inertia_origin_matrix(v)
    truth = np.concatenate([[v.mass], v.mass * np.asarray(v.com), [I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2],
                                                                   I[2, 2]]])
    for what, x in (("initial estimate theta0", a.theta0), (f"vehicle '{v.name}' truth", truth)):
        bad = np.flatnonzero((x < a.theta_min) | (x > a.theta_max))
        if bad.size:
            raise ParamError(f"{p}: arc.theta_min/theta_max: the {what} is outside the bounds in entry {bad.tolist()}")
    return g
