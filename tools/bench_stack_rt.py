"""Benchmark: the firmware's 300 Hz cycle inside the whole stack running in real time.

The circle for ``DURATION`` s of sim time at 1x real time (no lockstep: the world paces itself,
each program runs on its own monotonic clock, all four processes and the load of the machine
beside them), twice: the firmware as deployed on the vehicle (tools/deploy's unit: SCHED_FIFO at
its default priority, pinned to the last CPU), and as an ordinary process under the default
scheduler.  Figures, from the firmware's own cycle statistics as the run's timing file holds them
(ground/summary.py ``timing``), for the deployed run:

* ``firmware_rt_stack_us_p99``: the p99 of the cycle's compute time (wall clock from its start to
  its end, so a preemption counts) over the firmware's last window (3000 cycles, the final 10 s of
  the run); ``firmware_rt_stack_us_p99_worst``: the largest p99 any report of the run gave (each
  over the 3000 cycles before it).
* ``firmware_rt_stack_overrun_pct``: cycles whose compute time exceeded the 1/300 s period, as a
  share of the cycles of the run (300 Hz times the world's sim seconds).

and the same three with ``_normal`` appended for the ordinary process: what the other programs and
the machine's load cost a loop that the scheduler does not protect.  Where SCHED_FIFO is refused
(no CAP_SYS_NICE) the firmware says so on the radio and runs unprotected: ``firmware_rt_stack_fifo``
says whether it had it.

Two runs (60 s of wall clock each): real-time figures, to be read with the load average printed beside them.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

from firmware.app import LOOP_HZ
from ground.launcher import launch
from ground.logger import TIMING_FILE
from ground.summary import read_log
from tools.deploy.unit import FirmwareConfig

DURATION = 60.0


def _one(firmware_rt: tuple[int, int] | None) -> dict:
    with tempfile.TemporaryDirectory(prefix="arcflight-bench-rt-") as tmp:
        out = Path(tmp) / "circle-rt"
        s = launch("circle", seed=1, duration=DURATION, out=out, quiet=True, realtime=1.0, firmware_rt=firmware_rt)
        sitl = json.loads((out / "sitl.json").read_text())
        timing = read_log(out / TIMING_FILE, required=())
        windows = timing.scalar("firmware_cycle", "cycle_p99_s") * 1e6 if timing.has("firmware_cycle") else []
        refused = "no real-time priority" in (out / "firmware.log").read_text(errors="replace") \
            if (out / "firmware.log").exists() else None
    t = s.get("timing") or {}
    cycles = LOOP_HZ * sitl["sim_s"]
    overruns = t.get("firmware_overruns")
    return {"firmware_rt_stack_us_p99": (t.get("firmware_cycle_us") or {}).get("p99", float("nan")),
            "firmware_rt_stack_us_p99_worst": float(max(windows)) if len(windows) else float("nan"),
            "firmware_rt_stack_overrun_pct": 100.0 * overruns / cycles if overruns is not None else float("nan"),
            "firmware_rt_stack_rtf": sitl["real_time_factor"],
            "firmware_rt_stack_load_avg": os.getloadavg()[0], "refused": refused}


def run() -> dict:
    deployed = FirmwareConfig()
    fifo = _one((deployed.rt_priority, (os.cpu_count() or 1) - 1))
    normal = _one(None)
    figures = {k: v for k, v in fifo.items() if k != "refused"}
    figures["firmware_rt_stack_fifo"] = fifo["refused"] is False
    figures.update({f"{k}_normal": v for k, v in normal.items() if k not in ("refused", "firmware_rt_stack_rtf")})
    return figures
