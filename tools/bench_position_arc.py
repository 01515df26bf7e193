"""Benchmark of the ground's high-level control cycle (120 Hz budget: 8.33 ms).

Times, as medians over many calls on a circle of 4.5.3 in hover-like closed loop: the position
ARC step (4.19)-(4.26) with adaptation, the connection split (corrected (4.27)), the pitch
filter step (4.28), a trajectory sample, and the control part of the cycle (``ground_cycle_us``).

``ground_flight_cycle_us_p50`` / ``_p99``: the whole :meth:`ground.flight.GroundFlight.cycle` as the
ground program runs it (the circle experiment, a mocap pose per cycle following the reference with
2 mm noise, a sample missing every 50 cycles; setpoint and heartbeat framed onto a fake radio; the four
bus topics packed and put through a real Zenoh session to a loopback hub with a subscriber, as the
logger listens), best of three runs per cycle; ``ground_link_feed_us_p50``: parsing the firmware's
telemetry (recorded from a firmware run on the bench inputs) in the same cycles.
Run: python -m tools.bench_position_arc
"""
from __future__ import annotations

import gc
import statistics
import subprocess
import sys
import time

import numpy as np

import params
from params.loopback import free_tcp_port
from firmware.frames import quat_from_rot, rot_be
from ground.control import PitchFilter, PositionArc, split_thrust
from ground.trajectories import Circle

DT = 1.0 / 120.0
N_CALLS = 3000


def _arc() -> PositionArc:
    return PositionArc(k_lambda1=1.5, k_lambda2=0.5, gamma_H=[0.1, 5, 5, 5],
                       theta_H_min=[0.4, -2, -2, -2], theta_H_max=[1.0, 2, 2, 2],
                       eps_lambda=1000.0, gamma_lambda=0.1, delta_F=0.5, theta_H0=[1 / 1.3, 0, 0, 0])


def _median_us(fn, n: int = N_CALLS) -> float:
    times = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        fn(k)
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1e3


def _downlink(seconds: float) -> list[bytes]:
    """What the firmware sends on the radio in each of its 300 Hz cycles (tools.bench_firmware inputs)."""
    from tests.fakes.firmware import make_firmware
    from tools.bench_firmware import LOOP_HZ, device_inputs
    fw, fc, radio, act = make_firmware()
    out = []
    for k, (fc_bytes, radio_bytes) in enumerate(device_inputs(int(seconds * LOOP_HZ), fw.v.mass)):
        fc.put(fc_bytes)
        radio.put(radio_bytes)
        fw.cycle(k / LOOP_HZ, None)
        out.append(radio.take())
        act.take()
    return out


def _flight_run(session, downlink: list[bytes], n: int) -> tuple[list[int], list[int]]:
    """(cycle ns, feed ns) of n GroundFlight cycles on the circle experiment."""
    from ground.experiments import build
    from ground.flight import GroundFlight
    from tests.fakes.ports import FakePort
    vehicle, gains = params.load_vehicle("hquad"), params.load_gains("hquad")
    exp, port = build("circle", None), FakePort()
    flight = GroundFlight(vehicle, gains, exp, port, session)
    rng = np.random.default_rng(2)
    cycles, feeds, k_fw = [], [], 0
    gc.collect()
    gc.disable()
    try:
        for k in range(n):
            now = k * DT
            data = b""
            while k_fw < len(downlink) and k_fw / 300.0 <= now:
                data += downlink[k_fw]
                k_fw += 1
            t0 = time.perf_counter_ns()
            flight.link.feed(data, now)
            feeds.append(time.perf_counter_ns() - t0)
            sp = exp.setpoint(now)
            pose = None if k % 50 == 17 else {
                "t_ns": round(now * 1e9) - 2_000_000, "position": sp.pos + rng.normal(0.0, 0.002, 3),
                "quat": quat_from_rot(rot_be(float(sp.roll[0]), 0.02, float(sp.yaw[0]))),
                "seq": k, "flags": 0, "reserved": 0}
            t0 = time.perf_counter_ns()
            flight.cycle(now, pose)
            cycles.append(time.perf_counter_ns() - t0)
            port.take()
    finally:
        gc.enable()
        flight.close()
    return cycles, feeds


_HUB = """
import sys
from params import bus
hub = bus.open_session(listen=[sys.argv[1]])
count = [0]
sub = hub.declare_subscriber("arcflight/**", lambda sample: count.__setitem__(0, count[0] + 1))
print("ready", flush=True)
sys.stdin.read()
print(count[0], flush=True)
sub.undeclare()
hub.close()
"""


def bench_flight_cycle(seconds: float = 10.0, repeats: int = 3) -> dict:
    """GroundFlight.cycle p50/p99 (us) through a loopback Zenoh hub whose subscriber is another process
    (as the logger is: an in-process callback would compete for the GIL); see the module docstring."""
    from params import bus
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    hub = subprocess.Popen([sys.executable, "-c", _HUB, endpoint], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                           text=True)
    try:
        if hub.stdout.readline().strip() != "ready":
            raise RuntimeError("bench hub did not start")
        session = bus.open_session(connect=[endpoint])
        try:
            time.sleep(0.3)                   # the subscriber's interest reaches the client
            n = int(seconds / DT)
            downlink = _downlink(seconds)
            runs = [_flight_run(session, downlink, n) for _ in range(repeats)]
        finally:
            session.close()
        received, _ = hub.communicate("", timeout=10)
    finally:
        if hub.poll() is None:
            hub.kill()
            hub.wait()
    cycle = np.min([r[0] for r in runs], axis=0) / 1e3
    feed = np.min([r[1] for r in runs], axis=0) / 1e3
    return {"ground_flight_cycle_us_p50": float(np.median(cycle)),
            "ground_flight_cycle_us_p99": float(np.percentile(cycle, 99)),
            "ground_link_feed_us_p50": float(np.median(feed)),
            "ground_flight_cycles": n, "ground_bus_samples": int(received.strip() or 0)}


def run() -> dict:
    """Median times (microseconds) of the ground control pieces; prints them."""
    traj, arc, filt = Circle(), _arc(), PitchFilter(0.707, 100.0)
    rng = np.random.default_rng(0)
    setpoints = [traj.sample(k * DT) for k in range(N_CALLS)]
    noise = rng.normal(scale=0.01, size=(N_CALLS, 2, 3))
    rot = rot_be(0.56, 0.02, 0.1)

    def arc_step(k):
        sp = setpoints[k]
        return arc.step(sp.pos + noise[k, 0], sp.vel + noise[k, 1], rot, sp.pos, sp.vel, sp.acc, DT)

    mu = arc_step(0).mu

    def cycle(k):
        sp = traj.sample(k * DT)
        out = arc.step(sp.pos + noise[k, 0], sp.vel + noise[k, 1], rot, sp.pos, sp.vel, sp.acc, DT)
        split = split_thrust(out.mu, sp.roll[0], sp.yaw[0])
        return filt.step(split.theta_r, DT)

    figures = {
        "position_arc_step_us": _median_us(arc_step),
        "split_thrust_us": _median_us(lambda k: split_thrust(mu, 0.56, 0.1)),
        "pitch_filter_step_us": _median_us(lambda k: filt.step(0.01 * (k % 7), DT)),
        "trajectory_sample_us": _median_us(lambda k: traj.sample(k * DT)),
        "ground_cycle_us": _median_us(cycle),
    }
    figures["ground_cycle_budget_fraction"] = figures["ground_cycle_us"] * 1e-6 / DT
    figures.update(bench_flight_cycle())
    for name, value in figures.items():
        print(f"{name:32s} {value:10.4g}")
    return figures


if __name__ == "__main__":
    run()
