"""The H-quad allocation's compiled saturated path (firmware/allocation/hquad_kernels.py, hquad_roots.py,
cpython_float.py) against what it replaced and against independent references.

* The allocator's outputs on recorded wrenches equal those of the Python allocation before the
  compilation (tests/data/hquad_allocation_record.npz, made by tests/allocation_record.py from commit
  1ec9347): branch, saturated and the reduced axes exactly, thrusts and angles to 1e-10 (N, rad; the
  sextics' roots differ in round-off, ~1e-12; test_allocation.py's thresholds are 1e-9 and 1e-6).
* py_hypot is CPython's math.hypot to the last bit (numba's is C's, which is not).
* The real roots of sextics on a window agree with numpy's companion-matrix eigenvalues (what the
  solver used), degenerate polynomials included.
"""
from __future__ import annotations

import math
from pathlib import Path

import numba
import numpy as np
import pytest

import params
from firmware.allocation import AXES, Allocator, optimal
from firmware.allocation import hquad_allocate
from firmware.allocation.cpython_float import py_hypot
from firmware.allocation.hquad_roots import real_roots_on

from .allocation_record import SETS, outputs

RECORD = Path(__file__).resolve().parent / "data" / "hquad_allocation_record.npz"
FLOAT_TOL = 1e-10         # N, rad
EPS = np.finfo(float).eps
IMAG_TOL = 1e-7           # the solver's old test of an eigenvalue as real: |imag| <= IMAG_TOL (1 + |real|)


def test_the_allocation_on_recorded_wrenches_is_the_python_one_it_replaced():
    record = np.load(RECORD)
    now = outputs(Allocator, optimal, AXES, params.load_vehicle("hquad"), {s: record[f"{s}_in"] for s in SETS})
    for name in SETS:
        before, after = record[f"{name}_out"], now[name]
        assert before.shape == after.shape == (300, 9)
        np.testing.assert_array_equal(after[:, 6:], before[:, 6:], err_msg=name)          # branch, flags
        np.testing.assert_allclose(after[:, :6], before[:, :6], rtol=0.0, atol=FLOAT_TOL, err_msg=name)
    # the record exercises the saturated path: thrust and yaw reductions, boundary optima
    assert record["fresh_out"][:, 7].all() and (record["sequence_b_out"][:, 7] == 1.0).mean() > 0.5
    assert set(record["fresh_out"][:, 8]) >= {3.0, 16.0, 19.0}
    assert (record["optimal_out"][:, 6] == 2.0).all()


@numba.njit
def _hypots(x, y, out, numba_own):
    for i in range(x.size):
        out[i] = math.hypot(x[i], y[i]) if numba_own else py_hypot(x[i], y[i])


def test_py_hypot_is_cpythons_hypot_to_the_last_bit():
    rng = np.random.default_rng(7)
    n = 200_000
    x = rng.normal(size=n) * 10.0 ** rng.uniform(-150, 150, n)
    y = x * rng.normal(size=n) * 10.0 ** rng.integers(-9, 3, n)
    y[::50] = 0.0
    special = [(0.0, 0.0), (-0.0, 0.0), (3.0, 4.0), (math.inf, math.nan), (math.nan, -math.inf), (math.nan, 1.0),
               (1e308, 1e308), (-2.5, 1e-300), (8.0, 8.0 * (1 + 2 ** -52))]
    x = np.concatenate([x, [a for a, _ in special]])
    y = np.concatenate([y, [b for _, b in special]])
    reference = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist())])
    ours, cs = np.empty_like(x), np.empty_like(x)
    _hypots(x, y, ours, False)
    _hypots(x, y, cs, True)
    same = (ours == reference) | (np.isnan(ours) & np.isnan(reference))
    assert same.all(), list(zip(x[~same][:3], y[~same][:3]))
    assert (cs != reference).sum() > 10       # C's hypot (numba's math.hypot) is not CPython's: the test can tell


def _numpy_real_roots(coef, lo, hi):
    """What the solver took as the real roots on [lo, hi]: the companion matrix's eigenvalues within
    IMAG_TOL of the real axis (np.roots trims exact leading zeros as the solver's degenerate branch did),
    a multiple root once (a candidate twice is the same candidate)."""
    roots = sorted(r.real for r in np.roots(coef) if abs(r.imag) <= IMAG_TOL * (1.0 + abs(r.real)) and lo <= r.real <= hi)
    return [r for i, r in enumerate(roots) if i == 0 or r - roots[i - 1] > 1e-6]


def _extended(coef, r):
    """The root of the polynomial coef (its float coefficients as they are) near r, by Newton in
    x87 extended precision: the reference both are measured against."""
    c = np.asarray(coef, dtype=np.longdouble)
    x = np.longdouble(r)
    for _ in range(8):
        f, df = np.longdouble(0.0), np.longdouble(0.0)
        for a in c:
            df, f = df * x + f, f * x + a
        if df == 0:
            break
        x -= f / df
    return x


def _ours(coef, lo, hi):
    out = np.empty(8)
    return sorted(out[:real_roots_on(np.asarray(coef, dtype=float), lo, hi, out)].tolist())


def test_real_roots_of_random_sextics_on_a_window_are_numpys_and_at_least_as_accurate():
    rng = np.random.default_rng(11)
    lo, hi = -2.0, 2.5
    checked = well = 0
    for _ in range(3000):
        n_pairs = int(rng.integers(0, 4))
        real = rng.uniform(-3.0, 3.0, 6 - 2 * n_pairs)
        pairs = rng.uniform(-3.0, 3.0, n_pairs) + 1j * rng.uniform(1e-3, 2.0, n_pairs)
        coef = np.real(np.poly(np.concatenate([real, pairs, pairs.conj()]))) * 10.0 ** rng.uniform(-3, 3)
        if len(real) and ((len(real) > 1 and np.diff(np.sort(real)).min() < 1e-3)
                          or np.abs(np.subtract.outer(real, [lo, hi])).min() < 1e-6):
            continue                 # clustered roots or roots at the window's ends: ambiguous for both
        true = sorted(x for x in real if lo <= x <= hi)
        theirs, ours = _numpy_real_roots(coef, lo, hi), _ours(coef, lo, hi)
        assert len(ours) == len(theirs) == len(true), (coef, true, theirs, ours)
        for a, b in zip(theirs, ours):
            t = _extended(coef, a)
            # the accuracy a root of these float coefficients allows: round-off in p over p'
            attainable = 4.0 * EPS * float(np.polyval(np.abs(coef), abs(a)) / abs(np.polyval(np.polyder(coef), a)))
            assert abs(b - t) <= max(abs(a - t), attainable), (t, a, b)
            if attainable < 1e-14:    # well conditioned: numpy's to 1e-12
                assert abs(b - a) <= 1e-12 * (1.0 + abs(a)), (a, b)
                well += 1
        checked += 1
    assert checked > 2500 and well > 2000


@pytest.mark.parametrize("coef, lo, hi, expected", [
    (np.poly([0.3, 0.3, 1.0 + 1.0j, 1.0 - 1.0j, -0.5, 4.0]), -1.0, 1.0, [-0.5, 0.3]),       # a double root: once
    ([1.0, 0.0, 1e-18], -1.0, 1.0, [0.0]),                               # a pair 1e-9 off the axis: taken
    ([1.0, 0.0, 1e-10], -1.0, 1.0, []),                                  # 1e-5 off the axis: not
    ([0.0, 0.0, 1.0, 0.0, -1.0, 0.5, 0.1], -3.0, 3.0, None),              # exact leading zeros: degree 4
    ([0.0, 2.0, -1.0, 0.0, 0.0, 0.0, 0.0], -1.0, 1.0, [0.0, 0.5]),        # roots at 0 (trailing zeros)
    ([0.0] * 7, -1.0, 1.0, []),                                           # p = 0: no roots
    (np.poly([-1.0, 0.25, 2.0, 5.0, 6.0, 7.0]), -1.0, 2.0, [-1.0, 0.25, 2.0]),    # roots at the window's ends
])
def test_real_roots_of_degenerate_polynomials(coef, lo, hi, expected):
    ours = _ours(coef, lo, hi)
    if expected is None:
        expected = _numpy_real_roots(coef, lo, hi)
        assert expected                          # the case has roots on the window
    assert len(ours) == len(expected), (ours, expected)
    np.testing.assert_allclose(ours, expected, atol=1e-7)
    theirs = _numpy_real_roots(coef, lo - 1e-9, hi + 1e-9)
    assert len(theirs) == len(ours)
    np.testing.assert_allclose(ours, theirs, atol=1e-7)


def test_the_kernels_are_compiled_when_the_allocator_is_built_not_in_a_cycle():
    Allocator.from_vehicle(params.load_vehicle("hquad"))
    for kernel in (hquad_allocate.allocate, hquad_allocate.optimal):
        assert kernel.signatures, kernel
