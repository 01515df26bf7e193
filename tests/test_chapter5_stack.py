"""Chapter 5 flown end to end in SITL (world, firmware, ground, logger as processes, lockstep, radio on).

The short version of `make experiments`' drill (its screw and contact-force flights are
tests/experiments/chapter5_screw_and_force.py, in `make experiments`): one flight, with
sensor noise, radio latency, loss and bit errors, motor and servo lags on (params/sensors,
params/links).  Thresholds are issue 11's: every hole within 1 mm of its mark (the world's own
record of where it started), steady normal-force error <= 5 % of F_d (the board's F/T sensor
against the command), roll deviation in contact <= 0.5 deg, through in <= 15 s, no unplanned
contact; Figure 5.4's F_d = K_z (z^t - z_d^t) against the measured force; the drilling vehicle
flies the disturbance-only attitude ARC of its gains file (its inertia estimates never move).
"""
from __future__ import annotations

import pytest

from ground.launcher import launch
from ground.work.scenarios import _flight_time, WORK_ALLOWANCE

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("ch5")


def _common(s):
    assert s["contacts"] == 0, s["contacts"]
    assert s["roll_dev_contact_deg"] is not None and s["roll_dev_contact_deg"] <= 0.5, s
    assert s["force_error_rms_pct"] is not None and s["force_error_rms_pct"] <= 5.0, s
    assert s["attitude_arc_inertia_adapted"] is False          # the ARC of 5.4.1: d_tau adapted only


def test_one_hole_through_on_its_mark(runs):
    s = launch("drill", seed=11, duration=_flight_time(WORK_ALLOWANCE["drill"]), out=runs / "drill", quiet=True)
    [hole] = s["holes"]
    assert hole["mark"] == "mark_1" and hole["through"] and hole["depth_mm"] == pytest.approx(12.0), hole
    assert hole["position_error_mm"] <= 1.0, hole
    assert hole["time_s"] <= 15.0, hole
    assert s["force_cmd_N"] == pytest.approx(5.0)
    _common(s)
    assert (runs / "drill" / "fig_5_9.png").is_file()


def test_a_tool_that_cannot_reach_the_board_at_its_roll_refuses_to_start(tmp_path, capsys):
    """A drill vehicle whose arm is too short: its rotors would meet the board before the tip; the
    scenario says so and starts nothing (exit 2)."""
    from ground.launcher import main
    from tests.conftest import ROOT
    src = (ROOT / "params" / "vehicles" / "hquad_drill.yaml").read_text()
    old = 'length: {value: 0.36, unit: m'
    assert old in src
    bad = tmp_path / "hquad_drill.yaml"
    bad.write_text(src.replace(old, 'length: {value: 0.18, unit: m', 1))
    code = main(["--scenario", "drill", "--vehicle", str(bad), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert code == 2
    assert "cannot work on mark_1 at roll 20 deg" in err and "rotors" in err and "from the surface" in err
    assert not (tmp_path / "run").exists()

