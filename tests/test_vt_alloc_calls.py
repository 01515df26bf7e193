"""What one call of the vector-thrust allocator (firmware/allocation/vector_thrust.py) does besides
solving: its compiled code allocates nothing on the heap, and each result owns its arrays.

Stage 1's scratch (partition_newton.workspace) lives in the allocator's packed data and is reused from
call to call; before, every warm call made 19 heap allocations in numba's runtime (22 counted with the 3
arguments' unboxing) and a cold stage-1 call 40-55, each a malloc and a free in the 300 Hz cycle and more
cache lines to fetch where the caches are cold.  numba's runtime counts its allocations only once
enabled (``memsys_enable_stats``, numba's own test suite's switch).
"""
from __future__ import annotations

import numpy as np
import pytest
from numba.core.runtime import _nrt_python, rtsys

import params
from firmware.allocation.min_power import MinPowerSolver
from firmware.allocation.vector_thrust import VectorThrustAllocator, VectorThrustGeometry
from params.vt_schema import hover_wrench
from tests.reference import vt_wrenches

#: numba wraps each array argument of a compiled call in a MemInfo of its own (the buffer, the wrench,
#: the output): the allocations a call makes before any code of ours runs
UNBOXED_ARGUMENTS = 3


def _drifting(v, rng, count):
    """Hover, drifting as 300 Hz samples of a flight do (warm starts at work)."""
    B, out = np.asarray(hover_wrench(v), dtype=float), []
    for _ in range(count):
        B = B + rng.normal(0.0, 1.0, 6) * np.array([0.02, 0.02, 0.02, 0.002, 0.002, 0.002])
        out.append(B)
    return out


def _allocations_per_call(allocate, wrenches) -> float:
    _nrt_python.memsys_enable_stats()
    before = rtsys.get_allocation_stats()
    for B in wrenches:
        allocate(B)
    after = rtsys.get_allocation_stats()
    return (after.alloc - before.alloc) / len(wrenches)


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_a_warm_call_and_a_stage_one_cold_call_allocate_nothing_in_compiled_code(name):
    v = params.load_vehicle(name)
    geom = VectorThrustGeometry.from_vehicle(v)
    rng = np.random.default_rng(3)
    flight = _drifting(v, rng, 40)
    alloc = VectorThrustAllocator(geom)
    alloc.allocate(flight[0])
    assert all(alloc.allocate(B).stage == 1 for B in flight[1:5])
    assert _allocations_per_call(alloc.allocate, flight[5:]) == UNBOXED_ARGUMENTS

    cold = []                      # independent wrenches that stage 1 settles (a fresh allocator each: cold)
    for _, B in vt_wrenches.feasible(geom, rng, 24, hover_wrench(v), kinds=("interior", "single", "limits")):
        if VectorThrustAllocator(geom).allocate(B).stage == 1:
            cold.append(B)
    assert len(cold) >= 20
    calls = [_allocations_per_call(VectorThrustAllocator(geom).allocate, [B]) for B in cold]
    assert max(calls) == UNBOXED_ARGUMENTS


def test_a_kept_result_is_not_changed_by_later_calls():
    v = params.load_vehicle("vt3")
    geom = VectorThrustGeometry.from_vehicle(v)
    alloc = VectorThrustAllocator(geom)
    wrenches = _drifting(v, np.random.default_rng(4), 3)
    first = alloc.allocate(wrenches[0])
    kept = [np.array(x, copy=True) for x in first[:6]]
    for B in wrenches[1:]:
        alloc.allocate(B)
    for a, b in zip(first[:6], kept):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(first.wrench, wrenches[0], atol=1e-9)


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_a_warm_start_from_the_same_wrench_is_certified_at_once(name):
    """The warm start is the previous result's (y, partition, rho): for the same wrench it is already
    the optimum.  (A restructuring of the starts once ran the force-direction start over it before the
    warm one: every warm call then failed at its first residual and was solved cold -- right, and twice
    as slow -- which no accuracy test saw.)"""
    v = params.load_vehicle(name)
    geom = VectorThrustGeometry.from_vehicle(v)
    solver = MinPowerSolver(geom.A, geom.thrust_max, geom.cone)
    for B in _drifting(v, np.random.default_rng(5), 10):
        cold = solver.solve(B)
        again = solver.solve(B, cold)
        assert again.stage == 1 and again.steps == 0
        np.testing.assert_allclose(again.U, cold.U, atol=1e-9 * geom.thrust_max)
