"""Chapter 5's metrics of a run (summary.json of ``contact-force``, ``drill``, ``screw``).

From the run's log (ground/logger.py: ``ground_work`` of the mission, ``board_wrench`` of the
board's F/T sensor, ``vehicle_truth``, ``firmware_telemetry``) and sitl.json's ``work`` (the
world's own record of every hole and screw):

* ``holes`` (drill) / ``screws`` (screw): one object per operation's mark, in flight order:
  ``mark``, ``position_error_mm`` (on the board plane, from the mark: the world's record of
  where the hole started), ``depth_mm``, ``through`` / ``seated``, ``time_s`` (the record's
  start of cutting or bite to breakthrough or seating), and this flight's ``force_error_rms_N``
  and ``roll_dev_contact_deg``; a mark with no record: depth 0, not through, times None;
  ``stopped``: why the operation ended without its work (the reason of the mission's retreat or
  return event: "vision lost before the touch", "no vision target: ...", "no contact"), else None;
* ``force_cmd_N``: the steady push commanded (the profile's work force; contact-force: its
  largest step), ``force_error_rms_N`` / ``force_error_rms_pct``: the F/T sensor's push
  (-F^s_z) minus the command F_d (in N / relative to that F_d), RMS over every steady-contact
  window: the samples from
  STEADY_AFTER s after F_d reaches a level it then holds, until STEADY_GUARD s before it
  leaves it, while the tip touches (windows shorter than STEADY_MIN are left out);
* ``roll_dev_contact_deg`` (max) and ``roll_dev_contact_rms_deg``: the true roll minus phi_d
  from each touch until CONTACT_TAIL s after the retreat starts (the bit leaves its hole);
* contact-force: ``force_steps``, per step the commanded F_d, Figure 5.4's
  K_z (z^t - z_d^t) and the measured push (means over the step's steady window);
* ``attitude_arc_inertia_adapted``: whether the firmware's Theta_hat_L moved in its inertia
  entries (False: the disturbance-only ARC of 5.4.1 flew).
"""
from __future__ import annotations

import re

import numpy as np

from .mission import Phase
from .vision_scoring import vision_metrics

STEADY_AFTER = 0.5    # s after F_d settles at a level
STEADY_GUARD = 0.1    # s before it leaves it
STEADY_MIN = 0.3      # s: shorter windows are not steady
CONTACT_TAIL = 0.5    # s after the retreat starts


def _runs(t: np.ndarray, mask: np.ndarray) -> list[tuple[int, int]]:
    """Index ranges [a, b) of the runs of True in ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


class WorkLog:
    """The mission's samples, by flight."""

    def __init__(self, log):
        self.t = log.t("ground_work")
        self.flight = log.scalar("ground_work", "flight").astype(int)
        self.phase = log.scalar("ground_work", "phase").astype(int)
        self.touch = log.scalar("ground_work", "touch").astype(bool)
        self.force = log.scalar("ground_work", "force_cmd")
        self.force_law = log.scalar("ground_work", "force_law")
        self.tip = log.vec("ground_work", "tip_t", 3)
        self.tip_d = log.vec("ground_work", "tip_d_t", 3)
        self.roll_d = log.scalar("ground_work", "roll_d")

    def steady_windows(self, k: int) -> list[tuple[float, float, float]]:
        """(from, to, F_d) of flight k's steady pushes (module docstring)."""
        sel = (self.flight == k) & (self.phase == int(Phase.WORK)) & (self.force > 0.0)
        out = []
        idx = np.flatnonzero(sel)
        if idx.size == 0:
            return out
        f = self.force
        # runs of a constant force level inside the flight's WORK phase
        level_change = np.concatenate(([True], np.abs(np.diff(f[idx])) > 1e-9))
        starts = np.flatnonzero(level_change)
        for a, b in zip(starts, list(starts[1:]) + [idx.size]):
            t0, t1 = self.t[idx[a]] + STEADY_AFTER, self.t[idx[b - 1]] - STEADY_GUARD
            if t1 - t0 >= STEADY_MIN and np.all(np.diff(idx[a:b]) == 1):
                out.append((float(t0), float(t1), float(f[idx[a]])))
        return out

    def contact_span(self, k: int) -> tuple[float, float] | None:
        """From flight k's touch (the first WORK sample) to CONTACT_TAIL after its retreat starts."""
        work = np.flatnonzero((self.flight == k) & (self.phase == int(Phase.WORK)))
        retract = np.flatnonzero((self.flight == k) & (self.phase == int(Phase.RETRACT)))
        if work.size == 0:
            return None
        end = self.t[retract[0]] + CONTACT_TAIL if retract.size else self.t[work[-1]]
        return float(self.t[work[0]]), float(end)


def _push(log) -> tuple[np.ndarray, np.ndarray]:
    """(t, the push -F^s_z, N) of the board's sensor."""
    return log.t("board_wrench"), -log.scalar("board_wrench", "force[2]")


def _in(t, a, b):
    return (t >= a) & (t <= b)


def _rms(x) -> float | None:
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def _record_for(records: list[dict], mark: str, key: str) -> dict:
    for r in records:
        if r.get("mark") == mark:
            return {"mark": mark, "position_error_mm": r["position_error_mm"], "depth_mm": r["depth_mm"],
                    key: bool(r[key]), "time_s": r["time_s"]}
    return {"mark": mark, "position_error_mm": None, "depth_mm": 0.0, key: False, "time_s": None}


def _stopped(log, mark: str) -> str | None:
    """Why operation ``mark`` ended without its work, from the mission's events: the reason of its
    first retreat or return that was not the work's end ("vision lost before the touch", ...)."""
    for _, text in log.events:
        found = re.search(rf"\b{re.escape(mark)} (?:RETRACT|RETURN) \((.+)\)", text)
        if found and found.group(1) != "done":
            return found.group(1)
    return None


def work_metrics(log, truth, exp, sitl: dict) -> dict:
    """The chapter-5 fields of summary.json (module docstring)."""
    mission = exp.mission
    work = WorkLog(log)
    t_ft, push = _push(log) if log.has("board_wrench") else (np.zeros(0), np.zeros(0))
    t_truth = truth.t_us * 1e-6
    errors, relative, per_op, devs = [], [], [], []
    for k, op in enumerate(mission.ops):
        err_k = []
        for t0, t1, f in work.steady_windows(k):
            sel = _in(t_ft, t0, t1)
            err_k += (push[sel] - f).tolist()
            relative += ((push[sel] - f) / f).tolist()
        span = work.contact_span(k)
        dev_k = []
        if span is not None:
            sel = _in(t_truth, *span)
            dev_k = np.degrees(np.abs(truth.eta[sel, 0] - op.roll)).tolist()
        errors += err_k
        devs += dev_k
        per_op.append({"force_error_rms_N": _rms(err_k), "roll_dev_contact_deg": max(dev_k) if dev_k else None,
                       "touched": span is not None})
    kind = exp.notes.get("operation")
    force_cmd = max((w[2] for k in range(len(mission.ops)) for w in work.steady_windows(k)), default=None)
    rel = _rms(relative)
    out = {"force_cmd_N": force_cmd, "force_error_rms_N": _rms(errors),
           "force_error_rms_pct": None if rel is None else 100.0 * rel,
           "roll_dev_contact_deg": max(devs) if devs else None, "roll_dev_contact_rms_deg": _rms(devs),
           "ft_samples": int(t_ft.size), "operations_touched": sum(p["touched"] for p in per_op),
           "attitude_arc_inertia_adapted": _inertia_adapted(log)}
    records = (sitl.get("work") or {}).get("records", [])
    if kind in ("drill", "screw"):
        key, name = ("through", "holes") if kind == "drill" else ("seated", "screws")
        out[name] = [{**_record_for(records, op.mark, key), **{k: v for k, v in p.items() if k != "touched"},
                      "stopped": _stopped(log, op.mark)} for op, p in zip(mission.ops, per_op)]
        out["records_off_mark"] = [r for r in records if r.get("mark") not in {op.mark for op in mission.ops}]
    if getattr(exp, "vision", False):
        out["vision"] = vision_metrics(work, exp, sitl)
    if kind == "press":
        out["force_steps"] = _steps(work, t_ft, push)
        out["records"] = records        # nothing may be cut: the spindle is off
    return out


def _steps(work: WorkLog, t_ft, push) -> list[dict]:
    steps = []
    for t0, t1, f in work.steady_windows(0):
        sel = _in(work.t, t0, t1)
        meas = push[_in(t_ft, t0, t1)]
        law = float(np.mean(work.force_law[sel])) if sel.any() else None
        m = float(np.mean(meas)) if meas.size else None
        steps.append({"force_cmd_N": f, "force_law_N": law, "force_measured_N": m,
                      "error_pct": None if m is None else 100.0 * (m - f) / f,
                      "z_t_ptp_mm": float(np.ptp(work.tip[sel, 2]) * 1000.0) if sel.any() else None,
                      "z_d_t_mm": float(np.mean(work.tip_d[sel, 2]) * 1000.0) if sel.any() else None,
                      "window_s": [t0, t1]})
    return steps


def _inertia_adapted(log) -> bool | None:
    if not log.has("firmware_telemetry"):
        return None
    theta = log.vec("firmware_telemetry", "theta_hat_L", 9)
    armed = log.scalar("firmware_telemetry", "armed").astype(bool)
    if not armed.any():
        return None
    return bool(np.ptp(theta[armed, :6], axis=0).max() > 0.0)
