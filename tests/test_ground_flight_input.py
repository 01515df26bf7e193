"""The ground's flight loop (ground/flight.py) against bad input and bad timing (issue 9).

A real GroundFlight on a real Zenoh client session and an in-memory radio port; the test puts mocap
payloads into its subscriber's queue and runs its cycles at chosen ground times, as the lockstep and
real-time drivers do, and decodes what the loop sent to the vehicle with the dialect:

- a payload of another version or length, an untracked or non-finite pose, an interleaved foreign
  stream: dropped and counted, the loop goes on, every setpoint it sends is finite;
- no good pose: the last setpoint is held for MOCAP_HOLD_S, then none goes out (the firmware's
  uplink-loss failsafe takes over) -- never a zero thrust;
- a stall (no cycles for 2 s): the loop restarts from the present state, the reference starts where
  the vehicle is and joins the script, which resumes where it paused (F_pz up to 179 N on main);
- the bus clock of a real lab (the host's uptime): the experiment still starts at t = 0;
- interactive: the GCS endpoint runs on the ground's own clock, so a mocap dropout neither stops its
  telemetry nor hides the loss of the position (local position health false after 0.5 s).
"""
from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from ground import topics
from ground.experiments import build
from ground.flight import MOCAP_HOLD_S, GroundFlight
from ground.gcs import GcsListen
from params import load_gains, standing_height
from params.mavlink_dialect import dialect
from tests.fakes.ports import FakePort
from tests.netutil import bus_pair, free_udp_port

DT = 1.0 / 120.0


def pose_payload(t: float, position, quat=(1.0, 0.0, 0.0, 0.0), seq: int = 0, flags: int = 1, version: int = 1,
                 t_origin_ns: int = 0) -> bytes:
    raw = topics.MOCAP_POSE.pack({"flags": flags, "reserved": 0, "seq": seq, "t_ns": t_origin_ns + round(t * 1e9),
                                  "position": list(position), "quat": list(quat)})
    return bytes([version]) + raw[1:]


class Rig:
    """GroundFlight for ``scenario`` (None: interactive) on a bus client, its radio in memory."""

    def __init__(self, vehicle, scenario: str | None, gcs: GcsListen = GcsListen()):
        self._bus = bus_pair()
        _, client, _ = self._bus.__enter__()
        self.port = FakePort()
        exp = build(scenario, None, vehicle) if scenario else None
        self.flight = GroundFlight(vehicle, load_gains("hquad", vehicle), exp, self.port, client, gcs)
        self.parser = dialect().MAVLink(None)
        self.parser.robust_parsing = True
        self.run_times: list[float] = []
        if exp is not None:                           # the run times the loop asks the script for
            self.script = setpoint = exp.setpoint
            exp.setpoint = lambda t: (self.run_times.append(t), setpoint(t))[1]

    def cycle(self, now: float, *payloads: bytes) -> list:
        """One cycle at ground time ``now`` with these payloads delivered; the setpoints it sent."""
        for p in payloads:
            self.flight.mocap.put(p)
        pose = self.flight.take_mocap(len(payloads), 1.0, now) if payloads else None
        self.flight.cycle(now, pose)
        msgs = self.parser.parse_buffer(self.port.take()) or []
        return [m for m in msgs if m.get_type() == "ARCFLIGHT_TILT_SETPOINT"]

    def close(self):
        self.flight.close()
        self._bus.__exit__(None, None, None)


@pytest.fixture
def rig(vehicle):
    r = Rig(vehicle, "hover")
    yield r
    r.close()


def finite_and_lifting(setpoints) -> bool:
    return all(s.f_pz > 0 for s in setpoints)


def test_bad_mocap_payloads_are_dropped_counted_and_the_loop_goes_on(rig, vehicle):
    z0 = standing_height(vehicle)
    good = lambda k: pose_payload(k * DT, (0.0, 0.0, z0), seq=k)          # noqa: E731
    bad = {
        "layout": [pose_payload(0.0, (0, 0, z0), version=2), pose_payload(0.0, (0, 0, z0))[:71],
                   pose_payload(0.0, (0, 0, z0)) + b"\0", bytes(176), b""],
        "untracked": [pose_payload(0.0, (0, 0, z0), flags=0)],
        "not_finite": [pose_payload(0.0, (math.nan, 0, z0)), pose_payload(0.0, (0, 0, z0), quat=(math.nan, 0, 0, 0)),
                       pose_payload(0.0, (0, math.inf, z0))],
        "range": [pose_payload(0.0, (1e6, 0, z0)), pose_payload(0.0, (0, 0, z0), quat=(2.0, 0, 0, 0))],
    }
    sent = []
    k = 0
    for reason, payloads in bad.items():
        for p in payloads:
            k += 1
            sent += rig.cycle(k * DT, p, good(k)) + rig.cycle((k + 0.5) * DT, good(k) + b"")[:0]
            k += 1
            sent += rig.cycle(k * DT, good(k), p)       # the bad one last: the good one is still taken
    for j in range(k + 1, k + 40):                      # a foreign stream interleaved: older stamps, far away
        sent += rig.cycle(j * DT, good(j), pose_payload((j - 30) * DT, (3.0, -2.0, 1.0), seq=j))
    counts = rig.flight.poses.rejected
    for reason, payloads in bad.items():
        assert counts[reason] == 2 * len(payloads), (reason, counts)
    assert counts["order"] >= 38, counts
    assert len(sent) >= k and finite_and_lifting(sent)
    assert all(abs(s.f_py) < 500 for s in sent)          # 5 N: the vehicle on the ground, not a fly-away


def test_no_good_pose_holds_the_last_setpoint_then_lets_the_failsafe_take_over(rig, vehicle):
    """A NaN pose is dropped (on main it reached the loop: F_pz 0 went to the vehicle, a free fall).
    Without a good pose the last setpoint is repeated for MOCAP_HOLD_S, then nothing is sent."""
    z0 = standing_height(vehicle)
    last = None
    for k in range(1, 200):
        last = rig.cycle(k * DT, pose_payload(k * DT, (0.0, 0.0, z0), seq=k))[-1]
    t0 = 200 * DT
    held, silent_from = [], None
    for j in range(120):
        now = t0 + j * DT
        out = rig.cycle(now, pose_payload(now, (0.0, math.nan, z0), seq=200 + j))
        if out:
            held += out
        elif silent_from is None:
            silent_from = now
    assert rig.flight.poses.rejected["not_finite"] == 120
    assert held and all((s.f_pz, s.f_py, list(s.eta_d)) == (last.f_pz, last.f_py, list(last.eta_d)) for s in held)
    assert silent_from is not None and abs(silent_from - (199 * DT + MOCAP_HOLD_S)) <= 1.5 * DT, silent_from
    assert finite_and_lifting(held)


def firmware_limits(vehicle):
    """The firmware's own setpoint limits (firmware/setpoint.py) for this vehicle and its default FS_ATT_MAX."""
    from firmware.params_store import ParamStore, firmware_param_defs
    from firmware.setpoint import SetpointLimits
    store = ParamStore(firmware_param_defs(vehicle, load_gains("hquad", vehicle)))
    return SetpointLimits.for_vehicle(vehicle, tilt_max=float(store.get("FS_ATT_MAX")))


@pytest.mark.parametrize("scenario", ["hover", "circle"])
def test_after_a_stall_the_loop_restarts_from_the_present_state(vehicle, scenario):
    """Fly the script (the vehicle on its reference) for 6 s, then 2 s without any cycle (SIGSTOP);
    on SIGCONT the vehicle is 0.3 m below where it was and sinking at 0.5 m/s (the firmware's failsafe
    levelled it and let it sink).  From there it flies what the ground commands (a rigid body at the
    commanded attitude, the firmware's check on each setpoint: a refused one leaves the last good one).
    Every setpoint after the gap passes that check -- on main 239 of the 240 did not, F_pz up to 179 N
    on this 32 N vehicle (173.6 N in the issue's real-time run) -- the sink is caught without falling
    further than 0.25 m (5 cm here; 24 cm on main), and the trajectory resumes where it paused."""
    from firmware.frames import quat_from_rot, rot_be
    from firmware.setpoint import decode
    limits = firmware_limits(vehicle)
    r = Rig(vehicle, scenario)
    try:
        t_stop = 6.0
        k_end = round(t_stop / DT)
        for k in range(1, k_end):
            t = k * DT
            last = r.cycle(t, pose_payload(t, r.script(t).pos, seq=k))[-1]
        before = list(r.run_times)
        r.run_times.clear()
        p = r.script(before[-1]).pos - np.array([0.0, 0.0, 0.3])
        v = np.array([0.0, 0.0, -0.5])
        good, refused, lowest = decode(last, 0.0, limits)[0], [], p[2]
        m, g = vehicle.mass, 9.81
        for j in range(240):
            t = t_stop + 2.0 + j * DT
            R = rot_be(*good.eta_d)
            out = r.cycle(t, pose_payload(t, p, quat=quat_from_rot(R), seq=k_end + j))
            for s in out:
                sp, reason = decode(s, t, limits)
                if sp is None:
                    refused.append(reason)
                else:
                    good = sp
            a = R @ np.array([0.0, good.f_py, good.f_pz]) / m - np.array([0.0, 0.0, g])
            v = v + a * DT
            p = p + v * DT
            lowest = min(lowest, p[2])
        drop = r.script(before[-1]).pos[2] - 0.3 - lowest
        print(f"{scenario}, after a 2 s stall: {len(refused)} setpoints refused, the sink caught {drop * 100:.1f} cm lower")
        assert refused == [], refused[:5]
        assert drop < 0.25, drop
        assert r.run_times[0] == pytest.approx(before[-1] + DT, abs=1e-6)          # the trajectory paused
        assert r.flight.loop.restarts == 1
    finally:
        r.close()


def test_a_lab_bus_clock_starts_the_experiment_at_zero(vehicle):
    """On hardware the mocap stamps are the host's monotonic clock (days of uptime): the circle's
    reference still starts at the take-off point, standing, not at the end of its script."""
    r = Rig(vehicle, "circle")
    try:
        uptime_ns = 4 * 86400 * 10**9 + 123_456_789
        z0 = standing_height(vehicle)
        for k in range(1, 91):                        # 0.75 s: armed at 0.3 s, the climb starts at 0.8 s
            r.cycle(100.0 + k * DT, pose_payload(k * DT, (0.0, 0.4, z0), seq=k, t_origin_ns=uptime_ns))
        assert r.run_times[0] == 0.0 and r.run_times[-1] == pytest.approx(89 * DT, abs=1e-6)
        pos = r.script(r.run_times[-1]).pos
        assert pos[2] == pytest.approx(z0, abs=1e-3) and r.flight.armed_requested
    finally:
        r.close()


def test_interactive_endpoint_runs_on_the_ground_clock_through_a_mocap_dropout(vehicle):
    gcs, api = free_udp_port(), free_udp_port()
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", gcs))
    listener.setblocking(False)
    r = Rig(vehicle, None, gcs=GcsListen((gcs, api)))
    mav = M.MAVLink(None)
    mav.robust_parsing = True

    def received() -> list:
        got = []
        while True:
            try:
                data, _ = listener.recvfrom(65535)
            except BlockingIOError:
                return got
            got += [m for m in mav.parse_buffer(data) or () if m.get_type() != "BAD_DATA"]
    try:
        z0 = standing_height(vehicle)
        now0, mocap0 = 500.0, 7.0                     # the two clocks apart, as in a real-time run
        for k in range(120):
            r.cycle(now0 + k * DT, pose_payload(mocap0 + k * DT, (0.0, 0.0, z0), seq=k))
        ok = [m for m in received() if m.get_type() == "SYS_STATUS"]
        assert ok and ok[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        dropout = []
        for j in range(240):                          # 2 s without mocap: cycles go on (the loop's timeout)
            r.cycle(now0 + (120 + j) * DT)
            dropout += received()
        att = [m for m in dropout if m.get_type() == "ATTITUDE"]
        assert len(att) >= 55 and att[-1].time_boot_ms - att[0].time_boot_ms >= 1800   # the clock went on
        status = [m for m in dropout if m.get_type() == "SYS_STATUS"]
        assert status and not status[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    finally:
        r.close()
        listener.close()
