"""Where a drill-vision run's error comes from: ``python -m tools.vision_run_errors RUN [--latency-ms 6]``.

From a run folder (log.ulg, vision.json, sitl.json), per mark:

* the vision estimates' error against the true mark (where the world drew it) in the face's plane:
  mean and 1 sigma per axis (x^e along the face, z^e up it), over the frames with the arm still;
* the error the camera pose alone gives: the true mark seen from the true camera pose (the plant's
  body pose and arm angle, vehicle_truth) back-projected from the pose the vision process used --
  its PoseHistory as it is now (ground/vision/pose_history.py) on the mocap samples delivered by the exposure
  (``--latency-ms``, params/sensors/default.yaml's mocap latency) and the arm angle it was commanded
  (ground_work) -- with its correlation to the estimates' error: near 1, the pose is the error;
* the commanded arm angle's largest difference from the plant's over those frames;
* at each APPROACH: the disturbance the law engaged with (the event's F_Delta), the one the ARC's
  hold met over the last second (-<mu - m^ a_d> - F_g, ground/position_loop.py) and the tip's mean
  offset across the target in the approach (ground_work tip_t): (engaged - hold) / K_x predicts it.

Written to find why drill-vision's mark_2 hole missed (docs/vision.md).
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

import numpy as np
from pyulog import ULog

from firmware.frames import rot_from_quat
from ground.vision.pose_history import PoseHistory
from params import load_vehicle
from params.camera_mount import camera_pose_from_body
from params.camera_schema import load_camera
from params.physics import GRAVITY

VEHICLE = "hquad_drill"


def _row(d, i, name: str, n: int) -> np.ndarray:
    return np.array([d[f"{name}[{k}]"][i] for k in range(n)])


def pose_errors(run: Path, latency_us: float) -> dict:
    """Per mark: the estimates' error, the pose-only error and their correlation, the arm angle's difference."""
    u = ULog(str(run / "log.ulg"))
    d = {x.name: x.data for x in u.data_list}
    vt, mp, gw = d["vehicle_truth"], d["mocap_pose"], d["ground_work"]
    records = json.loads((run / "vision.json").read_text())["records"]
    face_y = 1.0                                   # the board scene's face (params/scenes/board.yaml)
    truth = {k: np.array([p[0], face_y, 1.0 + p[1]])
             for k, p in json.loads((run / "sitl.json").read_text())["camera"]["marks"].items()}
    veh, cam = load_vehicle(VEHICLE), load_camera("camera")
    rows: dict[str, list] = {k: [] for k in truth}
    for r in records:
        if r["target"] is None:
            continue
        t_us = r["t_exposure_ns"] // 1000
        i = int(np.searchsorted(vt["timestamp"], t_us))
        if i < 1 or i >= len(vt["timestamp"]) or abs(vt["manipulator_angle"][i] - vt["manipulator_angle"][i - 1]) > 1e-5:
            continue                               # the arm moving: another error, not this one's
        est = np.array(r["target"])
        name = min(truth, key=lambda k: np.linalg.norm(truth[k] - est))
        h = PoseHistory()
        j = int(np.searchsorted(mp["timestamp"], t_us - latency_us, side="right"))
        for k in range(max(j - 30, 0), j):
            h.add({"t_ns": int(mp["timestamp"][k]) * 1000, "position": _row(mp, k, "position", 3),
                   "quat": _row(mp, k, "quat", 4)})
        used = h.at(r["t_exposure_ns"])
        if used is None:
            continue
        q_true = float(vt["manipulator_angle"][i])
        q_cmd = float(gw["manipulator"][max(int(np.searchsorted(gw["timestamp"], t_us)) - 1, 0)])
        r_c, p_c = camera_pose_from_body(cam, veh.manipulator, q_true, rot_from_quat(_row(vt, i, "quat", 4)),
                                         _row(vt, i, "position", 3))
        ray_c = r_c.T @ (truth[name] - p_c)
        r_g, p_g = camera_pose_from_body(cam, veh.manipulator, q_cmd, *used)
        ray = r_g @ (ray_c / ray_c[2])
        pred = p_g + (face_y - p_g[1]) / ray[1] * ray - truth[name]
        rows[name].append(((est - truth[name])[[0, 2]] * 1e3, pred[[0, 2]] * 1e3, np.degrees(q_cmd - q_true)))
    out = {}
    for name, rs in rows.items():
        if len(rs) < 3:
            continue
        e, p = np.array([x[0] for x in rs]), np.array([x[1] for x in rs])
        out[name] = {"frames": len(rs), "error_mean_mm": e.mean(0).round(3).tolist(), "error_sigma_mm": e.std(0).round(3).tolist(),
                     "pose_error_sigma_mm": p.std(0).round(3).tolist(),
                     "correlation": [round(float(np.corrcoef(e[:, k], p[:, k])[0, 1]), 3) for k in (0, 1)],
                     "residual_sigma_mm": (e - p).std(0).round(3).tolist(),
                     "arm_cmd_minus_true_deg_max": round(float(max(abs(x[2]) for x in rs)), 4)}
    return out


def hold_offsets(run: Path, k_x: float) -> list[dict]:
    """At each APPROACH event: the engaged F_Delta, the hold's, and the tip's offset across X^t after it."""
    u = ULog(str(run / "log.ulg"))
    d = {x.name: x.data for x in u.data_list}
    sp, ge, gw = d["ground_setpoint"], d["ground_estimate"], d["ground_work"]
    out = []
    for m in u.logged_messages:
        found = re.search(r"(\S+) APPROACH \(mass ([\d.]+) kg, F_Delta \[([^\]]+)\] N\)", m.message)
        if not found:
            continue
        t = m.timestamp * 1e-6
        sel = np.flatnonzero((sp["timestamp"] * 1e-6 > t - 1.0) & (sp["timestamp"] * 1e-6 <= t))
        mu = np.array([_row(sp, i, "mu", 3) for i in sel]).mean(0)
        acc = np.array([_row(sp, i, "acc_d", 3) for i in sel]).mean(0)
        mass = float(np.mean(ge["mass_estimate"][sel]))
        hold = -(mu - mass * acc) + np.array([0.0, 0.0, mass * GRAVITY])
        engaged = np.array([float(x) for x in found.group(3).split(",")])
        after = np.flatnonzero((gw["timestamp"] * 1e-6 > t + 1.0) & (gw["timestamp"] * 1e-6 < t + 2.0))
        out.append({"mark": found.group(1), "t_s": round(t, 3), "engaged_N": engaged.round(4).tolist(),
                    "hold_N": hold.round(4).tolist(), "predicted_x_mm": round((hold[0] - engaged[0]) / k_x * 1e3, 2),
                    "tip_x_mm": round(float(np.mean(gw["tip_t[0]"][after])) * 1e3, 2)})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.vision_run_errors", description=__doc__.split("\n\n")[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("--latency-ms", type=float, default=6.0, help="mocap latency (params/sensors/default.yaml)")
    ap.add_argument("--k-x", type=float, default=30.0, help="the impedance law's K_x, N/m (params/gains)")
    a = ap.parse_args(argv)
    print(json.dumps({"pose": pose_errors(a.run, a.latency_ms * 1e3), "approach": hold_offsets(a.run, a.k_x)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
