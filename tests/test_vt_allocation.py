"""The vector-thrust allocation (firmware/allocation/min_power.py, vector_thrust.py) against
Clarabel on random feasible wrenches, its forward model, (2.32), and its degradation.

Feasible wrenches (tests/reference/vt_wrenches.py): B = A U for thrust vectors drawn inside
the limits -- interior ones, ones a single rotor makes alone, ones with every rotor at its
thrust and tilt limits, and near-infeasible ones 1e-3 and 1e-5 inside the boundary of the
reachable set -- and flight-like ones.  Thresholds: the optimal power sum ||U_i|| equal to
Clarabel's to 1e-6 relative (Clarabel at gap tolerance 1e-10; relative to 1 mN where the
optimum is below it: an all-off draw makes B = 0, where Clarabel says 1.6e-12), every
constraint met to 1e-9 (N, or N m) by our solution, none flagged saturated.  make test runs a few hundred;
``make bench`` (tools/bench_vt_allocation.py) runs the same comparison on thousands.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import params
from firmware.allocation.vector_thrust import (VectorThrustAllocator, VectorThrustGeometry, rotor_commands,
                                               rotor_directions, thrust_vectors, wrench)
from firmware.frames import rot_be
from params.vt_schema import hover_wrench
from tests.reference import min_power_clarabel as clarabel_ref
from tests.reference import vt_wrenches

N_FEASIBLE = {"vt3": 240, "vt6": 120}
POWER_FLOOR = 1e-3      # N: the power difference is relative to the optimum, or to 1 mN below it (B ~ 0)


def random_feasible(geom, rng, count, kinds=vt_wrenches.KINDS):
    v = params.load_vehicle("vt3" if geom.n == 3 else "vt6")
    return (B for _, B in vt_wrenches.feasible(geom, rng, count, hover_wrench(v), kinds))


def flight_like(v, rng, count):
    """Wrenches of flight: any attitude up to 1 rad per axis, 2 m/s^2 per axis, the CoM torque
    and 0.15 N m per axis on top (the spiral of 2.5 tilts the body 73 deg)."""
    for _ in range(count):
        R = rot_be(*rng.uniform(-1.0, 1.0, 3))
        f = R.T @ (v.mass * (np.array([0, 0, 9.81]) + rng.uniform(-2, 2, 3)))
        tau = np.cross(v.com, R.T @ np.array([0, 0, v.mass * 9.81])) + rng.uniform(-0.15, 0.15, 3)
        yield np.concatenate([f, tau])


def violations(geom, U, B):
    U = np.asarray(U).reshape(geom.n, 3)
    eq = np.max(np.abs(geom.A @ U.ravel() - B))
    thrust = np.max(np.sqrt((U * U).sum(1)) - geom.thrust_max)
    tilt = np.max(np.hypot(U[:, 0], U[:, 1]) - math.tan(geom.cone) * U[:, 2])
    return eq, thrust, tilt


def compare(geom, wrenches):
    """Per wrench: (kind, stage, saturated, power difference to Clarabel relative to
    max(optimum, POWER_FLOOR) (nan when Clarabel does not report Solved), worst violation)."""
    alloc = VectorThrustAllocator(geom)
    rows = []
    for kind, B in wrenches:
        ref = clarabel_ref.solve(geom.A, geom.thrust_max, geom.cone, B)
        got = alloc.allocate(B)
        rel = math.nan if ref is None else abs(got.power - ref[1]) / max(ref[1], POWER_FLOOR)
        rows.append((kind, got.stage, got.saturated, rel, max(violations(geom, got.U, B))))
    return rows


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_every_feasible_wrench_gets_clarabels_optimum(name):
    """Every kind of feasible wrench, flight-like ones too, one allocator in turn (so the warm
    start is at work between unrelated wrenches): Clarabel's optimum to 1e-6, constraints to
    1e-9, never saturated; Clarabel itself must solve at least 98 % of them."""
    v = params.load_vehicle(name)
    geom = VectorThrustGeometry.from_vehicle(v)
    rng = np.random.default_rng(11)
    wrenches = list(vt_wrenches.feasible(geom, rng, N_FEASIBLE[name], hover_wrench(v)))
    wrenches += [("flight", B) for B in flight_like(v, rng, N_FEASIBLE[name] // 4)]
    rows = compare(geom, wrenches)
    rel = np.array([r[3] for r in rows])
    print(f"{name}: {len(rows)} wrenches, stages {np.bincount([r[1] for r in rows]).tolist()}, "
          f"worst relative power difference {np.nanmax(rel):.1e}, worst violation {max(r[4] for r in rows):.1e}")
    assert not any(r[2] for r in rows)
    assert np.sum(np.isnan(rel)) <= 0.02 * len(rows)
    assert np.nanmax(rel) < 1e-6
    assert max(r[4] for r in rows) < 1e-9


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_wrenches_beyond_the_reachable_set_are_flagged(name):
    """Beyond the boundary (1e-3 to 50 % past a support point): flagged saturated, finite, in
    the limits; the wrench made is reachable, so it differs from B."""
    v = params.load_vehicle(name)
    geom = VectorThrustGeometry.from_vehicle(v)
    alloc = VectorThrustAllocator(geom)
    rng = np.random.default_rng(12)
    for B in vt_wrenches.infeasible(geom, rng, 12, hover_wrench(v)):
        got = alloc.allocate(B)
        assert got.saturated
        assert np.all(np.isfinite(got.U)) and np.all(np.isfinite(got.omega))
        _, thrust, tilt = violations(geom, got.U, B)
        assert thrust < 1e-9 and tilt < 1e-9


def test_hover_needs_no_more_than_the_weight_bound_and_is_stage_one():
    """Level hover of vt3 with its CoM offset: sum ||U_i|| >= m g (the triangle inequality), the
    solution is interior (Newton stage) and its wrench is the hover wrench."""
    v = params.load_vehicle("vt3")
    alloc = VectorThrustAllocator.from_vehicle(v)
    B = hover_wrench(v)
    got = alloc.allocate(B)
    assert got.stage == 1 and not got.saturated
    assert got.power >= v.mass * 9.81 - 1e-9
    np.testing.assert_allclose(got.wrench, B, atol=1e-9)


@pytest.mark.parametrize("name", ["vt3", "vt6"])
def test_forward_model_returns_the_wrench(name):
    """Allocation, then (2.32) to speeds and angles, then the forward model: B back to 1e-9."""
    geom = VectorThrustGeometry.from_vehicle(params.load_vehicle(name))
    alloc = VectorThrustAllocator(geom)
    rng = np.random.default_rng(5)
    for B in random_feasible(geom, rng, 100, kinds=("interior", "limits", "boundary")):
        a = alloc.allocate(B)
        U = thrust_vectors(geom, a.omega, a.alpha, a.beta)
        np.testing.assert_allclose(wrench(geom, U), a.wrench, atol=1e-9)
        assert np.all(np.abs(a.alpha) <= geom.cone + 1e-12) and np.all(np.abs(a.beta) <= geom.cone + 1e-12)


def test_2_32_inverts_the_rotor_direction_with_atan2():
    """alpha beyond +-90 deg of the printed arctan's range is recovered; d_i is the third column
    of Rz Rx Ry (checked against the matrix product)."""
    geom = VectorThrustGeometry.from_vehicle(params.load_vehicle("vt3"))
    rng = np.random.default_rng(2)
    for _ in range(100):
        alpha, beta = rng.uniform(-1.5, 1.5, 3), rng.uniform(-1.5, 1.5, 3)
        d = rotor_directions(geom.gamma, alpha, beta)
        for i, (g, a, b) in enumerate(zip(geom.gamma, alpha, beta)):
            rz = np.array([[math.cos(g), -math.sin(g), 0], [math.sin(g), math.cos(g), 0], [0, 0, 1]])
            rx = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
            ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
            np.testing.assert_allclose(d[i], (rz @ rx @ ry)[:, 2], atol=1e-14)
        F, omega, a2, b2 = rotor_commands(geom, 2.0 * d)
        np.testing.assert_allclose(F, 2.0, atol=1e-12)
        np.testing.assert_allclose(a2, alpha, atol=1e-9)
        np.testing.assert_allclose(b2, beta, atol=1e-9)


@pytest.mark.parametrize("B, kept", [
    ([0, 0, 30.0, 0, 0, 0], "torque"),                  # more thrust than 3 x 4 N
    ([0, 0, 5.0, 0.2, -0.1, 6.0], "roll_pitch"),        # yaw beyond reach (3 x 4 N x 0.33 m = 4 N m)
])
def test_infeasible_wrench_is_degraded_flagged_and_finite(B, kept):
    """Beyond the limits: flagged, finite, within the limits, and the roll/pitch torque (the
    highest priority) kept to 1e-3 N m where it alone is reachable (the weighted-L1 degradation
    of min_power.py: lower-weight axes give way first)."""
    geom = VectorThrustGeometry.from_vehicle(params.load_vehicle("vt3"))
    a = VectorThrustAllocator(geom).allocate(B)
    assert a.saturated
    assert np.all(np.isfinite(a.U)) and np.all(np.isfinite(a.alpha)) and np.all(np.isfinite(a.omega))
    eq, thrust, tilt = violations(geom, a.U, a.wrench)
    assert thrust < 1e-9 and tilt < 1e-9
    np.testing.assert_allclose(a.wrench[3:5], np.asarray(B)[3:5], atol=1e-3)


def test_non_finite_wrench_is_refused():
    alloc = VectorThrustAllocator.from_vehicle(params.load_vehicle("vt3"))
    for bad in ([np.nan, 0, 5, 0, 0, 0], [0, 0, np.inf, 0, 0, 0], [0, 0, 5]):
        with pytest.raises(ValueError):
            alloc.allocate(bad)


def test_an_iterate_on_the_cone_boundary_is_a_breakdown_handled_not_a_zero_division():
    """Found in the stack (vt3's take-off, real time): this infeasible wrench drove stage 3's
    interior-point iterate onto a cone's boundary by rounding, where the compiled step length divided
    by zero and the firmware's cycle raised (motors off for that cycle).  It is degraded and flagged."""
    B = [-0.22610004379920445, -0.6335651023445248, 2.3063319299012326, -0.22319124549908764, -0.4,
         -0.1587132357615722]
    geom = VectorThrustGeometry.from_vehicle(params.load_vehicle("vt3"))
    a = VectorThrustAllocator(geom).allocate(B)
    assert a.saturated and np.all(np.isfinite(a.U)) and np.all(np.isfinite(a.alpha))
    eq, thrust, tilt = violations(geom, a.U, a.wrench)
    assert eq < 1e-9 and thrust < 1e-9 and tilt < 1e-9


def test_a_random_walk_of_wrenches_warm_started_never_raises_and_stays_within_the_limits():
    """20 000 warm-started calls along a seeded random walk about the hover, in and out of the
    reachable set (steps from 1e-6 to 0.1, some components zeroed): as the 300 Hz loop calls it."""
    v = params.load_vehicle("vt3")
    geom = VectorThrustGeometry.from_vehicle(v)
    alloc = VectorThrustAllocator(geom)
    rng = np.random.default_rng(1)
    B = hover_wrench(v)
    worst = 0.0
    for _ in range(20_000):
        B = B + rng.normal(0, rng.choice([1e-6, 1e-4, 1e-2, 0.1]), 6) * [1, 1, 1, 0.2, 0.2, 0.05]
        B = np.clip(B, [-1, -1, 2, -0.4, -0.4, -0.4], [1, 1, 8, 0.4, 0.4, 0.4])
        if rng.random() < 0.01:
            B[rng.integers(6)] = 0.0
        a = alloc.allocate(B)
        assert np.all(np.isfinite(a.U)) and np.all(np.isfinite(a.alpha)) and np.all(np.isfinite(a.beta))
        eq, thrust, tilt = violations(geom, a.U, a.wrench)
        worst = max(worst, thrust, tilt)
        if not a.saturated:
            assert eq < 1e-9
    assert worst < 1e-9
