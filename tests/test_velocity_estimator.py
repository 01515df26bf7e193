"""The ground's velocity Kalman filter (ground/control/velocity_estimator.py) against the alpha-beta
tracker, on a synthetic flight whose force input and mocap noise are known.

The vehicle flies a 1 rad/s circle of 0.5 m in the horizontal plane (the circle scenario's shape);
the acceleration it feels is the body force the ground commanded (applied after ``input_delay``,
through the rotors' first-order ``input_lag``) plus a constant drag-like bias.  The mocap sees the
position with 0.2 mm white noise at 120 Hz.  Thresholds: the Kalman velocity's error std below
1.5 mm/s (0.6 measured; the alpha-beta's is ~8 mm/s on the same samples, checked too) and its bias estimate
within 0.05 m/s^2 of the true one.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from ground.control.velocity_estimator import AppliedForce, EstimatorParams, VelocityKalman
from ground.position_loop import AlphaBeta

RATE, RADIUS, OMEGA = 120.0, 0.5, 1.0
MASS, G = 1.2, 9.81
DELAY, LAG = 0.023, 0.02
BIAS = np.array([0.15, -0.1, 0.0])      # m/s^2, unmodelled


def _params(**kw) -> EstimatorParams:
    base = dict(position_noise=2e-4, accel_noise=0.002, bias_walk=0.01, input_delay=DELAY, input_lag=LAG)
    return EstimatorParams(**{**base, **kw})


def _fly(seconds: float = 12.0, seed: int = 7, step: tuple[float, np.ndarray] | None = None):
    """(t, z, true v, commanded body forces) of the synthetic circle, integrated at 2400 Hz.

    ``step`` = (t_s, db): from t_s on the unmodelled acceleration is BIAS + db (a payload caught)."""
    rng = np.random.default_rng(seed)
    sub = 10
    h = 1.0 / (RATE * sub)
    pos, vel = np.array([RADIUS, 0.0, 1.0]), np.array([0.0, RADIUS * OMEGA, 0.0])
    force = AppliedForce(DELAY, LAG)
    out = []
    t = 0.0
    for k in range(int(seconds * RATE)):
        # the commanded world force (the ideal circle's centripetal plus hover), as a body [0, F_y, F_z]
        # with R = I (the attitude is level; the filter's rotation input is then the identity)
        want = -OMEGA ** 2 * np.array([RADIUS * math.cos(OMEGA * t), RADIUS * math.sin(OMEGA * t), 0.0])
        f_y = MASS * want[1]
        f_z = MASS * G
        z = pos + rng.normal(0.0, 2e-4, 3)
        out.append((t, z, vel.copy(), f_y, f_z, MASS * want[0]))
        force.command(t, f_y, f_z)
        for _ in range(sub):
            fy, fz = force.advance(t + h)
            acc = np.array([want[0], fy / MASS, fz / MASS - G]) + BIAS
            if step is not None and t >= step[0]:
                acc = acc + step[1]
            pos, vel = pos + h * vel + 0.5 * h * h * acc, vel + h * acc
            t += h
    return out


def test_kalman_velocity_beats_alpha_beta_and_finds_the_bias():
    kf, ab = VelocityKalman(_params()), AlphaBeta()
    theta_H = np.array([1.0 / MASS, 0.0, 0.0, 0.0])
    err_kf, err_ab = [], []
    for t, z, v, f_y, f_z, f_x in _fly():
        # the x force is not a body force of this vehicle: it enters as a known Theta_H2 term
        th = theta_H.copy()
        th[1] = f_x / MASS
        _, v_kf = kf.update(t, z, np.eye(3), th)
        kf.command(t, f_y, f_z)
        _, v_ab = ab.update(t, z)
        if t > 5.0:
            err_kf.append(v_kf - v)
            err_ab.append(v_ab - v)
    std_kf = float(np.std(np.asarray(err_kf)[:, :2]))
    std_ab = float(np.std(np.asarray(err_ab)[:, :2]))
    assert std_kf < 1.5e-3, (std_kf, std_ab)
    assert std_ab > 3.0 * std_kf, (std_kf, std_ab)
    assert np.allclose(kf.bias[:2], BIAS[:2], atol=0.05), kf.bias
    assert np.all(kf.velocity_std < 5e-3)
    assert kf.bias_reopened == [0, 0, 0]      # a consistent filter: no false alarm in 12 s


def test_without_the_input_model_the_bias_absorbs_the_manoeuvre():
    """Told no delay and no lag, the filter still tracks, but worse: the model is what buys the accuracy."""
    good, bad = VelocityKalman(_params()), VelocityKalman(_params(input_delay=0.0, input_lag=0.0))
    errs = {id(good): [], id(bad): []}
    for t, z, v, f_y, f_z, f_x in _fly(seconds=10.0):
        th = np.array([1.0 / MASS, f_x / MASS, 0.0, 0.0])
        for kf in (good, bad):
            _, vk = kf.update(t, z, np.eye(3), th)
            kf.command(t, f_y, f_z)
            if t > 4.0:
                errs[id(kf)].append(vk[1] - v[1])
    assert np.std(errs[id(bad)]) > 1.2 * np.std(errs[id(good)])


def test_applied_force_is_the_delayed_lagged_command():
    f = AppliedForce(delay=0.02, lag=0.05)
    f.command(0.0, 0.0, 1.0)
    f.command(0.1, 2.0, 1.0)
    assert f.advance(0.119) == pytest.approx((0.0, 1.0))          # not yet due
    assert f.advance(0.12 + 0.05)[0] == pytest.approx(2.0 * (1.0 - math.exp(-1.0)), rel=1e-9)


def test_stale_samples_and_bad_params_are_refused():
    kf = VelocityKalman(_params())
    th = np.array([1.0 / MASS, 0.0, 0.0, 0.0])
    kf.update(1.0, [0.0, 0.0, 1.0], np.eye(3), th)
    p, v = kf.update(1.0, [5.0, 5.0, 5.0], np.eye(3), th)
    assert np.allclose(p, [0.0, 0.0, 1.0]) and np.allclose(v, 0.0)
    with pytest.raises(ValueError):
        VelocityKalman(_params(position_noise=0.0))
    with pytest.raises(ValueError):
        AppliedForce(-1.0, 0.0)


def test_restart_forgets_the_track():
    """After a gap (ground/position_loop.py GAP_S) the filter starts over at the new sample, at rest."""
    kf = VelocityKalman(_params())
    th = np.array([1.0 / MASS, 0.0, 0.0, 0.0])
    for k in range(120):          # moving at 1 m/s along x
        kf.update(k / RATE, [k / RATE, 0.0, 1.0], np.eye(3), th)
        kf.command(k / RATE, 0.0, MASS * G)
    assert kf.v[0] == pytest.approx(1.0, abs=0.05)
    kf.restart()
    p, v = kf.update(5.0, [3.0, 2.0, 1.0], np.eye(3), th)
    assert np.allclose(p, [3.0, 2.0, 1.0]) and np.allclose(v, 0.0) and np.allclose(kf.bias, 0.0)


def test_a_bias_step_reopens_b_and_the_velocity_keeps_up():
    """A payload caught at 6 s (b steps by -0.8 m/s^2 on z, the pick-up's box): the innovation test
    re-opens z's b (and no other axis's), and 0.2-0.6 s after the step the velocity error on z stays
    under 15 mm/s (11 measured); without the test (gate inf) the random walk lags: 75 mm/s at 0.2 s,
    still 10 mm/s at 0.55 s.  (In the first 0.2 s the re-opened b overshoots: -29 mm/s.)"""
    step = (6.0, np.array([0.0, 0.0, -0.8]))
    tested = VelocityKalman(_params(innovation_window=12, innovation_gate=6.0, bias_reopen=0.3))
    plain = VelocityKalman(_params())
    worst = {id(tested): 0.0, id(plain): 0.0}
    for t, z, v, f_y, f_z, f_x in _fly(seconds=7.0, step=step):
        th = np.array([1.0 / MASS, f_x / MASS, 0.0, 0.0])
        for kf in (tested, plain):
            _, vk = kf.update(t, z, np.eye(3), th)
            kf.command(t, f_y, f_z)
            if 6.2 <= t <= 6.6:
                worst[id(kf)] = max(worst[id(kf)], abs(vk[2] - v[2]))
    assert tested.bias_reopened[2] >= 1 and tested.bias_reopened[:2] == [0, 0], tested.bias_reopened
    assert plain.bias_reopened == [0, 0, 0]
    assert worst[id(tested)] < 0.015, worst
    assert worst[id(plain)] > 0.030, worst
    assert tested.bias[2] == pytest.approx(BIAS[2] - 0.8, abs=0.1)
