"""Benchmark: the SITL world at 1200 Hz physics with sensors and links running, no controllers.

The world of ``python -m sitl --scene open`` in lockstep with no participants (nothing
to wait for, so the devices run at every physics step, as in real-time mode: a poll of
the ptys each step and every byte into its pty at the step it arrives, the upper bound
of the links' cost), the vehicle hovering open loop at
50 m (hover thrusts set on the plant directly) in gusty wind, AHRS, mocap and truth
publishing.  Timed in blocks of one sim second after a warm-up block:

* ``plant_rtf``: sim seconds per wall second, median over the blocks;
* ``world_step_us_p50``: the median block's wall time per physics step.

A second, profiled run splits a step into its parts (cProfile cumulative times, scaled
to the unprofiled step; the profiler's per-call overhead inflates the parts made of
many small Python calls, so read the split as shares, not as exact costs).  The issue
aims for >= 40x real time at 1200 Hz (issue 16); the printout says what it is.

``python -m tools.bench_world`` prints the figures.
"""
from __future__ import annotations

import cProfile
import os
import pstats
import statistics
import tempfile
import time
from pathlib import Path

from params import load_links, load_scene, load_sensors, load_vehicle
from params.loopback import free_tcp_port

PHYSICS_HZ = 1200.0
BLOCK_STEPS = 1200      # one sim second
BLOCKS = 6
PROFILE_S = 2.0

#: parts of a step: functions whose cumulative time is the part (file suffix, function name)
_PLANT = [("sitl/plant.py", "step")]
_ZENOH = [("~", "<method 'put' of 'builtins.Publisher' objects>")]
_SENSE = [("sitl/world.py", "_sense")]
_TO_LINK = [("sitl/links.py", "send")]                   # the AHRS bytes entering the UART model (in _sense)
_LINKS = [("sitl/world.py", "_run_devices")]             # polls the ptys, pumps the links
_CONTACTS = [("sitl/contacts.py", "update"), ("sitl/world.py", "_score")]
_BOARD = [("sitl/devices/actuator_board.py", "feed")]
_LOCKSTEP = [("sitl/lockstep.py", "due"), ("sitl/lockstep.py", "participants")]
_STEP = [("sitl/world.py", "step")]


def _world(dev_dir: Path):
    from params import GRAVITY
    from sitl.world import World, WorldConfig
    v = load_vehicle("hquad")
    cfg = WorldConfig(vehicle=v, sensors=load_sensors("default"), links=load_links("default"),
                      scene=load_scene("open"), seed=1, physics_hz=PHYSICS_HZ, lockstep=True,
                      bus_listen=f"tcp/127.0.0.1:{free_tcp_port()}", dev_dir=dev_dir,
                      start_position=(0.0, 0.0, 50.0), wind_mean=(0.5, 0.0, 0.0), wind_gust_std=0.3)
    world = World(cfg)
    world.plant.command([v.mass * GRAVITY / 4.0] * 4, [0.0, 0.0])
    return world


def _drain(fd: int) -> None:
    """Read the AHRS stream off the fc pty between blocks (the firmware's job; a pty holds ~20 kB)."""
    try:
        while os.read(fd, 65536):
            pass
    except BlockingIOError:
        pass


def _cum(stats: pstats.Stats, funcs) -> float:
    total = 0.0
    for (path, _, name), (_, _, _, cum, _) in stats.stats.items():
        if any(path.endswith(p) and name == f for p, f in funcs):
            total += cum
    return total


def _breakdown(world, fc: int, step_us: float) -> dict:
    prof = cProfile.Profile()
    for _ in range(round(PROFILE_S)):
        prof.enable()
        world.run(1.0)
        prof.disable()
        _drain(fc)
    st = pstats.Stats(prof)
    step = _cum(st, _STEP)
    zenoh, to_link = _cum(st, _ZENOH), _cum(st, _TO_LINK)
    parts = {
        "plant": _cum(st, _PLANT),
        "sensors": _cum(st, _SENSE) - zenoh - to_link,
        "zenoh_puts": zenoh,
        "links": _cum(st, _LINKS) + to_link,
        "contacts": _cum(st, _CONTACTS),
        "actuator_board": _cum(st, _BOARD),
        "lockstep_checks": _cum(st, _LOCKSTEP),
    }
    parts["world_overhead"] = step - sum(parts.values())
    return {f"world_step_us.{name}": step_us * cum / step for name, cum in parts.items()}


def run() -> dict:
    with tempfile.TemporaryDirectory(prefix="arcflight-bench-world-") as tmp:
        world = _world(Path(tmp) / "dev")
        fc = os.open(world.device_paths["fc"], os.O_RDONLY | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            rtf, per_step = [], []
            for block in range(BLOCKS + 1):
                t0 = time.perf_counter()
                world.run(BLOCK_STEPS / PHYSICS_HZ)
                wall = time.perf_counter() - t0
                _drain(fc)
                if block:   # the first block warms up
                    rtf.append(BLOCK_STEPS / PHYSICS_HZ / wall)
                    per_step.append(wall / BLOCK_STEPS * 1e6)
            sim_s = world.plant.t
            delivered = world.link_stats()["fc"]["bytes_delivered"]
            step_us = statistics.median(per_step)
            parts = _breakdown(world, fc, step_us)
        finally:
            os.close(fc)
            world.close()
    figures = {"plant_rtf": statistics.median(rtf), "world_step_us_p50": step_us,
               "world_step_us_max_block": max(per_step), **parts}
    print(f"world: {BLOCKS} blocks of 1 sim s at {PHYSICS_HZ:.0f} Hz, real-time factor "
          f"{figures['plant_rtf']:.1f}x (median; range {min(rtf):.1f}..{max(rtf):.1f}x), "
          f"{step_us:.1f} us a step; fc delivered {delivered} B over {sim_s:.0f} s")
    print("where a step's time goes (cProfile shares scaled to the unprofiled step):")
    for key in sorted(parts, key=parts.get, reverse=True):
        print(f"   {key.split('.', 1)[1]:16s} {parts[key]:6.1f} us  {100 * parts[key] / step_us:5.1f} %")
    return figures


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:36s} {v:.6g}")
