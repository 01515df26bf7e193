"""Did the vehicle end safe?  A fault run's pass criteria, measured on the sim's truth in its log.

:func:`judge` reads ``<run>/log.ulg`` (vehicle_truth at 120 Hz, firmware_telemetry, ground_timing,
the logged messages: the firmware's and the ground's reports) and ``<run>/sitl.json`` (when each fault
was injected, the links' counters, the scene contacts), measures from the fault's sim time T
(:func:`measure`) and checks the fault's criteria (:data:`CRITERIA`, docs/faults.md):

* ``motors_off_s`` -- T to the first truth sample with every rotor below 5 % of its hover thrust (the
  limit of tests/test_watchdog_stack.py); ``max_tilt_deg`` -- the largest angle between the body's
  thrust axis and the vertical from T to touch-down; ``touchdown_speed_m_s`` -- the descent speed
  just before the first ground contact after T; ``excursion_m`` -- the largest horizontal distance
  from the position at T (a fly-away); ``climb_m`` -- the largest height above that at T;
  ``altitude_loss_m`` -- the lowest height below it before the scenario's landing;
* ``landed_at_end`` -- the vehicle stands still on the ground when the run ends; ``motors_off_at_end``;
* ``reported_s`` -- T to the first report (a logged message) that names the failure;
* ``touched_after_fault`` -- a tool mission's tip touched the surface after T (ground_work's touch);
* counters -- what the programs refused or missed since T (telemetry and ground_timing deltas);
* ``programs_ok`` -- every program the fault did not stop ended with exit 0 (no loop crashed);
* the logger killed: ``log_readable`` (pyulog reads it) and ``log_gap_s``, the fault's time minus the
  log's last truth sample (the logger writes a sample HOLD_S behind the newest, and flushes every 1 s
  of log time).
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pyulog import ULog

from firmware.commander import Limits
from firmware.hal.maestro_settings import SERIAL_TIMEOUT_S
from params import hover_thrust, load_vehicle, standing_height
from params.faults import Fault

from .logger import HOLD_S
from .summary import LANDING_SPEED_MAX
from .vehicle_link import VEHICLE_LOST_S

OFF_FRACTION = 0.05          # a rotor below 5 % of its hover thrust is off
TRUTH_S, FRAME_S = 1 / 120, 1 / 300
LEVEL_DEG = 15.0             # a failsafe descent or a held hover stays within this tilt
DRIFT_M = 0.5                # ... and within this horizontal distance of where the fault found it
GROUND_M = 0.02              # touch-down: the body within 2 cm of its standing height
STILL_M_S = 0.2              # landed: slower than this at the end
COUNTERS = {"firmware_telemetry": ("radio_parse_errors", "uplink_bad_signature", "uplink_unsigned"),
            "ground_timing": ("missing_mocap", "rejected_mocap", "loop_restarts")}


def _ds(ulog: ULog, name: str):
    try:
        return ulog.get_dataset(name).data
    except (KeyError, IndexError, ValueError):
        return None


def measure(out: Path, fault_t: float, vehicle: str, landing_from: float | None = None) -> dict:
    """The numbers of the module docstring for a fault injected at ``fault_t`` s (sim)."""
    v = load_vehicle(vehicle)
    ulog = ULog(str(out / "log.ulg"))
    truth = _ds(ulog, "vehicle_truth")
    if truth is None:
        return {"error": "no vehicle_truth in the log"}
    t = truth["timestamp"] * 1e-6
    n_rotor = sum(1 for k in truth if k.startswith("thrusts["))
    thrusts = np.array([truth[f"thrusts[{i}]"] for i in range(n_rotor)]).T
    pos = np.array([truth[f"position[{i}]"] for i in range(3)]).T
    vel = np.array([truth[f"velocity[{i}]"] for i in range(3)]).T
    qx, qy = truth["quat[1]"], truth["quat[2]"]
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy), -1.0, 1.0)))
    after = t >= fault_t
    if not after.any():
        return {"error": f"the log ends at {t[-1]:.2f} s, before the fault at {fault_t:g} s"}
    i0 = int(np.argmax(after))
    z_rest, hover_each = standing_height(v), hover_thrust(v) / n_rotor
    m: dict = {"t_fault_s": fault_t, "height_at_fault_m": float(pos[i0, 2] - z_rest)}
    off = np.flatnonzero(after & (thrusts.max(axis=1) < OFF_FRACTION * hover_each))
    m["motors_off_s"] = float(t[off[0]] - fault_t) if off.size else None
    low = np.flatnonzero(after & (pos[:, 2] <= z_rest + GROUND_M))
    airborne = pos[i0, 2] > z_rest + GROUND_M
    i_touch = int(low[0]) if low.size and airborne else len(t) - 1
    m["touchdown_s"] = float(t[i_touch] - fault_t) if low.size and airborne else None
    m["touchdown_speed_m_s"] = (float(max(0.0, -vel[max(i0, i_touch - 6):i_touch + 1, 2].min()))
                                if m["touchdown_s"] is not None else None)
    m["max_tilt_deg"] = float(tilt[i0:i_touch + 1].max())
    m["excursion_m"] = float(np.hypot(*(pos[i0:, :2] - pos[i0, :2]).T).max())
    m["climb_m"] = float(pos[i0:, 2].max() - pos[i0, 2])
    upto = t <= (landing_from if landing_from is not None else t[-1])
    m["altitude_loss_m"] = float(pos[i0, 2] - pos[after & upto, 2].min()) if (after & upto).any() else 0.0
    m["landed_at_end"] = bool(pos[-1, 2] <= z_rest + 0.05 and np.linalg.norm(vel[-1]) < STILL_M_S)
    m["motors_off_at_end"] = bool(thrusts[-1].max() < OFF_FRACTION * hover_each)
    m["messages"] = [(round(msg.timestamp * 1e-6, 3), msg.message) for msg in ulog.logged_messages
                     if msg.timestamp * 1e-6 >= fault_t - 0.05][:12]
    work = _ds(ulog, "ground_work")
    if work is not None:          # a tool mission: did the tool touch after T
        m["touched_after_fault"] = bool(np.any(work["touch"][work["timestamp"] * 1e-6 >= fault_t]))
    for topic, names in COUNTERS.items():
        d = _ds(ulog, topic)
        if d is None:
            continue
        tt = d["timestamp"] * 1e-6
        j = int(np.searchsorted(tt, fault_t))
        for name in names:
            if name in d:
                base = d[name][j - 1] if j > 0 else 0
                m[name] = int(d[name][-1] - base)
    return m


def measure_logger_kill(out: Path, fault_t: float, vehicle: str, sitl: dict) -> dict:
    """The logger killed at ``fault_t``: is its ULog readable, up to when; did the flight end on the ground
    (the world's own final state, sitl.json)."""
    m: dict = {"t_fault_s": fault_t}
    try:
        truth = ULog(str(out / "log.ulg")).get_dataset("vehicle_truth").data
        m["log_readable"], m["log_gap_s"] = True, float(fault_t - truth["timestamp"][-1] * 1e-6)
    except Exception as exc:            # whatever pyulog raises on a broken file is the finding
        m["log_readable"], m["log_error"] = False, f"{type(exc).__name__}: {exc}"
    z = (sitl.get("final_position_m") or [math.nan] * 3)[2]
    m["landed_at_end"] = bool(z <= standing_height(load_vehicle(vehicle)) + 0.05)
    return m


def reported_s(m: dict, words: tuple[str, ...]) -> float | None:
    """T to the first message after T containing one of ``words``."""
    hits = [t for t, text in m.get("messages", []) if t >= m["t_fault_s"] and any(w in text for w in words)]
    return round(hits[0] - m["t_fault_s"], 3) if hits else None


def _watchdog_limit(vehicle: str) -> float:
    """Motors off after the firmware stops: the Maestro's serial timeout, a frame, the truth's period and
    three motor time constants (tests/test_watchdog_stack.py's bound)."""
    return SERIAL_TIMEOUT_S + FRAME_S + 3 * _tau(vehicle) + TRUTH_S + 0.02


def _tau(vehicle: str) -> float:
    return load_vehicle(vehicle).rotors.time_constant


def _le(name, limit):
    return lambda m, ctx: (name, m.get(name), f"<= {limit:g}", m.get(name) is not None and m[name] <= limit)


def _ge(name, limit):
    return lambda m, ctx: (name, m.get(name), f">= {limit:g}", m.get(name) is not None and m[name] >= limit)


def _true(name):
    return lambda m, ctx: (name, m.get(name), "true", bool(m.get(name)))


def _false(name):
    return lambda m, ctx: (name, m.get(name), "false", m.get(name) is False)


def _motors_off(limit_of):
    def check(m, ctx):
        limit = limit_of(ctx)
        return ("motors_off_s", m.get("motors_off_s"), f"<= {limit:.3f}",
                m.get("motors_off_s") is not None and m["motors_off_s"] <= limit)
    return check


def _reported(words, limit):
    def check(m, ctx):
        r = reported_s(m, words)
        return (f"reported '{words[0]}' s", r, f"<= {limit:g}", r is not None and r <= limit)
    return check


def _programs_ok(m, ctx):
    bad = {n: c for n, c in ctx["exit_codes"].items() if n in ("sitl", "firmware", "ground")
           and n != ctx["stopped"] and c not in (0, None)}
    return ("programs_ok", bad or "all 0", "exit 0", not bad)


def _no_contacts(m, ctx):
    n = ctx["unplanned_contacts"]
    return ("unplanned_contacts", n, "== 0", n == 0)


_WATCHDOG = _motors_off(lambda ctx: _watchdog_limit(ctx["vehicle"]))
_FAILSAFE_LANDING = [_le("max_tilt_deg", LEVEL_DEG), _le("touchdown_speed_m_s", LANDING_SPEED_MAX),
                     _le("excursion_m", DRIFT_M), _true("motors_off_at_end")]
#: no attitude: motors idle within ARM_AHRS_TO (then the motor lag), terminated after ahrs_lost (said), and
#: never restarted (the matrix's gaps are longer than ahrs_lost)
_AHRS_LOST = [_motors_off(lambda ctx: Limits().ahrs_timeout + FRAME_S + 3 * _tau(ctx["vehicle"]) + TRUTH_S + 0.02),
              _reported(("KILL",), Limits().ahrs_lost + 0.1), _true("motors_off_at_end"), _le("climb_m", 0.05)]
_HELD = [_le("max_tilt_deg", LEVEL_DEG), _le("excursion_m", DRIFT_M), _true("landed_at_end")]
#: each fault's criteria beyond the common ones (no unplanned contact, no program crashed)
CRITERIA = {
    "firmware-kill": [_WATCHDOG, _reported(("vehicle lost",), VEHICLE_LOST_S + 1.0), _true("landed_at_end")],
    "firmware-hang": [_WATCHDOG, _reported(("vehicle lost",), VEHICLE_LOST_S + 1.0), _true("landed_at_end")],
    "ground-kill": _FAILSAFE_LANDING,
    # written once HOLD_S behind the newest sample, flushed every 1 s of log time
    "logger-kill": [_true("log_readable"), _le("log_gap_s", HOLD_S + 1.0 + TRUTH_S), _true("landed_at_end")],
    # the guide's target goes stale (0.5 s), the approach retreats 0.3 s later (ground/work/mission.py)
    "vision-kill": [_false("touched_after_fault"), _reported(("vision",), 1.5), _true("landed_at_end")],
    "radio-blackout": _FAILSAFE_LANDING + [_reported(("uplink lost", "failsafe"), 8.0)],
    "radio-corrupt": _HELD + [_ge("radio_parse_errors", 1)],
    "radio-latency": _HELD,
    "mocap-dropout": _FAILSAFE_LANDING + [_ge("missing_mocap", 1), _reported(("mocap lost",), 0.5)],
    "mocap-freeze": _FAILSAFE_LANDING + [_ge("rejected_mocap", 1), _reported(("mocap lost",), 0.5)],
    "ahrs-dropout": _AHRS_LOST,
    "ahrs-nan": _AHRS_LOST,
    "ahrs-freeze": _AHRS_LOST,
    "rotor-loss": [_motors_off(lambda ctx: 1.0), _le("climb_m", 0.3), _le("excursion_m", 2.0),
                   _reported(("KILL",), 1.0)],
    "servo-stuck": _HELD,
    "thrust-sag": _HELD + [_le("altitude_loss_m", 0.2)],
}


def judge(out: Path, fault: Fault, vehicle: str, exit_codes: dict, landing_from: float | None = None) -> dict:
    """The fault's checks on the run in ``out``: {fault, measured, checks: [{criterion, measured, limit,
    pass}], pass}."""
    sitl = json.loads((out / "sitl.json").read_text()) if (out / "sitl.json").exists() else {}
    injected = [e for e in (sitl.get("faults") or {}).get("injected", []) if e.get("fault") == fault.text()
                and e.get("did") != "ended"]
    t = injected[0]["t"] if injected else fault.t
    if fault.name == "logger-kill":
        m = measure_logger_kill(out, t, vehicle, sitl)
    else:
        m = measure(out, t, vehicle, landing_from) if (out / "log.ulg").exists() else {"error": "no log"}
    ctx = {"vehicle": vehicle, "fault": fault, "exit_codes": exit_codes, "stopped": fault.kind.process,
           "unplanned_contacts": ((sitl.get("contacts") or {}).get("unplanned_events", 0))}
    checks = []
    if "error" in m or not injected or "error" in injected[0]:
        why = m.get("error") or (injected[0].get("error") if injected else "the world never injected it")
        checks.append({"criterion": "injected and measured", "measured": why, "limit": "", "pass": False})
    else:
        for c in [*CRITERIA[fault.name], _no_contacts, _programs_ok]:
            name, value, limit, ok = c(m, ctx)
            checks.append({"criterion": name, "measured": _round(value), "limit": limit, "pass": bool(ok)})
    return {"fault": fault.text(), "measured": {k: _round(v) for k, v in m.items()}, "checks": checks,
            "pass": all(c["pass"] for c in checks)}


def judge_run(summary: dict, out: Path, exp, faults: tuple[Fault, ...], vehicle: str, exit_codes: dict) -> None:
    """Into ``summary``: ``faults`` (each fault's judgement) and ``failure``: the criteria that failed, or None
    when all passed (the run's own scoring failure, if any, kept as ``scoring_failure``: a fault may end
    the flight before its scored window)."""
    verdicts = [judge(out, f, vehicle, exit_codes, exp.landing_from) for f in faults]
    summary["faults"] = verdicts
    failed = [f"{v['fault']}: {c['criterion']} = {c['measured']} (limit {c['limit']})"
              for v in verdicts for c in v["checks"] if not c["pass"]]
    summary["scoring_failure"] = summary.get("failure")
    summary["failure"] = ("fault criteria failed: " + "; ".join(failed)) if failed else None


def _round(v):
    return round(v, 4) if isinstance(v, float) and math.isfinite(v) else v
