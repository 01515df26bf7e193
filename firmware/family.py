"""The firmware's parts by vehicle family (the vehicle file's ``family``, params.schema.FAMILY_LOADERS).

=============  =========================  ====================  ===========================  ====================
family         gains (params/gains/)      parameters            loop                         actuator output
=============  =========================  ====================  ===========================  ====================
hquad          params.load_gains          firmware_param_defs   firmware.app.Firmware        MaestroActuators
vector_thrust  load_vt_gains              vt_param_defs         VectorThrustFirmware         VtMaestroActuators
quad           load_quad_gains            common_param_defs     QuadFirmware                 QuadMaestroActuators
=============  =========================  ====================  ===========================  ====================

The quad's cascaded-PID gains are the gains file's (no live parameters of their own).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from params import ParamError, Tree, load_gains


@dataclass(frozen=True)
class FamilyParts:
    gains: Tree            # the loaded gains file
    param_defs: list       # the parameters' definitions (firmware.params_store.ParamDef)
    firmware: Callable     # (vehicle, gains, store, devices, with_manipulator=, signing=) -> a Firmware
    actuators: Callable    # (port, vehicle, with_manipulator) -> an ActuatorOutput


def family(vehicle) -> str:
    return vehicle.get("family", "hquad")


def parts(vehicle, gains_name: str | None = None) -> FamilyParts:
    """The gains (``gains_name`` or the vehicle's name), parameter definitions, loop and output of ``vehicle``'s
    family; ParamError for a family this firmware does not fly."""
    fam = family(vehicle)
    if fam == "hquad":
        from .app import Firmware
        from .outputs import MaestroActuators
        from .params_store import firmware_param_defs
        gains = load_gains(gains_name or vehicle.name, vehicle)
        return FamilyParts(gains, firmware_param_defs(vehicle, gains), Firmware, MaestroActuators)
    if fam == "vector_thrust":
        from params.vt_gain_schema import load_vt_gains
        from .vt_firmware import VectorThrustFirmware
        from .vt_outputs import VtMaestroActuators
        from .vt_params import vt_param_defs
        gains = load_vt_gains(gains_name or vehicle.name)
        if gains.vehicle != vehicle.name:
            raise ParamError(f"gains '{gains_name}': they are for vehicle '{gains.vehicle}', not '{vehicle.name}'")
        return FamilyParts(gains, vt_param_defs(vehicle, gains), VectorThrustFirmware,
                           lambda port, v, with_manipulator=False: VtMaestroActuators(port, v))
    if fam == "quad":
        from params.quad_gains_schema import load_quad_gains
        from .params_store import common_param_defs
        from .quad_firmware import QuadFirmware
        from .quad_outputs import QuadMaestroActuators
        gains = load_quad_gains(gains_name or vehicle.name)
        if gains.vehicle != vehicle.name:
            raise ParamError(f"gains '{gains_name}': they are for vehicle '{gains.vehicle}', not '{vehicle.name}'")
        return FamilyParts(gains, common_param_defs(), QuadFirmware,
                           lambda port, v, with_manipulator=False: QuadMaestroActuators(port, v))
    raise ParamError(f"vehicle '{vehicle.name}': family '{fam}' does not fly with this firmware "
                     f"(hquad, vector_thrust and quad do)")


def compile_allocation(vehicle) -> None:
    """Build ``vehicle``'s allocator once, so that numba compiles its kernels into the cache beside the
    sources (an install step: tools/deploy/agent.py); the quad's mixer has nothing compiled."""
    fam = family(vehicle)
    if fam == "hquad":
        from .allocation import Allocator
        Allocator.from_vehicle(vehicle)
    elif fam == "vector_thrust":
        from .allocation.vector_thrust import VectorThrustAllocator
        VectorThrustAllocator.from_vehicle(vehicle)
