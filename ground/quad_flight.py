"""The ground's 120 Hz loop for the rig's quadcopter (seed 3.4): its pose and setpoint to the vehicle.

    python -m ground.quad_flight --vehicle quad --scenario rig-hover --radio /dev/pts/N [...]   (ground/flight.py's arguments)

The quad's cascaded PID runs onboard (firmware/quad_firmware.py), so this loop is the vector-thrust
family's (ground/vt_flight.py: ARCFLIGHT_VT_STATE from the pose every cycle, ARCFLIGHT_VT_REFERENCE
every 6th) with the rig scenario's setpoint (ground/rig/scenarios.py) as the reference
(firmware/quad_uplink.py; flag ATTITUDE in the teleop's attitude mode).  On the rig the pose on
``mocap/pose`` is the rig's (the arm's kinematics and the sensor's deflection, sitl/rig/pose.py).

The scenario's clock and its start pose are the rig program's (``python -m ground.rig`` runs the
same setpoint source in its desired model (3.12)): t = 0 at the first pose, the setpoints from
that pose.  The vehicle is armed at the second pose (after its first state and reference; the rig holds it
on the spring until then, engaging at the scenario's ``engage_at``).
The rig's kill (``rig/kill``) is relayed to the firmware's flight termination (ground/rig/kill_relay.py).
"""
from __future__ import annotations

import sys

from firmware.quad_uplink import reference_of
from params.quad_gains_schema import load_quad_gains

from . import topics
from .flight import main as flight_main
from .vt_flight import VtGroundFlight
from .vt_reference import Reference6


class QuadGroundFlight(VtGroundFlight):
    """One quadcopter's ground loop on the rig (see the module docstring); ``experiment`` a
    :class:`ground.rig.scenarios.RigScenario` (the GCS's interactive mode is not this family's)."""

    def __init__(self, vehicle, experiment, radio, session, gcs_ports=None, signing=None, radio_timing=None):
        if experiment is None:
            raise ValueError(f"vehicle '{vehicle.name}' flies the rig's scenarios only (no interactive mode)")
        super().__init__(vehicle, experiment, radio, session, gcs_ports, signing, radio_timing)
        self.gains = load_quad_gains(vehicle.name)
        self._setpoint = None

    def cycle(self, now: float, pose: dict | None) -> None:
        for kill in self.rig_kill.poll():
            self._pubs["ground/events"].put(f"{now:.4f} rig kill relayed: {kill.reason}"[:topics.EVENT_MAX].encode())
        if pose is not None and self.seq > 0 and not self.armed_requested:
            # after a cycle's state and reference went out: the firmware refuses to arm without them
            self._arm = self.link.arm()               # resent until the firmware answers
            self.armed_requested = True
        super().cycle(now, pose)

    def reference(self, run_t: float) -> Reference6:
        """The scenario's setpoint at ``run_t``, from the first pose on."""
        if self._setpoint is None:
            self._setpoint = self.exp.setpoint_source(self.last_pose["position"], self.gains)
        chi, chi_dot, chi_ddot, attitude = reference_of(self._setpoint(run_t))
        return Reference6(chi, chi_dot, chi_ddot, attitude)


def main(argv: list[str] | None = None) -> int:
    """``python -m ground.quad_flight``: ground/flight.py's program with this family's loop."""
    return flight_main(argv, QuadGroundFlight, module="ground.quad_flight")


if __name__ == "__main__":
    sys.exit(main())
