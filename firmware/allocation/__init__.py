"""Closed-form optimal allocation of the H-configuration tilt-rotor, (4.30)-(4.33).

``Allocator.from_vehicle(params.load_vehicle(...)).allocate(B)`` turns a body wrench
B = [F_py, F_pz, tau_px, tau_py, tau_pz] into rotor thrusts and arm angles.
``python -m firmware.allocation --help`` runs it on CSV rows.
"""
from . import kernel_cache  # noqa: F401  (first: the compiled kernels' cache is stamped with every source here)
from .allocator import AXES, Allocation, Allocator, slew_limit
from .problem import Geometry, Limits, wrench
from .solver import equal_branch, mirror_branch, optimal

__all__ = ["AXES", "Allocation", "Allocator", "Geometry", "Limits", "equal_branch", "mirror_branch",
           "optimal", "slew_limit", "wrench"]
