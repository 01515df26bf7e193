"""Every scenario by name, for any vehicle family the programs fly.

:func:`build` is the one road from a scenario name and a vehicle to an
:class:`~ground.experiments.Experiment`: the H-quad's chapter-4 experiments
(ground/experiments.py) or, for a vector-thrust vehicle, its own (ground/vt_experiments.py:
seed 2.5's spiral, and hover and circle flown level in pitch).  The rig's quadcopter (family
``quad``) flies seed 3.4's rig scenarios (ground/rig/scenarios.py; the launcher's ground/rig_launch.py).
"""
from __future__ import annotations

from dataclasses import replace

from params import Tree, load_vehicle

from . import experiments
from .experiments import Experiment
from .rig.scenarios import SCENARIOS as RIG_SCENARIOS
from .vt_experiments import VT_SCENARIOS, build_vt, is_vector_thrust

#: the ground program (``python -m <module>``) of each vehicle family
GROUND_PROGRAMS = {"hquad": "ground.flight", "vector_thrust": "ground.vt_flight", "quad": "ground.quad_flight"}

#: every scenario name (``idle``, the GCS's, is not an experiment)
SCENARIOS = (tuple(experiments.EXPERIMENTS) + tuple(s for s in VT_SCENARIOS if s not in experiments.EXPERIMENTS)
             + tuple(RIG_SCENARIOS))


def is_rig_scenario(name: str) -> bool:
    """A scenario of the robot-arm rig (seed 3.4): the launcher flies it on the arm (ground/rig_launch.py)."""
    return name in RIG_SCENARIOS


def ground_program(vehicle: Tree | str) -> str:
    """The module of the ground program that flies ``vehicle`` (ValueError for a family with none)."""
    v = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    fam = v.get("family", "hquad")
    if fam not in GROUND_PROGRAMS:
        raise ValueError(f"vehicle '{v.name}': family '{fam}' has no ground program here "
                         f"({', '.join(GROUND_PROGRAMS)} have)")
    return GROUND_PROGRAMS[fam]


def build(name: str, duration: float | None = None, vehicle: Tree | str = "hquad") -> Experiment:
    """The scenario ``name`` (``duration``: of its main part, None for the seed's) for ``vehicle`` (a loaded
    vehicle file or its name); ValueError for a scenario the vehicle cannot fly, saying which it can."""
    v = load_vehicle(vehicle) if isinstance(vehicle, str) else vehicle
    if v.get("family") == "quad" or is_rig_scenario(name):
        return build_rig(name, duration, v)
    if is_vector_thrust(v) or (name in VT_SCENARIOS and name not in experiments.EXPERIMENTS):
        return build_vt(name, duration, v)          # the spiral refuses another family, saying why
    return experiments.build(name, duration, v)


def build_rig(name: str, duration: float | None, vehicle: Tree):
    """The rig scenario ``name`` (a :class:`ground.rig.scenarios.RigScenario`, ``duration`` replacing its own) for
    the quadcopter ``vehicle``; ValueError for another scenario or vehicle, saying which fly."""
    if name not in RIG_SCENARIOS or vehicle.get("family") != "quad":
        raise ValueError(f"the rig's scenarios ({', '.join(RIG_SCENARIOS)}) fly the quadcopter (family quad, "
                         f"e.g. --vehicle quad): not '{name}' with vehicle '{vehicle.name}'")
    sc = RIG_SCENARIOS[name]
    return sc if duration is None else replace(sc, duration=float(duration))
