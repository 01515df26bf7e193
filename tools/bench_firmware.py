"""Benchmark of the firmware's 300 Hz cycle, driven in-process on fake devices.

``python -m tools.bench_firmware`` prints the figures; :func:`run` returns them:

* ``firmware_cycle_us_p50`` / ``_p99`` / ``_max``: one :meth:`firmware.app.Firmware.cycle` (AHRS bytes
  parsed, setpoint bytes parsed, mocap-yaw estimate, commander, attitude ARC, allocation, servo slew,
  Maestro frame written, MAVLink telemetry polled), armed, over ``cycles`` cycles: a third hovering,
  the rest on the circle setpoint of 4.5 (roll 32 deg, yaw 10 sin t deg); the run is repeated and each
  cycle's time is its minimum over the repeats (``_raw``: all samples); ``firmware_allocation_us_p50`` /
  ``_p99``: the allocator's share, timed in one more run.  The AHRS rates carry 0.2 rad/s of noise, the
  loop's stress case (its allocation saturates in 47 % of the cycles, 23 % of the hover's);
  ``firmware_cycle_us_p50_sensor_noise`` / ``_p99_`` / ``_max_``: the same with params/sensors/default.yaml's
  AHRS noise (0.05 deg, 0.15 deg/s: 9.5 % of the cycles saturate, none in the hover).  The inputs are what the
  devices deliver: an ATTITUDE every cycle, a VFR_HUD at 30 Hz, the ground's ARCFLIGHT_TILT_SETPOINT
  at 120 Hz (one every 2.5 cycles, scheduled by time) with the mocap yaw, heartbeats at 1 Hz.
  Wall-clock times with the garbage collector off, as :func:`firmware.app.run` runs the cycle.
* ``firmware_rt_jitter_us_p50`` / ``_p99`` / ``_max``: the same inputs for ``rt_seconds`` of real time
  through :func:`firmware.app.run` on :class:`firmware.hal.clock.MonotonicClock`: how late each cycle
  started after its deadline.  ``firmware_rt_overruns``: deadlines missed (a cycle starting more than
  a period late, or skipped); ``firmware_rt_compute_overruns``: cycles whose compute time exceeded the
  1/300 s period (the firmware's own overrun count, SYS_STATUS errors_count1);
  ``firmware_rt_cycle_us_p50`` / ``_p99``: the compute time per cycle as the firmware measures it there
  (after each sleep the caches are cold, so these exceed the back-to-back figures above).

* ``param_set_cycle_us_p50`` / ``_max``: a cycle that carries a PARAM_SET (the store on disk): the value
  set, the save handed to the writer thread (``param_set_other_cycles_us_p50``: the cycles around them,
  for comparison); ``param_save_writer_us_p50`` / ``_max``: that save, in the
  writer thread (file, fsync, rename, fsync of the directory); ``param_save_in_cycle_us_p50`` / ``_max``:
  the same save in the cycle's thread, as the cycle did it before.

The three serial devices are the tests' fakes (tests/fakes: :class:`FakePort`, and the far ends
:class:`AhrsStream`, :class:`GroundStream`, which encode independently of the firmware).
"""
from __future__ import annotations

import gc
import math
import time
from pathlib import Path

import numpy as np

import params
from params import GRAVITY
from firmware.app import LOOP_HZ, run as run_loop
from firmware.commander import Mode
from firmware.hal.clock import MonotonicClock, SimulationEnded
from tests.fakes.devices import AhrsStream, GroundStream
from tests.fakes.firmware import make_firmware
from tests.fakes.ports import FakePort

UPLINK_HZ, CLIMB_HZ = 120.0, 30.0


# ----------------------------------------------------------------------------- the benchmark
def circle_setpoint(t: float, mass: float, hover_s: float):
    """(F_py, F_pz, eta_d, eta_d_dot, eta_d_ddot): hover, then the 4.5 circle's attitude (roll 32 deg,
    yaw 10 sin t deg) with the body thrust split so that its vertical part carries the weight."""
    d = math.pi / 180.0
    if t < hover_s:
        return 0.0, mass * GRAVITY, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    s = t - hover_s
    phi = 32 * d
    eta_d = (phi, 2 * d * math.sin(1.5 * s), 10 * d * math.sin(s))
    eta_d_dot = (0.0, 3 * d * math.cos(1.5 * s), 10 * d * math.cos(s))
    eta_d_ddot = (0.0, -4.5 * d * math.sin(1.5 * s), -10 * d * math.sin(s))
    return mass * GRAVITY * math.sin(phi), mass * GRAVITY * math.cos(phi), eta_d, eta_d_dot, eta_d_ddot


def device_inputs(n_cycles: int, mass: float, seed: int = 1, angle_noise: float = math.radians(0.3),
                  rate_noise: float = 0.2) -> list[tuple[bytes, bytes]]:
    """(fc bytes, radio bytes) arriving in each of ``n_cycles`` 300 Hz cycles; the ground arms in cycle 1.

    The AHRS reports an attitude that tracks the setpoint with ``angle_noise`` (rad, default 0.3 deg) and
    ``rate_noise`` (rad/s, default 0.2: the loop's stress case, its hover saturates in ~23 % of the
    cycles; params/sensors/default.yaml's AHRS has 0.05 deg and 0.15 deg/s) per axis."""
    rng = np.random.default_rng(seed)
    ahrs, ground = AhrsStream(), GroundStream()
    hover_s = n_cycles / LOOP_HZ / 3.0
    out, n_sp = [], 0
    for k in range(n_cycles):
        t = k / LOOP_HZ
        _, _, eta_d, _, _ = circle_setpoint(t, mass, hover_s)
        eta = np.array(eta_d) + rng.normal(0.0, angle_noise, 3)
        fc = ahrs.attitude_eta(t, eta, rng.normal(0.0, rate_noise, 3))
        if k % round(LOOP_HZ / CLIMB_HZ) == 0:
            fc += ahrs.climb(float(rng.normal(0.0, 0.05)), 1.15)
        if k % round(LOOP_HZ) == 0:
            fc += ahrs.heartbeat()
        radio = b""
        while n_sp / UPLINK_HZ <= t + 1e-12:           # 120 Hz, scheduled by time
            ts = n_sp / UPLINK_HZ
            f_py, f_pz, e, e_dot, e_ddot = circle_setpoint(ts, mass, hover_s)
            radio += ground.setpoint(f_py, f_pz, e, e_dot, e_ddot, yaw_mocap=float(eta[2]),
                                     time_us=round(ts * 1e6))
            n_sp += 1
        if k == 1:
            radio += ground.arm()
        if k % round(LOOP_HZ) == 0:
            radio += ground.heartbeat()
        out.append((fc, radio))
    return out


def _percentiles_us(ns) -> tuple[float, float, float]:
    a = np.asarray(ns, dtype=float) / 1e3
    return float(np.median(a)), float(np.percentile(a, 99)), float(a.max())


class _TimedAllocator:
    """The firmware's allocator, timing each call (the cycle's largest and most variable part)."""

    def __init__(self, allocator, times: list[int]):
        self._allocator, self._times = allocator, times

    def allocate(self, wrench):
        t0 = time.perf_counter_ns()
        out = self._allocator.allocate(wrench)
        self._times.append(time.perf_counter_ns() - t0)
        return out


def _cycle_times_ns(inputs, allocation_ns: list[int] | None = None) -> list[int]:
    fw, fc, radio, act = make_firmware()
    if allocation_ns is not None:
        fw.allocator = _TimedAllocator(fw.allocator, allocation_ns)
    times = []
    gc.collect()
    gc.disable()
    try:
        for k, (fc_bytes, radio_bytes) in enumerate(inputs):
            fc.put(fc_bytes)
            radio.put(radio_bytes)
            t0 = time.perf_counter_ns()
            fw.cycle(k / LOOP_HZ, None)
            times.append(time.perf_counter_ns() - t0)
            radio.take()
            act.take()
    finally:
        gc.enable()
    if fw.mode != Mode.ARMED or fw.stats.errors or fw.link.counters.setpoints_rejected:
        raise RuntimeError(f"bench run not clean: mode {fw.mode.name}, {fw.stats.errors} cycle errors, "
                           f"{fw.link.counters.setpoints_rejected} setpoints rejected")
    return times


def bench_cycle(cycles: int = 6000, repeats: int = 3) -> dict:
    """The same deterministic run ``repeats`` times; each cycle's time is its minimum over the repeats
    (what the code costs, without the other processes of a shared machine); ``_raw`` figures use every sample.
    ``_sensor_noise``: the same run with the AHRS noise of params/sensors/default.yaml instead of the
    stress case's (fewer saturated cycles)."""
    mass = params.load_vehicle("hquad").mass
    inputs = device_inputs(cycles, mass)
    runs = np.array([_cycle_times_ns(inputs) for _ in range(repeats)])
    p50, p99, mx = _percentiles_us(runs.min(axis=0))
    raw50, raw99, _ = _percentiles_us(runs.ravel())
    allocation: list[int] = []
    _cycle_times_ns(inputs, allocation)
    a50, a99, _ = _percentiles_us(allocation)
    ahrs = params.load_sensors("default").ahrs
    quiet = device_inputs(cycles, mass, angle_noise=ahrs.angle_noise, rate_noise=ahrs.rate_noise)
    q50, q99, qmx = _percentiles_us(np.array([_cycle_times_ns(quiet) for _ in range(repeats)]).min(axis=0))
    return {"firmware_cycle_us_p50": p50, "firmware_cycle_us_p99": p99, "firmware_cycle_us_max": mx,
            "firmware_cycle_us_p50_raw": raw50, "firmware_cycle_us_p99_raw": raw99, "firmware_cycles": cycles,
            "firmware_allocation_us_p50": a50, "firmware_allocation_us_p99": a99,
            "firmware_cycle_us_p50_sensor_noise": q50, "firmware_cycle_us_p99_sensor_noise": q99,
            "firmware_cycle_us_max_sensor_noise": qmx}


class _FedClock(MonotonicClock):
    """Real time, for ``seconds``: before each cycle the fake devices receive that cycle's bytes."""

    def __init__(self, seconds: float, inputs, fc: FakePort, radio: FakePort, outputs) -> None:
        super().__init__()
        self.seconds, self.inputs, self.fc, self.radio, self.outputs = seconds, inputs, fc, radio, outputs
        self.late: list[float] = []

    def next_cycle(self, period: float):
        for port in self.outputs:
            port.take()
        cycle = super().next_cycle(period)
        if cycle.t >= self.seconds:
            raise SimulationEnded("bench over")
        self.late.append(cycle.late)
        fc_bytes, radio_bytes = self.inputs[cycle.index % len(self.inputs)]
        self.fc.put(fc_bytes)
        self.radio.put(radio_bytes)
        return cycle


def bench_realtime(seconds: float = 10.0) -> dict:
    fw, fc, radio, act = make_firmware()
    n = int(seconds * LOOP_HZ) + 1
    clock = _FedClock(seconds, device_inputs(n, fw.v.mass), fc, radio, (radio, act))
    try:
        run_loop(fw, clock)
    except SimulationEnded:
        pass
    finally:
        gc.unfreeze()
    late = np.array(clock.late[1:]) * 1e6      # the first cycle starts now by definition
    p50, p99 = fw.stats.percentiles()          # compute time per cycle, the firmware's own figures
    return {"firmware_rt_cycle_us_p50": p50, "firmware_rt_cycle_us_p99": p99,
            "firmware_rt_jitter_us_p50": float(np.median(late)),
            "firmware_rt_jitter_us_p99": float(np.percentile(late, 99)),
            "firmware_rt_jitter_us_max": float(late.max()),
            "firmware_rt_overruns": fw.stats.late + fw.stats.skipped,
            "firmware_rt_compute_overruns": fw.stats.overruns,
            "firmware_rt_cycles": len(clock.late),
            "firmware_rt_mode_armed": int(fw.mode == Mode.ARMED)}


def bench_param_set(n_sets: int = 60, every: int = 5, directory: Path = Path("runs/bench")) -> dict:
    """A PARAM_SET every ``every`` cycles of the armed run, the store on disk in ``directory`` (the file
    system run folders are on): the cycle times with one, and the save each starts, off the cycle (each
    waited for before the next, so that none coalesce); for comparison the same save done in the
    cycle's thread (what the cycle did before: write, fsync, rename, fsync the directory)."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "bench-params.json"
    fw, fc, radio, act = make_firmware(store_path=path)
    ground = GroundStream()
    inputs = device_inputs(n_sets * every + every, fw.v.mass)
    in_cycle, off_cycle, plain = [], [], []
    gc.collect()
    gc.disable()
    try:
        for k, (fc_bytes, radio_bytes) in enumerate(inputs):
            carries = k >= every and k % every == 0
            fc.put(fc_bytes)
            radio.put(radio_bytes + (ground.param_set("FS_DESC_RATE", 0.5 + 0.01 * (k % 97)) if carries else b""))
            t0 = time.perf_counter_ns()
            fw.cycle(k / LOOP_HZ, None)
            if carries:
                in_cycle.append(time.perf_counter_ns() - t0)
                fw.store.flush()
                off_cycle.append(fw.store._writer.last_save_s * 1e9)
            else:
                plain.append(time.perf_counter_ns() - t0)
            radio.take()
            act.take()
        sync = []
        for _ in range(n_sets):
            t0 = time.perf_counter_ns()
            fw.store.save()
            sync.append(time.perf_counter_ns() - t0)
    finally:
        gc.enable()
        fw.store.close()
        path.unlink(missing_ok=True)
    c50, c99, cmax = _percentiles_us(in_cycle)
    w50, _, wmax = _percentiles_us(off_cycle)
    s50, _, smax = _percentiles_us(sync)
    return {"param_set_cycle_us_p50": c50, "param_set_cycle_us_max": cmax,
            "param_set_other_cycles_us_p50": _percentiles_us(plain)[0],
            "param_save_writer_us_p50": w50, "param_save_writer_us_max": wmax,
            "param_save_in_cycle_us_p50": s50, "param_save_in_cycle_us_max": smax}


def run(cycles: int = 6000, rt_seconds: float = 10.0) -> dict:
    """The figures of the module docstring."""
    return {**bench_cycle(cycles), **bench_realtime(rt_seconds), **bench_param_set()}


if __name__ == "__main__":
    for key, value in run().items():
        print(f"{key:36s} {value:.6g}" if isinstance(value, float) else f"{key:36s} {value}")
