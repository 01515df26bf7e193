"""The H-quad allocation's outputs on recorded wrenches, as one array per case set: what
tests/test_allocation_compiled.py compares with tests/data/hquad_allocation_record.npz, the same
function applied to the Python allocation before its saturated path was compiled (commit 1ec9347).

Three sets of wrenches: ``sequence_a``, ``sequence_b`` (two 300-call slices of the firmware bench's
allocator calls, tools/bench_firmware.py's inputs: its hover and its circle, replayed through one
Allocator each, the warm start at work), ``fresh`` (random saturating wrenches, a fresh Allocator
each) and ``optimal`` (random feasible wrenches whose optimum is on the boundary: solver.optimal).
A row of the outputs: F1..F4, alpha, beta, the branch's index in BRANCHES, saturated, and the
reduced axes as a bit mask over AXES (-1 in every column: no solution).
"""
from __future__ import annotations

import numpy as np

BRANCHES = ("equal", "mirror", "boundary")
SETS = ("sequence_a", "sequence_b", "fresh", "optimal")


def _row(F, alpha, beta, branch, saturated, reduced, axes):
    mask = sum(1 << axes.index(name) for name in reduced)
    return [*F, alpha, beta, BRANCHES.index(branch), float(saturated), mask]


def outputs(allocator_cls, optimal, axes, vehicle, inputs: dict) -> dict:
    """{set: (n, 9) array} for the wrenches of ``inputs`` ({set: (n, 5) array})."""
    geometry, limits = allocator_cls.from_vehicle(vehicle).geometry, allocator_cls.from_vehicle(vehicle).limits
    out = {}
    for name in ("sequence_a", "sequence_b"):
        alloc = allocator_cls(geometry, limits)
        rows = []
        for B in inputs[name]:
            r = alloc.allocate(B)
            rows.append(_row(r.F.tolist(), r.alpha, r.beta, r.branch, r.saturated, r.reduced, axes))
        out[name] = np.array(rows)
    rows = []
    for B in inputs["fresh"]:
        r = allocator_cls(geometry, limits).allocate(B)
        rows.append(_row(r.F.tolist(), r.alpha, r.beta, r.branch, r.saturated, r.reduced, axes))
    out["fresh"] = np.array(rows)
    rows = []
    for B in inputs["optimal"]:
        sol = optimal(tuple(float(x) for x in B), geometry, limits)
        rows.append([-1.0] * 9 if sol is None else _row(sol[:4], sol[4], sol[5], sol[6], False, (), axes))
    out["optimal"] = np.array(rows)
    return out
