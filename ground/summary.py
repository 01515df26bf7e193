"""A run's metrics (``summary.json``), scored from its log on the true state against the reference.

:func:`summarise` reads ``<run>/log.ulg`` and ``<run>/timing.ulg`` (written by
:mod:`ground.logger`, read with pyulog) and ``<run>/sitl.json`` (written by ``python -m sitl``).  Every error is measured on the
sim's truth (``vehicle_truth``) against what the ground asked for (``ground_setpoint``):

* each setpoint sample with ``exp.score_from <= t <= exp.score_to`` (run time, s: the
  experiment's stated settling time and end; both are in the summary) is paired with the
  truth sample nearest in time, if within ``MATCH_TOLERANCE_S`` (5 ms; at the default
  truth rate of 120 Hz the nearest is within 4.2 ms);
* position error: ``|p_true - pos_d|`` (m);
* attitude error: the truth quaternion's ZYX Euler angles (``firmware.frames.euler_from_rot``)
  minus ``eta_d`` -- roll and yaw the trajectory's, pitch the filtered theta_d of (4.28) --
  wrapped into [-pi, pi), in degrees, per axis;
* RMS is sqrt(mean(e^2)) over the paired samples, max is max |e|; ``pitch_rms_deg`` repeats
  the pitch entry at the top level (the circle's pitch, once unscored, is scored now);
* smoothness (:mod:`ground.smoothness`): ``thrust_hf_std_N`` and ``rate_hf_std_deg_s``, the std
  of the rotors' true thrusts and the true body rates about their 0.1 s moving average over
  the same window (largest rotor, largest axis; each rotor's and axis's beside them).

An unscored run is a failed run: ``failure`` says why (else it is None) -- no samples to score in
the window (the log ends before it: the logger was stopped), the vehicle never armed (the firmware's
telemetry never says so: the arm command was lost or refused) -- and the launcher exits non-zero
with it (:func:`failure`, :func:`failed_summary` for a folder that cannot be read at all).

Per scenario (:data:`SCENARIO_METRICS`): the tunnel's clearance and least roll inside it,
the pick-up's mass estimate and settling time, the drilling force; a vector-thrust vehicle's
estimates and power figure (ground/vt_summary.py).  Also the link
statistics, the event count, the logger's counts and, under ``timing`` (wall clock, so
not repeatable run to run), the loop cycle times of both programs.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Callable

import numpy as np
from pyulog import ULog

from firmware.frames import euler_from_rot, rot_from_quat

from .experiments import TAKEOFF_AT, TAKEOFF_TIME, Experiment
from .logger import TIMING_FILE
from .work.scenarios import WORK_EXPERIMENTS
from .work.scoring import work_metrics
from .smoothness import smoothness_metrics

MATCH_TOLERANCE_S = 0.005
LANDING_SPEED_MAX = 0.7    # m/s down at touch-down: at most PX4's MPC_LAND_SPEED default is a landing
MASS_BAND = 0.05           # pick-up: the estimate has settled once it stays within 5 % of the true mass
CONTACTS_FIELD = "contacts.unplanned_events"   # of sitl.json
AXES = ("roll", "pitch", "yaw")
TAKEOFF_END = TAKEOFF_AT + TAKEOFF_TIME   # run time by which every experiment has left the ground


class SummaryError(ValueError):
    """A run folder that cannot be scored; the message is for a person."""


class RunLog:
    """The topics of one log as column arrays (pyulog's names: ``position[0]`` ...)."""

    def __init__(self, ulog: ULog):
        self.ulog = ulog
        self._data = {d.name: d.data for d in ulog.data_list if d.multi_id == 0}
        self.events = [(m.timestamp, m.message) for m in ulog.logged_messages]
        self.info = dict(ulog.msg_info_dict)

    def has(self, topic: str) -> bool:
        return topic in self._data and len(self._data[topic]["timestamp"]) > 0

    def t_us(self, topic: str) -> np.ndarray:
        return self._data[topic]["timestamp"].astype(np.int64)

    def t(self, topic: str) -> np.ndarray:
        """Sample times, s of sim time."""
        return self.t_us(topic) * 1e-6

    def scalar(self, topic: str, field: str) -> np.ndarray:
        return self._data[topic][field]

    def vec(self, topic: str, field: str, n: int) -> np.ndarray:
        """An array field as an (N, n) array."""
        return np.column_stack([self._data[topic][f"{field}[{i}]"] for i in range(n)])

    def last(self, topic: str) -> dict:
        """The last sample, each column a Python number."""
        return {k: v[-1].item() for k, v in self._data[topic].items()}


def read_log(path: Path, required: tuple[str, ...] = ("vehicle_truth", "ground_setpoint")) -> RunLog:
    """The log at ``path``; SummaryError if it is missing, not a ULog file or lacks a required topic."""
    if not path.is_file():
        raise SummaryError(f"no log at {path} (did the logger run?)")
    try:
        log = RunLog(ULog(str(path)))
    except Exception as exc:     # pyulog's errors for a damaged file are of many kinds
        raise SummaryError(f"{path} is not a readable ULog file: {exc}") from None
    for topic in required:
        if not log.has(topic):
            raise SummaryError(f"{path} has no {topic} samples (was anything published on the bus?)")
    return log


def read_sitl(path: Path) -> dict:
    if not path.is_file():
        raise SummaryError(f"no {path.name} in {path.parent} (did the SITL world finish?)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise SummaryError(f"{path} is not valid JSON: {exc}") from None


def true_euler(quats: np.ndarray) -> np.ndarray:
    """(N, 3) ZYX Euler angles [phi, theta, psi] of (N, 4) quaternions [w, x, y, z] of R_b^e."""
    return np.array([euler_from_rot(rot_from_quat(q)) for q in quats]).reshape(-1, 3)


def wrap(a: np.ndarray) -> np.ndarray:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def nearest(t_ref: np.ndarray, t_query: np.ndarray) -> np.ndarray:
    """Index into sorted ``t_ref`` of the element nearest each of ``t_query``."""
    if len(t_ref) == 1:
        return np.zeros(len(t_query), dtype=int)
    j = np.clip(np.searchsorted(t_ref, t_query), 1, len(t_ref) - 1)
    return np.where(t_query - t_ref[j - 1] <= t_ref[j] - t_query, j - 1, j)


class Truth:
    """The truth samples in time order, with Euler angles."""

    def __init__(self, log: RunLog):
        t_us = log.t_us("vehicle_truth")
        order = np.argsort(t_us, kind="stable")
        self.t_us = t_us[order]
        self.position = log.vec("vehicle_truth", "position", 3)[order]
        self.velocity = log.vec("vehicle_truth", "velocity", 3)[order]
        self.eta = true_euler(log.vec("vehicle_truth", "quat", 4)[order])
        self.body_rates = log.vec("vehicle_truth", "body_rates", 3)[order]
        n_rotors = sum(1 for k in log._data["vehicle_truth"] if k.startswith("thrusts["))
        self.thrusts = log.vec("vehicle_truth", "thrusts", n_rotors)[order]


def unplanned_contacts(contacts: dict | None, exp: Experiment) -> int | None:
    """The contacts that were not part of the experiment: sitl.json's unplanned events, plus every
    contact with the ground that was not a landing.  A ground contact is planned only while the
    vehicle stands or lifts off (before its take-off ends, TAKEOFF_AT + TAKEOFF_TIME) or in the
    scenario's landing phase (``exp.landing_from`` on), each only at a touch-down speed of at most
    LANDING_SPEED_MAX (sitl.json's event vz, the impact's); a crash onto the ground counts.  Ground
    events beyond the world's event log (it keeps 200) cannot be told apart and count."""
    if not contacts:
        return None
    log = contacts.get("event_log", [])
    ground = [e for e in log if e["body"] == "ground" and e["planned"]]
    planned_ground = contacts.get("bodies", {}).get("ground", {}).get("planned_events", len(ground))

    def landing(e) -> bool:
        if -e.get("vz", -math.inf) > LANDING_SPEED_MAX:
            return False
        return e["t"] <= TAKEOFF_END or (exp.landing_from is not None and e["t"] >= exp.landing_from)
    return int(contacts["unplanned_events"]) + (planned_ground - sum(map(landing, ground)))


def _rms_max(e: np.ndarray) -> tuple[float | None, float | None]:
    if e.size == 0:
        return None, None
    return float(np.sqrt(np.mean(e ** 2))), float(np.max(np.abs(e)))


def tracking_errors(log: RunLog, truth: Truth, t_from: float, t_to: float) -> dict:
    """Position and attitude RMS/max over the setpoints in [t_from, t_to] paired with truth."""
    ts = log.t_us("ground_setpoint")
    window = np.flatnonzero((ts >= round(t_from * 1e6)) & (ts <= round(t_to * 1e6)))
    j = nearest(truth.t_us, ts[window])
    paired = np.abs(truth.t_us[j] - ts[window]) <= round(MATCH_TOLERANCE_S * 1e6)
    window, j = window[paired], j[paired]
    pos_err = np.linalg.norm(truth.position[j] - log.vec("ground_setpoint", "pos_d", 3)[window], axis=1)
    att_err = np.degrees(wrap(truth.eta[j] - log.vec("ground_setpoint", "eta_d", 3)[window]))
    p_rms, p_max = _rms_max(pos_err)
    att = [_rms_max(att_err[:, i]) for i in range(3)]
    return {"position_rms_m": p_rms, "position_max_m": p_max,
            "attitude_rms_deg": {a: att[i][0] for i, a in enumerate(AXES)},
            "attitude_max_deg": {a: att[i][1] for i, a in enumerate(AXES)},
            "scored_samples": int(len(window))}


# ---------------------------------------------------------------------------- per scenario
def tunnel_metrics(log: RunLog, truth: Truth, exp: Experiment, sitl: dict) -> dict:
    """Clearance from the world; the least |roll| of the truth while its x is inside the tunnel."""
    x0, x1 = exp.notes["tunnel_x"]
    inside = (truth.position[:, 0] >= x0) & (truth.position[:, 0] <= x1)
    roll = np.degrees(np.abs(truth.eta[inside, 0]))
    return {"tunnel_min_clearance_m": sitl.get("tunnel_min_clearance_m"),
            "tunnel_min_roll_deg": float(roll.min()) if roll.size else None}


def mass_settle_time(t: np.ndarray, mass: np.ndarray, m_true: float, t_attach: float) -> float | None:
    """Time from the attach until the estimate enters the 5 % band for good (None if it never does)."""
    after = t >= t_attach
    if not after.any():
        return None
    within = np.abs(mass[after] - m_true) <= MASS_BAND * m_true
    if not within[-1]:
        return None
    outside = np.flatnonzero(~within)
    first_for_good = outside[-1] + 1 if outside.size else 0
    return float(t[after][first_for_good] - t_attach)


def pickup_metrics(log: RunLog, truth: Truth, exp: Experiment, sitl: dict) -> dict:
    m_true, attach = sitl.get("mass_true_kg"), sitl.get("payload_attached_s")
    out = {"mass_true_kg": m_true, "mass_initial_kg": sitl.get("mass_initial_kg"),
           "mass_estimate_kg": None, "mass_settle_s": None,
           "payload_attached_s": attach, "mass_settle_band": MASS_BAND}
    if log.has("ground_estimate"):
        t, m = log.t("ground_estimate"), log.scalar("ground_estimate", "mass_estimate")
        out["mass_estimate_kg"] = float(m[-1])
        if m_true is not None and attach is not None:
            out["mass_settle_s"] = mass_settle_time(t, m, float(m_true), float(attach))
    return out


def _mean_in(t: np.ndarray, values: np.ndarray, window) -> float | None:
    sel = (t >= window[0]) & (t <= window[1])
    return float(np.mean(values[sel])) if sel.any() else None


def drilling_metrics(log: RunLog, truth: Truth, exp: Experiment, sitl: dict) -> dict:
    """Over exp.notes['force_window'] (run time, s; the force phase after its ramp): the command
    is the mean mu_y of the setpoints; the achieved force sitl.json ``force_achieved_N`` if the
    world gives it, else the mean of its ``board_force`` samples (t, normal force N)."""
    window = exp.notes.get("force_window")
    cmd = achieved = None
    source = "sitl.json force_achieved_N"
    if window is not None:
        cmd = _mean_in(log.t("ground_setpoint"), log.vec("ground_setpoint", "mu", 3)[:, 1], window)
    if sitl.get("force_achieved_N") is not None:
        achieved = float(sitl["force_achieved_N"])
    elif window is not None and sitl.get("board_force"):
        board = np.asarray(sitl["board_force"], dtype=float).reshape(-1, 2)
        achieved = _mean_in(board[:, 0], board[:, 1], window)
        source = "sitl.json board_force, mean over force_window"
    return {"force_cmd_N": cmd, "force_achieved_N": achieved, "force_achieved_source": source,
            "force_window_s": list(window) if window is not None else None}


SCENARIO_METRICS: dict[str, Callable[[RunLog, Truth, Experiment, dict], dict]] = {
    "tunnel": tunnel_metrics, "pickup": pickup_metrics, "drill-guided": drilling_metrics,
    **{name: work_metrics for name in WORK_EXPERIMENTS}}     # chapter 5's: ground/work/scoring.py


# ---------------------------------------------------------------------------- loop timing
def timing_metrics(timing: RunLog) -> dict:
    """From the timing file (wall clock): the firmware's own cycle statistics (its last report)
    and overruns; percentiles of the ground's cycle time."""
    out: dict = {"firmware_cycle_us": None, "firmware_overruns": None, "ground_cycle_us": None}
    if timing.has("firmware_cycle"):
        last = timing.last("firmware_cycle")
        out["firmware_cycle_us"] = {k: last[f"cycle_{k}_s"] * 1e6 for k in ("p50", "p99", "max")}
        out["firmware_overruns"] = int(last["overruns"])
    if timing.has("ground_cycle"):
        cycle = timing.scalar("ground_cycle", "cycle_s") * 1e6
        out["ground_cycle_us"] = {"p50": float(np.percentile(cycle, 50)), "p99": float(np.percentile(cycle, 99)),
                                  "max": float(cycle.max())}
    return out


def mocap_metrics(log: RunLog) -> dict:
    """The ground loop's mocap counters (its last report): samples missing, cycles late, samples
    dropped as invalid (ground/mocap_input.py), restarts of the position loop after a gap."""
    keys = {"ground_mocap_missing": "missing_mocap", "ground_mocap_late": "late",
            "ground_mocap_rejected": "rejected_mocap", "ground_loop_restarts": "loop_restarts"}
    if not log.has("ground_timing"):
        return dict.fromkeys(keys)
    last = log.last("ground_timing")
    return {k: int(last[field]) if field in last else None for k, field in keys.items()}


def failure(log: RunLog, summary: dict) -> str | None:
    """Why the run cannot be scored as a flight of its scenario, or None (see the module docstring)."""
    if not summary["scored_samples"] or summary["position_rms_m"] is None:
        t_end = max(log.t("ground_setpoint")[-1], log.t("vehicle_truth")[-1])
        return (f"no samples to score between {summary['score_from_s']:g} and {summary['score_to_s']:g} s "
                f"(the log ends at {t_end:.2f} s: was the logger stopped?)")
    if not log.has("firmware_telemetry"):
        return "no firmware telemetry in the log: whether the vehicle armed cannot be told"
    if not np.any(log.scalar("firmware_telemetry", "armed")):
        arm_failed = [text for _, text in log.events if "ARM FAILED" in text]
        return "the vehicle never armed" + (f" ({arm_failed[0].split(' ', 1)[1]})" if arm_failed else "")
    return None


def failed_summary(exp: Experiment, seed: int, wall_s: float, reason: str) -> dict:
    """The summary of a run folder that could not be scored at all (no log, no sitl.json)."""
    return {"scenario": exp.name, "seed": int(seed), "wall_s": float(wall_s), "score_from_s": exp.score_from,
            "score_to_s": exp.score_to, "position_rms_m": None, "scored_samples": 0, "failure": reason}


def summarise(run_dir: Path, exp: Experiment, seed: int, wall_s: float) -> dict:
    """The metrics of the run in ``run_dir`` (see the module docstring); SummaryError if unscorable."""
    run_dir = Path(run_dir)
    log = read_log(run_dir / "log.ulg")
    sitl = read_sitl(run_dir / "sitl.json")
    if (run_dir / "vision.json").is_file():      # the ground vision process's record (ground/vision/service.py)
        sitl["vision"] = json.loads((run_dir / "vision.json").read_text())
    timing_path = run_dir / TIMING_FILE
    timing = timing_metrics(read_log(timing_path, required=())) if timing_path.is_file() else None
    truth = Truth(log)
    tracking = tracking_errors(log, truth, exp.score_from, exp.score_to)
    sim_s, sim_wall = sitl.get("sim_s"), sitl.get("wall_s")
    contacts = sitl.get("contacts")
    summary = {
        "scenario": exp.name, "vehicle": log.info.get("vehicle"), "seed": int(seed), "sim_s": sim_s, "wall_s": float(wall_s),
        "real_time_factor": (sim_s / sim_wall) if sim_s is not None and sim_wall else None,
        "score_from_s": exp.score_from, "score_to_s": exp.score_to, "match_tolerance_s": MATCH_TOLERANCE_S,
        **tracking, "pitch_rms_deg": tracking["attitude_rms_deg"]["pitch"],
        **smoothness_metrics(truth.t_us * 1e-6, truth.thrusts, truth.body_rates, exp.score_from, exp.score_to),
        "contacts": unplanned_contacts(contacts, exp),
        "contacts_field": f"sitl.json {CONTACTS_FIELD} + ground contacts that were no landing",
        **mocap_metrics(log),
        "timing": timing,
        "links": sitl.get("links"),
        "events": len(log.events),
    }
    if log.has("logger_stats"):
        summary["logger"] = {k: int(v) for k, v in log.last("logger_stats").items() if k != "timestamp"}
    metrics = SCENARIO_METRICS.get(exp.name)
    if metrics is not None:
        summary.update(metrics(log, truth, exp, sitl))
    if log.has("vt_estimate"):          # a vector-thrust vehicle: its estimates and power (ground/vt_summary.py)
        from .vt_summary import vt_metrics
        summary.update(vt_metrics(log, truth, exp, sitl))
    summary["failure"] = failure(log, summary)
    return summary
