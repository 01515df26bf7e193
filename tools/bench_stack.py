"""Benchmark: the whole stack in SITL lockstep (physics 1200 Hz, firmware 300 Hz, ground 120 Hz,
MAVLink through the emulated 115200-baud radio), flying the circle.

Figures: ``stack_rtf`` (sim seconds per wall second of the world's run, median of
runs), ``ground_cycle_us_p99`` and the firmware's cycle figures as the programs
measured them in the run, and ``mocap_to_actuator_ms`` (median and p99): from a
mocap capture to the first actuator command computed from the setpoint that
answers it, measured by the world on the emulated links (sitl.json), and beside it
``mocap_to_actuator_floor_ms``, the modelled chain's floor computed from the params
(tools/latency_floor.py: the sum of its terms with no queueing anywhere).
"""
from __future__ import annotations

import json
import statistics
import tempfile
from pathlib import Path

from ground.launcher import launch
from tools.latency_floor import floor_terms

RUNS = 3
DURATION = 12.0


def run() -> dict:
    rtf, g99, f50, f99, lat50, lat99 = [], [], [], [], [], []
    with tempfile.TemporaryDirectory(prefix="arcflight-bench-") as tmp:
        for k in range(RUNS):
            out = Path(tmp) / f"circle-{k}"
            s = launch("circle", seed=1, duration=DURATION, out=out, quiet=True)
            sitl = json.loads((out / "sitl.json").read_text())
            rtf.append(sitl["sim_s"] / sitl["wall_s"])
            t = s.get("timing") or {}
            g99.append(t.get("ground_cycle_us", {}).get("p99", float("nan")))
            f50.append(t.get("firmware_cycle_us", {}).get("p50", float("nan")))
            f99.append(t.get("firmware_cycle_us", {}).get("p99", float("nan")))
            lat = sitl.get("mocap_to_actuator_ms") or {}
            lat50.append(lat.get("p50", float("nan")))
            lat99.append(lat.get("p99", float("nan")))
    med = statistics.median
    return {"stack_rtf": med(rtf), "stack_rtf_runs": len(rtf), "ground_cycle_us_p99": med(g99),
            "stack_firmware_cycle_us_p50": med(f50), "stack_firmware_cycle_us_p99": med(f99),
            "mocap_to_actuator_ms": med(lat50), "mocap_to_actuator_floor_ms": floor_terms()["floor"],
            "mocap_to_actuator_ms_p99": med(lat99)}
