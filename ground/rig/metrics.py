"""The rig experiments' metrics for summary.json (seed 3.4), from plain arrays of a run.

* ``residual_force_rms_N``, ``residual_force_max_N``: |F_s| (the norm of the spring's force,
  the interaction the rig is to keep at zero) over t >= ``score_from_s`` (after take-off);
* ``residual_torque_rms_Nm``: |tau_s| likewise;
* ``region_excursion_m``: the largest distance of the vehicle's position outside Omega_x
  (0 if it never left), over the whole run;
* ``region_attitude_excursion_deg``: the same for the Euler angles and Omega_eta;
* ``safety_trips``: how many times the safety module (or a fault) stopped the rig;
* ``contacts``: the vehicle's contacts with the floor or the arm (the mount is the spring).

Arrays: ``t`` (N,), ``force`` and ``torque`` (N, 3) (truth in SITL, the F/T sensor on
hardware), ``position`` (N, 3) in {0}; ``events`` the controller's event strings.
"""
from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .scenarios import SCENARIOS

TRIP_PREFIX = "rig stopped:"


def _window(t: np.ndarray, values: np.ndarray, t_from: float, t_to: float | None = None) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    keep = t >= t_from if t_to is None else (t >= t_from) & (t <= t_to)
    return np.linalg.norm(np.asarray(values, dtype=float)[keep], axis=1)


def residual_force_rms_N(t, force, t_from: float, t_to: float | None = None) -> float:
    n = _window(t, force, t_from, t_to)
    return float(np.sqrt(np.mean(n * n))) if n.size else float("nan")


def residual_force_max_N(t, force, t_from: float, t_to: float | None = None) -> float:
    n = _window(t, force, t_from, t_to)
    return float(n.max()) if n.size else float("nan")


def residual_torque_rms_Nm(t, torque, t_from: float, t_to: float | None = None) -> float:
    n = _window(t, torque, t_from, t_to)
    return float(np.sqrt(np.mean(n * n))) if n.size else float("nan")


def region_excursion_m(position, lower, upper) -> float:
    """max over samples of the distance outside the box [lower[:3], upper[:3]] (m)."""
    p = np.asarray(position, dtype=float)
    lo, hi = np.asarray(lower, dtype=float)[:3], np.asarray(upper, dtype=float)[:3]
    d = np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0)
    return float(np.linalg.norm(d, axis=1).max()) if len(p) else 0.0


def region_attitude_excursion_deg(eta, lower, upper) -> float:
    """max over samples of the largest Euler angle outside Omega_eta (deg; 0 if never out)."""
    e = np.asarray(eta, dtype=float)
    lo, hi = np.asarray(lower, dtype=float)[3:], np.asarray(upper, dtype=float)[3:]
    d = np.maximum(lo - e, 0.0) + np.maximum(e - hi, 0.0)
    return float(np.degrees(d.max())) if len(e) else 0.0


def safety_trips(events) -> int:
    return sum(1 for e in events if e.startswith(TRIP_PREFIX))


def summary_fields(t, force, torque, position, region, events, score_from: float, contacts=(),
                   score_to: float | None = None, eta=None) -> dict:
    """The summary.json fields of a rig run (``region`` has ``lower``/``upper``); the residual
    wrench is scored from ``score_from`` to ``score_to`` (the rig's stop, if it stopped)."""
    extra = {} if eta is None else {"region_attitude_excursion_deg": region_attitude_excursion_deg(
        eta, region.lower, region.upper)}
    return {
        "score_from_s": score_from,
        "residual_force_rms_N": residual_force_rms_N(t, force, score_from, score_to),
        "residual_force_max_N": residual_force_max_N(t, force, score_from, score_to),
        "residual_torque_rms_Nm": residual_torque_rms_Nm(t, torque, score_from, score_to),
        "region_excursion_m": region_excursion_m(position, region.lower, region.upper),
        "safety_trips": safety_trips(events),
        "trip_reasons": [e[len(TRIP_PREFIX):].strip() for e in events if e.startswith(TRIP_PREFIX)],
        "contacts": [f"{c.t:.3f} s {c.what}" for c in contacts],
        **extra,
    }


def run_fields(run, scenario: str, region) -> dict:
    """The summary fields of a rig run in the folder ``run`` (a SITL rig world and the rig program):
    the truth of ``rig-truth.npz``, the kills and contacts of sitl.json's ``rig`` section, the rig
    program's start from its report ``rig.json`` (the scenario's clock starts there)."""
    run = Path(run)
    world = json.loads((run / "sitl.json").read_text())["rig"]
    started = json.loads((run / "rig.json").read_text())["started_at_s"]
    a = np.load(run / "rig-truth.npz")
    t0 = 0.0 if started is None else float(started)
    events = [f"{TRIP_PREFIX} {k['reason']}" for k in world["kills"]]
    contacts = [SimpleNamespace(t=c["t"] - t0, what=c["what"]) for c in world["contacts"]]
    stop = world["kills"][0]["t"] - t0 if world["kills"] else None
    return {"scenario": scenario, **summary_fields(a["t"] - t0, a["force"], a["torque"], a["position"], region, events,
                                                   SCENARIOS[scenario].score_from, contacts, score_to=stop,
                                                   eta=a["eta"])}


def step_metrics(t, y, t_step: float, y0: float, y1: float, band: float = 0.02) -> dict:
    """The step from ``y0`` to ``y1`` at ``t_step`` in the samples ``y(t)``: ``overshoot`` (a fraction of the
    step, 0 if none) and ``settling_s``, after ``t_step`` the last time ``y`` is outside ``band`` of the step
    around ``y1`` (inf if it ends outside)."""
    t, y = np.asarray(t, dtype=float), np.asarray(y, dtype=float)
    after = t >= t_step
    e = (y[after] - y0) / (y1 - y0)
    overshoot = max(0.0, float(e.max()) - 1.0)
    outside = np.nonzero(np.abs(e - 1.0) > band)[0]
    if not outside.size:
        return {"overshoot": overshoot, "settling_s": 0.0}
    last = outside[-1] + 1
    return {"overshoot": overshoot, "settling_s": float(t[after][last] - t_step) if last < e.size else float("inf")}
