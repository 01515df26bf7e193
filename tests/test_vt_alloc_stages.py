"""Which stage of the minimum-power allocation (firmware/allocation/min_power.py) settles a cold
wrench, and what stage 2 returns.

Stage 1 (Newton on the rotor partition) is the fast path; stage 2 (the interior point, then
stage 1 again as a polish) costs about ten times as much, so the share of cold wrenches that
reach it sets the allocation's p99 (tools/bench_vt_allocation.py).  Measured on 1000 random
feasible wrenches (seed 1): 13 % (vt3) and 17 % (vt6) reached stage 2 before stage 1's y step
was capped and vt6's continuation went through 1e-6; 1 % and 6 % after.  The thresholds
here (on another seed) sit between the two, so the test fails if either change is undone;
the near-boundary wrenches are vt3's hard case (45 % reached stage 2 before, 3 % after).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import params
from firmware.allocation.min_power import MinPowerSolver
from firmware.allocation.vector_thrust import VectorThrustGeometry
from params.vt_schema import hover_wrench
from tests.reference import min_power_clarabel as clarabel_ref
from tests.reference import vt_wrenches
from tests.test_vt_allocation import POWER_FLOOR, violations

COUNT = 400
STAGE2_SHARE_MAX = {"vt3": 0.05, "vt6": 0.11}


def _cold_stages(name, kinds=vt_wrenches.KINDS, count=COUNT, seed=21):
    v = params.load_vehicle(name)
    geom = VectorThrustGeometry.from_vehicle(v)
    solver = MinPowerSolver(geom.A, geom.thrust_max, geom.cone)
    rng = np.random.default_rng(seed)
    rows = [(B, solver.solve(B)) for _, B in vt_wrenches.feasible(geom, rng, count, hover_wrench(v), kinds)]
    return geom, rows


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_most_cold_feasible_wrenches_are_settled_by_stage_one(name):
    _, rows = _cold_stages(name)
    stages = np.bincount([sol.stage for _, sol in rows], minlength=4)
    print(f"{name}: stages of {len(rows)} cold wrenches {stages.tolist()}")
    assert stages[3] == 0                      # feasible: never degraded
    assert stages[2] <= STAGE2_SHARE_MAX[name] * len(rows)


def test_near_boundary_wrenches_of_vt3_are_settled_by_stage_one():
    """1e-3 and 1e-5 inside the reachable set: every rotor at or near full thrust, where the
    uncapped Newton step along y ran away."""
    _, rows = _cold_stages("vt3", kinds=("boundary",), count=200)
    share = np.mean([sol.stage == 2 for _, sol in rows])
    print(f"vt3 near-boundary: {share:.1%} reach stage 2")
    assert share <= 0.12


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_stage_two_results_are_clarabels_optimum_and_certified(name):
    """The wrenches that stage 1 leaves (there must be some, or this test tests nothing): the
    optimum to 1e-6, the constraints to 1e-9, and a stage-1 certificate from the polish (the
    next call's warm start) for nearly all of them."""
    geom, rows = _cold_stages(name, count=COUNT if name == "vt6" else 2 * COUNT, seed=22)
    hard = [(B, sol) for B, sol in rows if sol.stage == 2]
    assert len(hard) >= 3
    certified = 0
    for B, sol in hard:
        ref = clarabel_ref.solve(geom.A, geom.thrust_max, geom.cone, B)
        if ref is not None:
            assert abs(sol.power - ref[1]) / max(ref[1], POWER_FLOOR) < 1e-6
        assert max(violations(geom, sol.U, B)) < 1e-9
        assert not sol.saturated and np.all(np.isfinite(sol.U))
        certified += sol.dual is not None
    assert certified >= math.ceil(0.8 * len(hard))
