"""The ground's MAVLink endpoint for standard tools: the vehicle as PX4 SITL presents it.

See docs/gcs.md.  Typical use (the ground loop polls it itself: ground/interactive.py)::

    from ground.gcs import GcsEndpoint, PollThread
    endpoint = GcsEndpoint(backend)                  # 127.0.0.1: -> 14550 (GCS), -> 14540 (API)
    with PollThread(endpoint.poll):                  # or call endpoint.poll(now) from the ground loop
        ...
"""
from ground.gcs.backend import Battery, Health, VehicleBackend, VehicleStatus
from ground.gcs.config import PersonaConfig
from ground.gcs.endpoint import API_PORT, GCS_PORT, PX4_SITL_LINKS, GcsEndpoint, GcsListen, LinkConfig, PollThread
from ground.gcs.px4_persona import Px4Persona
from ground.px4 import (AUTO_LAND, AUTO_LOITER, AUTO_TAKEOFF, OFFBOARD, AutoSubMode, MainMode, custom_mode,
                        decode_custom_mode, mode_name)

__all__ = [
    "API_PORT", "AUTO_LAND", "AUTO_LOITER", "AUTO_TAKEOFF", "AutoSubMode", "Battery",
    "GCS_PORT", "GcsEndpoint", "GcsListen", "Health", "LinkConfig", "MainMode", "OFFBOARD", "PX4_SITL_LINKS",
    "PersonaConfig", "PollThread", "Px4Persona", "VehicleBackend", "VehicleStatus", "custom_mode",
    "decode_custom_mode", "mode_name",
]
