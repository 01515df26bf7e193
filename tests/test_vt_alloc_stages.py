"""Which stage of the minimum-power allocation (firmware/allocation/min_power.py) settles a cold
wrench, and what stage 2 returns.

Stage 1 (Newton on the rotor partition) is the fast path; stage 2 (the interior point, then
stage 1 again as a polish) costs about ten times as much, so the share of cold wrenches that
reach it sets the allocation's p99 (tools/bench_vt_allocation.py).  Measured on 1000 random
feasible wrenches (seed 1): 13 % (vt3) and 17 % (vt6) reached stage 2 before stage 1's y step
was capped and vt6's continuation went through 1e-6; 1 % and 6 % after.  The thresholds
here (on another seed) sit between the two, so the test fails if either change is undone;
the near-boundary wrenches are vt3's hard case (45 % reached stage 2 before, 3 % after).  Then
stage 1 learnt to leave a cycle of partitions (one rotor switched per step once a partition comes
back) and to give up a start that stalls: vt6's share fell to 0 of 400 (7 before), and the
wrenches that showed each failure are kept here by value.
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
#: vt6's was 0.11; since stage 1 switches one rotor at a time once its partitions cycle, 0 of these
#: 400 reach stage 2 (7 before)
STAGE2_SHARE_MAX = {"vt3": 0.05, "vt6": 0.01}
#: wrenches of the bench's random set (tools/bench_vt_allocation.timing, seed 1) whose cold stage 1
#: cycled between partitions with period 3-5 until its step bound, both starts: vt6's j = 6, 26, 380
#: went to stage 2 (56-65 steps), j = 128 to stage 3 -- degraded, though feasible
CYCLED = [
    [-1.0907724269899972, -0.7516592621477964, 6.21685108350537, 0.056573287522959814, -0.2484631273767402,
     3.3387819559710348],
    [-0.8685282295147061, 11.830966167982988, 5.461470302532486, 0.1088462880408945, -0.01748788235446061,
     -2.430657306579148],
    [-0.9587698653021057, -1.8739194208762404, 4.310479334676703, -0.7845285909996126, 0.586496356091911,
     0.23148317844550223],
    [-0.23709669987881776, -0.604847786865963, 7.352912178656074, -0.35413423616639256, 0.9129899062339419,
     -0.2820840828368616],
]
#: ... whose first cold start sat at one point for 20 steps (a rotor in between at rho = 0, the Newton
#: step no descent direction): 31-35 steps in all before, the second start settling them
STALLED = {
    "vt3": [[2.2114725241072315, 1.418800311801098, 2.2133472955114315, 0.5242718318756011, 0.3468237617045355,
             -0.859201643256022],
            [2.8634416034439045, 2.3596486346441026, 0.9184478132171283, 0.15208998148012365, 0.11032101012602488,
             -1.1523230307062617]],
    "vt6": [[-2.2005400118997867, -0.323115931051766, 0.6330894609159575, 0.03520864019039661, 0.19509669317161552,
             0.08680534794087455]],
}
#: a feasible vt6 wrench (of 3200, seed 22) whose interior point stalled at a score of 5e-8 with two
#: rotors' h_i 4e-5 from 1: read in between, the polish failed at every iterate, and it was degraded
STALLED_INTERIOR = [-7.988505534407712, -6.865590594934638, 4.79141981770705, -0.1159114187901274,
                    0.21834479420870084, 0.4823619857925351]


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


def _is_clarabels_optimum(geom, B, sol):
    ref = clarabel_ref.solve(geom.A, geom.thrust_max, geom.cone, B)
    if ref is not None:
        assert abs(sol.power - ref[1]) / max(ref[1], POWER_FLOOR) < 1e-6
    assert max(violations(geom, sol.U, B)) < 1e-9
    assert not sol.saturated and np.all(np.isfinite(sol.U))


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_stage_two_results_are_clarabels_optimum_and_certified(name):
    """The wrenches that stage 1 leaves (there must be some, or this test tests nothing: vt6 needs
    3200 draws for 7 of them): the optimum to 1e-6, the constraints to 1e-9, and a stage-1
    certificate from the polish (the next call's warm start) for nearly all of them."""
    geom, rows = _cold_stages(name, count=8 * COUNT if name == "vt6" else 2 * COUNT, seed=22)
    hard = [(B, sol) for B, sol in rows if sol.stage == 2]
    assert len(hard) >= 3
    certified = 0
    for B, sol in hard:
        _is_clarabels_optimum(geom, B, sol)
        certified += sol.dual is not None
    assert certified >= math.ceil(0.8 * len(hard))


def _solver(name):
    geom = VectorThrustGeometry.from_vehicle(params.load_vehicle(name))
    return geom, MinPowerSolver(geom.A, geom.thrust_max, geom.cone)


def test_partitions_that_cycled_are_settled_by_stage_one():
    geom, solver = _solver("vt6")
    for B in CYCLED:
        sol = solver.solve(np.array(B))
        assert sol.stage == 1 and sol.steps <= 24
        _is_clarabels_optimum(geom, np.array(B), sol)


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_a_cold_start_that_stalls_is_given_up_early(name):
    geom, solver = _solver(name)
    for B in STALLED[name]:
        sol = solver.solve(np.array(B))
        assert sol.stage == 1 and sol.steps <= 20
        _is_clarabels_optimum(geom, np.array(B), sol)


def test_an_interior_point_that_stalls_near_a_degenerate_optimum_is_polished_not_degraded():
    geom, solver = _solver("vt6")
    sol = solver.solve(np.array(STALLED_INTERIOR))
    _is_clarabels_optimum(geom, np.array(STALLED_INTERIOR), sol)


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_a_wrench_one_rotor_makes_alone_is_settled_by_the_closed_form(name):
    """Every thrust along F with power ||F|| (cold_starts.parallel): vt6 has more rotors than the
    split's 4 equations, and its least-norm split of such a wrench has negative thrusts -- those rotors
    are now taken out and the split solved again.  Before, vt6's went to Newton: 14 steps at p50 (the
    bench's random set), the slowest kind of its cold wrenches."""
    geom, solver = _solver(name)
    rng = np.random.default_rng(23)
    wrenches = [B for _, B in vt_wrenches.feasible(geom, rng, 30, hover_wrench(params.load_vehicle(name)),
                                                     kinds=("single",))]
    for B in wrenches:
        sol = solver.solve(B)
        assert sol.stage == 1 and sol.steps == 0
        _is_clarabels_optimum(geom, B, sol)
