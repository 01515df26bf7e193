"""summary.json and the figures of a rig scenario flown by the launcher (ground/rig_launch.py).

Read from the run folder: the world's truth at the arm states (``rig-truth.npz``), its kills,
contacts and arm state (``sitl.json``'s ``rig``), and the rig program's report (``rig.json``, whose
``started_at_s`` is the scenario's t = 0).  The fields:

* :func:`ground.rig.metrics.run_fields`'s: ``residual_force_rms_N``, ``residual_force_max_N``,
  ``residual_torque_rms_Nm`` (the spring's wrench: the arm's interaction with the vehicle, scored from
  the scenario's ``score_from`` to the rig's stop), ``region_excursion_m``,
  ``region_attitude_excursion_deg``, ``safety_trips`` and their reasons, ``contacts``;
* ``tracking_rms_m``, ``tracking_max_m``: the vehicle's true position against the scenario's setpoint
  (the same source the ground and the rig's desired model run, from the true start pose), over the
  scored window; ``tracking_axes`` "xyz" in position mode, "z" in the teleop's attitude mode (x and y
  are the operator's there);
* rig-step: ``step_<axis>_overshoot`` and ``step_<axis>_settling_s`` (2 %) of each step
  (ground/rig/scenarios.py STEPS);
* ``rig_stop_t_s`` (the safety module's kill, None without one), ``arm_rest_speed_rad_s`` at the end,
  the rig program's final ``rig_mode`` and ``rig_cycles``, the world's ``real_time_factor``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from params.quad_gains_schema import load_quad_gains

from . import figures, metrics
from .scenarios import STEPS, RigScenario

POSITION_KINDS = ("ramp-sine", "hold", "step")


def _truth(out: Path, t0: float) -> dict:
    a = np.load(out / "rig-truth.npz")
    keep = a["t"] >= t0 - 1e-9
    if not keep.any():
        raise ValueError("the world recorded no truth after the rig program started")
    return {k: a[k][keep] for k in ("force", "torque", "position", "eta")} | {"t": a["t"][keep] - t0}


def _setpoints(sc: RigScenario, truth: dict) -> np.ndarray:
    """The scenario's setpoint position at the truth's times, from the true start (NaN x, y in attitude mode)."""
    source = sc.setpoint_source(truth["position"][0], load_quad_gains())
    out = np.empty((len(truth["t"]), 3))
    for i, t in enumerate(truth["t"]):
        sp = source(float(t))
        out[i] = (*(sp.xy if sp.xy is not None else (np.nan, np.nan)), sp.z)
    return out


def _tracking(sc: RigScenario, truth: dict, desired: np.ndarray, stop: float | None) -> dict:
    t = truth["t"]
    keep = (t >= sc.score_from) & (t <= (np.inf if stop is None else stop))
    axes = slice(0, 3) if sc.kind in POSITION_KINDS else slice(2, 3)
    err = np.linalg.norm((truth["position"] - desired)[keep, axes], axis=1)
    return {"tracking_axes": "xyz" if sc.kind in POSITION_KINDS else "z",
            "tracking_rms_m": float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan"),
            "tracking_max_m": float(err.max()) if err.size else float("nan")}


def _steps(truth: dict) -> dict:
    """rig-step's step responses, each up to the next step (or the end)."""
    t, p = truth["t"], truth["position"]
    out, prev = {}, (0.0, 0.0, 0.0)
    for k, (t0, *d) in enumerate(STEPS):
        t_end = STEPS[k + 1][0] if k + 1 < len(STEPS) else np.inf
        m = t < t_end
        for i, axis in enumerate("xyz"):
            if d[i] != prev[i] and m.any():
                r = metrics.step_metrics(t[m], p[m, i], t0, p[0, i] + prev[i], p[0, i] + d[i])
                out[f"step_{axis}_overshoot"], out[f"step_{axis}_settling_s"] = r["overshoot"], r["settling_s"]
        prev = tuple(d)
    return out


def summarise_rig(out: Path, sc: RigScenario, seed: int, region, wall_s: float) -> dict:
    """The summary of the rig run in ``out`` (see the module docstring)."""
    out = Path(out)
    world = json.loads((out / "sitl.json").read_text())
    report = json.loads((out / "rig.json").read_text())
    base = {"scenario": sc.name, "seed": seed, "duration_s": sc.duration, "wall_s": wall_s,
            "real_time_factor": world["real_time_factor"], "rig_mode": report["mode"], "rig_cycles": report["cycles"]}
    if report["started_at_s"] is None:
        return {**base, "failure": f"the rig program never started: {report['reason']}", "scored_samples": 0}
    t0 = float(report["started_at_s"])
    truth = _truth(out, t0)
    kills = world["rig"]["kills"]
    stop = kills[0]["t"] - t0 if kills else None
    fields = metrics.run_fields(out, sc.name, region)
    fields.update(_tracking(sc, truth, _setpoints(sc, truth), stop))
    if sc.kind == "step":
        fields.update(_steps(truth))
    return {**base, **fields, "rig_stop_t_s": stop, "arm_rest_speed_rad_s": world["rig"]["arm_rest_speed"],
            "scored_samples": int(np.count_nonzero(truth["t"] >= sc.score_from)), "failure": None}


def failed_rig_summary(sc: RigScenario, seed: int, wall_s: float, reason: str) -> dict:
    return {"scenario": sc.name, "seed": seed, "duration_s": sc.duration, "wall_s": wall_s,
            "failure": reason, "scored_samples": 0}


def save_rig_figures(out: Path, sc: RigScenario, region) -> list[Path]:
    """The scenario's figures (ground/rig/figures.py) from the run's truth and setpoints."""
    out = Path(out)
    report = json.loads((out / "rig.json").read_text())
    world = json.loads((out / "sitl.json").read_text())
    t0 = float(report["started_at_s"])
    truth = _truth(out, t0)
    a = {**truth, "setpoint_z": _setpoints(sc, truth)[:, 2]}
    kills = world["rig"]["kills"]
    paths = figures.save_all(out, sc.name, a, region, kills[0]["t"] - t0 if kills else None)
    if (out / "rig-passivity.npz").is_file():        # the rig program's own record of 3.3
        paths.append(figures.fig_3_storage(out / "fig_3_storage.png", dict(np.load(out / "rig-passivity.npz"))))
    return paths
