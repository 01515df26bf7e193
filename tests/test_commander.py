"""The firmware's commander: arming, modes and failsafes, every transition of its docstring, with numbers."""
from __future__ import annotations

import math

import pytest

from firmware.commander import Commander, Inputs, Limits, Mode

DT = 1.0 / 300.0
DEG = math.pi / 180.0


def inputs(now=0.0, ahrs_age=0.003, uplink_age=0.01, roll=0.0, pitch=0.0, error_inf=0.0, climb=0.0, **kw):
    """A healthy cycle unless told otherwise: fresh AHRS and uplink, level, no error, not climbing."""
    return Inputs(now=now, ahrs_age=ahrs_age, uplink_age=uplink_age, roll=roll, pitch=pitch,
                  error_inf=error_inf, climb=climb, **kw)


def run(cmd: Commander, t0: float, t1: float, **kw) -> list[tuple[float, Mode]]:
    """update() at 300 Hz over [t0, t1) with the same inputs; the (time, mode) of every cycle."""
    out = []
    for k in range(round((t1 - t0) / DT)):
        t = t0 + k * DT
        out.append((t, cmd.update(inputs(now=t, **kw))))
    return out


def first(trace, mode) -> float:
    """Time of the first cycle flown in ``mode``."""
    return next(t for t, m in trace if m == mode)


def armed(limits: Limits | None = None, t: float = 0.0) -> Commander:
    cmd = Commander(limits or Limits())
    cmd.update(inputs(now=t))
    assert cmd.arm() == (True, "armed") and cmd.mode == Mode.ARMED
    cmd.take_events()
    return cmd


# ============================================================================ arming
def test_arm_before_the_first_cycle_is_refused():
    cmd = Commander(Limits())
    assert cmd.arm() == (False, "firmware not running yet") and cmd.mode == Mode.DISARMED


@pytest.mark.parametrize("bad, reason", [
    (dict(ahrs_age=0.25), "no fresh attitude from the flight controller (last 0.25 s ago)"),
    (dict(ahrs_age=math.inf), "no fresh attitude from the flight controller (last inf s ago)"),
    (dict(roll=15 * DEG), "not level: tilt 15.0 deg > 10 deg"),
    (dict(pitch=-12.5 * DEG), "not level: tilt 12.5 deg > 10 deg"),
    (dict(uplink_age=math.inf), "no setpoint from the ground"),
    (dict(uplink_age=0.6), "no setpoint from the ground"),
    (dict(params_valid=False), "parameters invalid"),
])
def test_arming_is_refused_with_the_reason(bad, reason):
    cmd = Commander(Limits())
    cmd.update(inputs(**bad))
    ok, text = cmd.arm()
    assert not ok and text == reason
    assert cmd.mode == Mode.DISARMED
    assert cmd.take_events() == ["arming refused: " + reason]     # the refusal goes out as STATUSTEXT too


def test_every_failed_check_is_named_and_force_overrides_them():
    cmd = Commander(Limits())
    cmd.update(inputs(ahrs_age=0.5, roll=20 * DEG, uplink_age=math.inf))
    ok, text = cmd.arm()
    assert not ok and text.count(";") == 2
    assert "0.50 s" in text and "20.0 deg" in text and "no setpoint" in text
    assert cmd.arm(force=True) == (True, "armed") and cmd.mode == Mode.ARMED
    assert cmd.take_events()[-1] == "armed (forced)"


def test_arming_limits_are_inclusive_and_follow_the_limits():
    cmd = Commander(Limits(arm_max_tilt=20 * DEG, ahrs_timeout=0.3))
    cmd.update(inputs(ahrs_age=0.29, roll=19.9 * DEG, uplink_age=0.5))   # uplink_age == FS_UPLINK_TO: still fresh
    assert cmd.arm() == (True, "armed")
    assert cmd.arm() == (True, "already armed")
    assert cmd.disarm() == (True, "disarmed") and cmd.mode == Mode.DISARMED
    assert cmd.disarm() == (True, "already disarmed")


# ============================================================================ uplink loss, resume, landing
def test_uplink_loss_enters_failsafe_after_the_timeout():
    cmd = armed(Limits(uplink_timeout=0.5, descent_rate=0.7))
    # the last setpoint came at t = 0; the age grows with time
    trace = []
    for k in range(1, 300):
        t = k * DT
        trace.append((t, cmd.update(inputs(now=t, uplink_age=t, climb=-0.7))))
    t_fs = first(trace, Mode.FAILSAFE)
    assert 0.5 < t_fs <= 0.5 + DT + 1e-9
    assert all(m == Mode.ARMED for t, m in trace if t < t_fs)
    assert cmd.failsafe_started == pytest.approx(t_fs)
    assert cmd.take_events() == [f"uplink lost for {t_fs:.2f} s: levelling and descending at 0.7 m/s"]


def test_failsafe_resumes_when_the_link_returns_if_allowed():
    cmd = armed(Limits(resume=True))
    run(cmd, 0.0, 0.2, uplink_age=0.8, climb=-0.5)
    assert cmd.mode == Mode.FAILSAFE
    cmd.take_events()
    assert cmd.update(inputs(now=0.2, uplink_age=0.005, climb=-0.5)) == Mode.ARMED
    assert cmd.take_events() == ["uplink back: resuming the ground's setpoints"]


def test_failsafe_keeps_descending_when_resume_is_off():
    cmd = armed(Limits(resume=False))
    run(cmd, 0.0, 0.2, uplink_age=0.8, climb=-0.5)
    trace = run(cmd, 0.2, 1.2, uplink_age=0.005, climb=-0.5)
    assert {m for _, m in trace} == {Mode.FAILSAFE}


def test_landed_detection_disarms_after_the_descent():
    lim = Limits()          # stopped: |climb| < 0.15 m/s for 1 s, not within the first 1 s of the failsafe
    cmd = armed(lim)
    descent = run(cmd, 0.0, 3.0, uplink_age=1.0, climb=-0.5)
    assert {m for _, m in descent} == {Mode.FAILSAFE}
    t_fs = cmd.failsafe_started
    cmd.take_events()
    ground = run(cmd, 3.0, 5.0, uplink_age=4.0, climb=0.02)          # touched down at t = 3 s
    t_off = first(ground, Mode.DISARMED)
    assert 3.0 + lim.landed_time - 1e-9 <= t_off <= 3.0 + lim.landed_time + DT + 1e-9
    assert cmd.take_events() == ["failsafe descent on the ground: disarmed"]
    assert t_fs == 0.0


def test_a_slow_start_or_a_bounce_is_not_a_landing():
    lim = Limits()
    cmd = armed(lim)
    # the failsafe starts with the vehicle hovering (climb 0): the first second does not count
    trace = run(cmd, 0.0, 2.5, uplink_age=1.0, climb=0.0)
    assert 2.0 - 1e-9 <= first(trace, Mode.DISARMED) <= 2.0 + DT + 1e-9      # 1 s settling + 1 s stopped
    cmd = armed(lim)
    run(cmd, 0.0, 1.2, uplink_age=1.0, climb=-0.5)
    run(cmd, 1.2, 1.9, uplink_age=1.0, climb=0.0)                 # 0.7 s stopped ...
    run(cmd, 1.9, 2.0, uplink_age=1.0, climb=0.4)                 # ... a bounce ...
    trace = run(cmd, 2.0, 3.5, uplink_age=1.0, climb=0.0)         # ... then stopped again
    assert first(trace, Mode.DISARMED) >= 3.0 - 1e-9              # the timer restarted at t = 2 s


def test_without_a_vertical_speed_the_failsafe_never_disarms_by_itself():
    cmd = armed()
    trace = run(cmd, 0.0, 4.0, uplink_age=1.0, climb=None)
    assert {m for _, m in trace} == {Mode.FAILSAFE}


# ============================================================================ termination
@pytest.mark.parametrize("start", ["armed", "failsafe"])
def test_attitude_beyond_the_limit_terminates(start):
    lim = Limits(attitude_max=75 * DEG)
    cmd = armed(lim)
    if start == "failsafe":
        run(cmd, 0.0, 0.1, uplink_age=1.0, climb=-0.5)
        assert cmd.mode == Mode.FAILSAFE
    cmd.take_events()
    uplink = 1.0 if start == "failsafe" else 0.01
    assert cmd.update(inputs(now=0.2, roll=74.9 * DEG, uplink_age=uplink, climb=-0.5)) != Mode.TERMINATED
    assert cmd.update(inputs(now=0.21, pitch=-75.1 * DEG, uplink_age=uplink, climb=-0.5)) == Mode.TERMINATED
    assert cmd.take_events() == ["KILL: attitude beyond 75 deg (roll 0, pitch -75): motors off"]


def test_attitude_limit_does_not_apply_disarmed():
    cmd = Commander(Limits())
    assert cmd.update(inputs(roll=170 * DEG)) == Mode.DISARMED


def test_runaway_error_terminates_after_fs_err_time_net_of_the_time_back_within():
    lim = Limits(error_max=30 * DEG, error_time=0.5)
    cmd = armed(lim)
    trace = run(cmd, 0.0, 0.4, error_inf=35 * DEG)        # 0.4 s of a large error ...
    trace += run(cmd, 0.4, 0.45, error_inf=10 * DEG)       # ... 0.05 s back within: 0.35 s counted
    assert {m for _, m in trace} == {Mode.ARMED}
    trace = run(cmd, 0.45, 1.5, error_inf=31 * DEG)
    t_kill = first(trace, Mode.TERMINATED)
    assert 0.60 - 1e-9 <= t_kill <= 0.60 + DT + 1e-9
    assert cmd.take_events() == ["KILL: runaway attitude error 31 deg for 0.5 s: motors off"]


def test_an_error_back_within_for_fs_err_time_is_forgotten():
    lim = Limits(error_max=30 * DEG, error_time=0.5)
    cmd = armed(lim)
    trace = run(cmd, 0.0, 0.45, error_inf=35 * DEG)
    trace += run(cmd, 0.45, 0.90, error_inf=5 * DEG)       # as long within as it was beyond
    trace += run(cmd, 0.90, 1.35, error_inf=35 * DEG)      # 0.45 s again: not a kill
    assert {m for _, m in trace} == {Mode.ARMED}
    assert first(run(cmd, 1.35, 1.5, error_inf=35 * DEG), Mode.TERMINATED) <= 1.40 + DT


def test_a_yaw_spin_is_terminated_though_its_error_passes_through_zero_every_turn():
    """A vehicle spinning at 640 deg/s (seen in real-time SITL on a starved machine): its yaw error is
    within FS_ERR_MAX for 60 of every 360 deg.  A timer reset whenever the error came back within
    never reached FS_ERR_TIME, and the vehicle climbed to 13 m, spinning, for 3 s."""
    lim = Limits(error_max=30 * DEG, error_time=0.5)
    cmd = armed(lim)
    rate = 640 * DEG
    trace = []
    for k in range(round(3.0 / DT)):
        t = k * DT
        error = abs(math.remainder(rate * t, 2 * math.pi))
        trace.append((t, cmd.update(inputs(now=t, error_inf=error))))
        if trace[-1][1] == Mode.TERMINATED:
            break
    t_kill = first(trace, Mode.TERMINATED)
    assert t_kill <= 0.5 / (1 - 2 * 60 / 360) + 2 * 60 / 640 + DT    # the net rate 2/3, plus one pass within
    assert cmd.take_events()[-1].startswith("KILL: runaway attitude error")


@pytest.mark.parametrize("start", ["disarmed", "armed", "failsafe"])
def test_kill_wins_and_only_disarm_clears_it(start):
    cmd = Commander(Limits(resume=True))
    cmd.update(inputs())
    if start != "disarmed":
        cmd.arm()
    if start == "failsafe":
        run(cmd, 0.0, 0.1, uplink_age=1.0, climb=-0.5)
        assert cmd.mode == Mode.FAILSAFE
    cmd.take_events()
    cmd.terminate()
    assert cmd.mode == Mode.TERMINATED
    assert cmd.take_events() == ["KILL: flight termination commanded: motors off"]
    cmd.terminate("again")                                      # latched: no second event
    assert cmd.take_events() == []
    # nothing the vehicle sees leaves TERMINATED: link back (resume on), landed, healthy inputs
    trace = run(cmd, 0.1, 3.0, uplink_age=0.01, climb=0.0)
    assert {m for _, m in trace} == {Mode.TERMINATED}
    ok, text = cmd.arm(force=True)
    assert not ok and "disarm first" in text and cmd.mode == Mode.TERMINATED
    assert cmd.disarm() == (True, "disarmed") and cmd.mode == Mode.DISARMED
    cmd.update(inputs(now=3.0))
    assert cmd.arm() == (True, "armed")                         # the latch is cleared


# ============================================================================ the AHRS lost in flight
@pytest.mark.parametrize("uplink_age", [0.01, 0.7])          # armed, and in the uplink-loss failsafe
def test_an_ahrs_silent_in_flight_cuts_the_motors_and_they_stay_off_when_it_returns(uplink_age):
    """Found by the fault matrix (ahrs-dropout@6,for=0.5): with no attitude the loop idled the motors after
    ARM_AHRS_TO, silently, the mode still ARMED -- and when the stream came back the motors restarted on
    the wreck lying on the ground, and it took off again.  Now a gap beyond ahrs_lost is TERMINATED, said."""
    cmd = armed(Limits(ahrs_timeout=0.1, ahrs_lost=0.5))
    if uplink_age > 0.5:
        assert cmd.update(inputs(now=0.1, uplink_age=uplink_age)) == Mode.FAILSAFE
        cmd.take_events()
    trace = [(k * DT, cmd.update(inputs(now=0.2 + k * DT, ahrs_age=k * DT, uplink_age=uplink_age)))
             for k in range(1, 200)]
    t_kill = first(trace, Mode.TERMINATED)
    assert 0.5 < t_kill <= 0.5 + DT + 1e-9
    assert all(m != Mode.TERMINATED for t, m in trace if t < t_kill)
    assert cmd.take_events() == [f"KILL: AHRS silent for {t_kill:.2f} s: motors off"]
    for k in range(30):                                         # the stream is back, healthy
        assert cmd.update(inputs(now=1.0 + k * DT, uplink_age=0.01)) == Mode.TERMINATED


def test_a_shorter_ahrs_gap_is_ridden_through():
    """A stalled SITL world or a UART glitch: a gap up to ahrs_lost is no failure of the vehicle (the loop
    idles the motors while the sample is older than ARM_AHRS_TO, and flies again after)."""
    cmd = armed(Limits(ahrs_timeout=0.1, ahrs_lost=0.5))
    for k in range(1, 150):
        assert cmd.update(inputs(now=k * DT, ahrs_age=k * DT)) == Mode.ARMED    # up to 0.497 s
    assert cmd.update(inputs(now=0.5, ahrs_age=0.5)) == Mode.ARMED              # at the limit: still
    assert cmd.update(inputs(now=0.51, ahrs_age=0.003)) == Mode.ARMED
