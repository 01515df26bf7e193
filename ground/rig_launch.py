"""Fly one of seed 3.4's rig scenarios in SITL: the rig world, the firmware, the ground, the rig program, the logger.

    python -m ground sitl --scenario rig-hover [--seed 1] [--duration S] [--out DIR]     (make sitl SCENARIO=rig-...)

The launcher's road for a rig scenario (`arcflight sitl` / `python -m ground sitl` hands it here, ground/cli.py): the world is the rig
(``python -m sitl --rig iiwa14``: the quadcopter on the arm's flange through the F/T spring, the rig's
pose on ``mocap/pose``, the scenario's rotor faults), the firmware flies the quad's cascade
(firmware/quad_firmware.py) on its setpoints from the ground over the signed radio
(``python -m ground.quad_flight``), the rig program (``python -m ground.rig``) follows the vehicle with
the arm and owns the safety module, whose kill the ground relays to the firmware's flight
termination.  All of them are lockstep participants of the world; the logger records the bus.

Stopping is the launcher's (:class:`ground.launcher.Run`): every process on SIGTERM and Ctrl-C alike,
and each child if the launcher dies.  The run folder gets summary.json (ground/rig/run_summary.py:
residual force and torque, tracking error, region excursion, safety trips, contacts) and the
scenario's figures like the seed's 3.6-3.10 (ground/rig/figures.py).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

from params.loopback import free_tcp_port
from params.rig_schema import load_region

from .launcher import Run, default_run_dir, prepare_run_dir, radio_signing_args
from .scenarios import build

RIG, REGION = "iiwa14", "iiwa14"
RIG_OUTPUTS = ("rig.json", "rig-truth.npz", "rig-passivity.npz")
END_MARGIN_S = 0.1     # the world runs this much longer than the scenario: the rig program starts a tick late


def launch_rig(scenario: str, seed: int = 1, duration: float | None = None, out: Path | None = None,
               gui: bool = False, realtime: float = 0.0, vehicle: str | None = None, quiet: bool = False,
               signing_key: str | os.PathLike | None = None, links: str | Path = "default",
               sensors: str | None = None, gains: str | None = None) -> dict:
    """Fly the rig scenario ``scenario`` (``duration``: instead of its own); returns the summary (also in
    <out>/summary.json; ``failure`` not None for a run that did not fly).  Lockstep only: the rig program
    and the world keep one clock (``realtime`` > 0 is refused)."""
    from .rig.run_summary import failed_rig_summary, save_rig_figures, summarise_rig
    if realtime > 0:
        raise ValueError("the rig's scenarios run in lockstep (no --realtime)")
    vehicle = vehicle or "quad"
    sc = build(scenario, duration, vehicle)
    out = out or default_run_dir(scenario)
    prepare_run_dir(out)
    for name in RIG_OUTPUTS:
        (out / name).unlink(missing_ok=True)
    fw_signing, ground_signing = radio_signing_args(out, signing_key)
    bus_ep = f"tcp/127.0.0.1:{free_tcp_port()}"
    gains_args = ["--gains", str(gains)] if gains else []
    faults = [f"--rotor-fault={f.rotor},{f.speed_fraction},{f.t_from}" for f in sc.motor_faults]
    run = Run(out)
    wall0 = time.perf_counter()
    try:
        run.start("sitl", ["-m", "sitl", "--vehicle", vehicle, "--rig", RIG, "--run", str(out),
                           "--duration", f"{sc.duration + END_MARGIN_S:.6f}", "--seed", str(seed), "--bus", bus_ep,
                           "--links", str(links), "--recorders", "logger", "--wait", "firmware", "ground", "rig", "--carry",
                           *faults, *(["--sensors", str(sensors)] if sensors else []), *(["--gui"] if gui else [])])
        info = run.wait_file(out / "sitl-devices.json", 60.0, "sitl")
        dev, lock = info["devices"], ["--lockstep", f"{info['lockstep'][0]}:{info['lockstep'][1]}"]
        run.start("logger", ["-m", "ground.logger", "--vehicle", vehicle, "--bus", bus_ep,
                             "--out", str(out / "log.ulg"), "--scenario", scenario, "--seed", str(seed)])
        run.start("firmware", ["-m", "firmware", "--vehicle", vehicle, "--fc", dev["fc"], "--radio", dev["radio-firmware"],
                               "--actuators", dev["actuators"], "--params-file", str(out / "firmware-params.json"),
                               *lock, *fw_signing, *gains_args])
        run.start("ground", ["-m", "ground.quad_flight", "--vehicle", vehicle, "--scenario", scenario,
                             "--radio", dev["radio-ground"], "--links", str(links), "--bus", bus_ep, *lock,
                             *ground_signing, *gains_args,
                             "--duration", str(sc.duration)])
        run.start("rig", ["-m", "ground.rig", "--scenario", scenario, "--vehicle", vehicle, "--rig", RIG,
                          "--region", REGION, "--bus", bus_ep, *lock, "--status", str(out / "rig.json"),
                          "--passivity", str(out / "rig-passivity.npz"),
                          *(["--gains", str(gains)] if gains else [])])
        run.fly(scenario, wall0, quiet, ("firmware", "ground", "rig"))
        time.sleep(0.3)   # the logger drains what is still in flight
    finally:
        run.stop()
    wall_s = time.perf_counter() - wall0
    region = load_region(REGION)
    try:
        summary = summarise_rig(out, sc, seed, region, wall_s)
    except (OSError, KeyError, ValueError) as exc:     # a program failed: no truth or no report, said so
        summary = failed_rig_summary(sc, seed, wall_s, f"{type(exc).__name__}: {exc}")
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    if summary.get("failure") is None:
        save_rig_figures(out, sc, region)
    return summary
