"""The ground's 120 Hz loop for a vector-thrust vehicle: mocap state and 6-DOF reference to the vehicle.

    python -m ground.vt_flight --vehicle vt3 --scenario spiral --radio /dev/ttyUSB0 [...]   (ground/flight.py's arguments)

The vehicle's single-level ARC (2.19)-(2.28) runs onboard at 300 Hz (docs/vector_thrust.md); the
ground has no position ARC for it.  Each cycle, triggered by a mocap sample as the H-quad's
(ground/flight.py, whose lockstep and real-time drivers run this loop unchanged):

    mocap pose  ->  alpha-beta filter (position, velocity)            -> ARCFLIGHT_VT_STATE (every cycle)
    scenario    ->  chi_d, chi_d', chi_d'' at the capture time         -> ARCFLIGHT_VT_REFERENCE (every 6th)
                    (the experiment's Trajectory6, an H-quad trajectory with pitch 0, or the GCS's guidance)
    telemetry   ->  Theta_hat, B, saturation                           -> bus vt/estimate

Adaptation is allowed (flag ADAPT) once the vehicle is ADAPT_ABOVE off the ground, as the H-quad's
position ARC.  On the bus: ground/setpoint with the reference (pos_d, eta_d and their
derivatives; the H-quad's F_py, F_pz, mu, theta_r are 0: this vehicle's wrench is the firmware's,
in vt/estimate), telemetry, timing and events as the H-quad's loop publishes them.
"""
from __future__ import annotations

import math
import sys
import time

import numpy as np

from firmware.frames import euler_from_rot, rot_from_quat
from params import standing_height

from . import topics
from .experiments import ARM_AT, TAKEOFF_AT
from .flight import ADAPT_ABOVE, GroundFlight
from .flight import main as flight_main
from .mocap_input import PoseInput
from .position_loop import AlphaBeta
from .run_clock import RunClock
from .gcs import GcsListen
from .vt_interactive import VtInteractive
from .vt_link import REFERENCE_EVERY, VtVehicleLink
from .vt_reference import Reference6, Trajectory6

_ZERO3 = np.zeros(3)


def experiment_reference(exp, t: float) -> Reference6:
    """The scenario's 6-DOF reference at run time ``t`` (an H-quad trajectory is flown with pitch 0)."""
    tt = max(0.0, t - TAKEOFF_AT)
    traj = exp.trajectory
    return traj.sample6(tt) if isinstance(traj, Trajectory6) else Reference6.from_setpoint(traj.sample(tt))


class VtGroundFlight(GroundFlight):
    """One vector-thrust vehicle's ground loop, its radio and its bus topics (see the module docstring).
    The H-quad's :class:`~ground.flight.GroundFlight` lends it its mocap queue, telemetry and text relay and
    its shutdown; its position loop and setpoint are not used."""

    def __init__(self, vehicle, experiment, radio, session, gcs: GcsListen = GcsListen(), signing=None,
                 radio_timing=None):
        """``signing``: the radio's MAVLink 2 signing (None: unsigned), ``radio_timing`` its configuration,
        as the H-quad's."""
        self.v = vehicle
        self.link = VtVehicleLink(radio, signing, radio_timing=radio_timing)
        self.velocity = AlphaBeta()
        self.interactive = None if experiment is not None else VtInteractive(
            self.link, standing_height(vehicle), gcs)
        self.exp = experiment if experiment is not None else self.interactive
        self.work = None                 # chapter 5's mode is the tool vehicles' (H-quad family) only
        self._open_bus(session, vehicle.name, (topics.VT_ESTIMATE.topic,))
        self.armed_requested = False
        self._arm = None
        self.seq = 0
        self.late = 0
        self.missing = 0
        self.poses = PoseInput()
        self.run_clock = RunClock()
        self.last_pose: dict | None = None
        self.last_pose_at: float | None = None
        self.z_start: float | None = None

    def cycle(self, now: float, pose: dict | None) -> None:
        """One 120 Hz cycle at ground time ``now`` for the newest good mocap ``pose`` (None: none came).
        Without a pose nothing is sent but the heartbeat: the firmware predicts the last state for at most
        0.1 s, then its uplink-loss failsafe (FS_UPLINK_TO) takes over -- never a state made up."""
        t0 = time.perf_counter()
        self._check_vehicle(now)
        if pose is None:
            self.missing += 1
            self.link.heartbeat(now)
            if self.interactive is not None:
                self.interactive.idle(now)
            if self.last_pose_at is not None:
                self._relay_texts(now)
                self._publish_timing(now, (time.perf_counter() - t0) * 1e6, math.nan)
            return
        self.last_pose, self.last_pose_at = pose, now
        t_cap = pose["t_ns"] * 1e-9
        run_t = self.run_clock.time(t_cap)            # the experiment's time: 0 at its first sample
        if getattr(self.exp, "auto_arm", True) and not self.armed_requested and run_t >= ARM_AT:
            self._arm = self.link.arm()               # resent until the firmware answers
            self.armed_requested = True
        self._report_arm(now)
        position, velocity = self.velocity.update(t_cap, pose["position"])
        eta = euler_from_rot(rot_from_quat(pose["quat"]))
        if self.interactive is not None:              # the GCS endpoint runs on the ground's own clock
            sp = self.interactive.step(now, pose["position"], velocity, eta, self.link.view.omega)
            ref = self.interactive.reference(now, sp, eta)
        else:
            ref = self.reference(run_t)
        if self.z_start is None:
            self.z_start = float(pose["position"][2])
        airborne = pose["position"][2] > self.z_start + ADAPT_ABOVE
        if self.interactive is not None and not self.link.view.armed:
            airborne = False
        self.link.send_state(t_cap, position, velocity, float(eta[2]), adapt=airborne)
        if self.seq % REFERENCE_EVERY == 0:            # stamped with the time it is the reference of
            self.link.send_reference(now if self.interactive is not None else t_cap, ref.chi, ref.chi_dot,
                                     ref.chi_ddot, attitude=ref.attitude)
        self.link.heartbeat(now)
        self._publish(now, pose["t_ns"], ref, airborne)
        self.seq += 1
        cycle_us = (time.perf_counter() - t0) * 1e6
        if self.interactive is not None:
            self.interactive.backend.ground_cycles.record(cycle_us)
        self._publish_timing(now, cycle_us, (now - t_cap) * 1e3)

    def reference(self, run_t: float) -> Reference6:
        """The experiment's reference at run time ``run_t`` (the quadcopter's loop, ground/quad_flight.py, has its own)."""
        return experiment_reference(self.exp, run_t)

    def _publish_timing(self, now: float, cycle_us: float, mocap_age_ms: float) -> None:
        """The H-quad's timing fields; this loop has no position loop to restart."""
        self._pubs[topics.TIMING.topic].put(topics.TIMING.pack({
            "t_ns": round(now * 1e9), "cycle_us": cycle_us, "mocap_age_ms": mocap_age_ms, "late": self.late,
            "missing_mocap": self.missing, "rejected_mocap": self.poses.rejected_total, "loop_restarts": 0}))

    def _publish(self, now: float, t_ns: int, ref: Reference6, airborne: bool) -> None:
        c, d, a = ref.chi, ref.chi_dot, ref.chi_ddot
        self._pubs[topics.SETPOINT.topic].put(topics.SETPOINT.pack({
            "seq": self.seq, "t_ns": t_ns, "pos_d": c[:3], "vel_d": d[:3], "acc_d": a[:3],
            "eta_d": c[3:], "eta_d_dot": d[3:], "eta_d_ddot": a[3:], "f_py": 0.0, "f_pz": 0.0, "mu": _ZERO3,
            "theta_r": 0.0, "mode": int(airborne)}))
        link = self.link
        self._pubs[topics.VT_ESTIMATE.topic].put(topics.VT_ESTIMATE.pack({
            "t_ns": round(now * 1e9), "theta_hat": link.theta_hat, "wrench": link.wrench,
            "saturated": int(link.view.saturated)}))
        self._publish_telemetry(now, np.zeros(9), np.zeros(5))      # the H-quad's fields: not this vehicle's
        self._relay_texts(now)


def main(argv: list[str] | None = None) -> int:
    """``python -m ground.vt_flight``: ground/flight.py's program (arguments, lockstep and real-time drivers)
    with this family's loop."""
    return flight_main(argv, VtGroundFlight, module="ground.vt_flight")


if __name__ == "__main__":
    sys.exit(main())
