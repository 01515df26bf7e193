"""Chapter 5's screw and Figure 5.4's contact force flown end to end in SITL, one flight each (`make
experiments`; tests/test_chapter5_stack.py flies the drill in `make test`, with the thresholds they share)."""
from __future__ import annotations

import pytest

from ground.launcher import launch
from ground.work.scenarios import _flight_time, WORK_ALLOWANCE
from tests.test_chapter5_stack import _common

pytestmark = pytest.mark.timeout(300)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return tmp_path_factory.mktemp("ch5")


def test_one_screw_seated_on_its_mark(runs):
    s = launch("screw", seed=12, duration=_flight_time(WORK_ALLOWANCE["screwdriver"]), out=runs / "screw", quiet=True)
    [screw] = s["screws"]
    assert screw["mark"] == "mark_1" and screw["seated"] and screw["depth_mm"] == pytest.approx(10.0), screw
    assert screw["position_error_mm"] <= 1.0, screw
    _common(s)


def test_contact_force_of_figure_5_4(runs):
    """The tool (spindle off) pressed on the board in steps: the sensor reads K_z (z^t - z_d^t) within 5 %,
    z^t stays put while z_d^t sinks F_d / K_z into the board, the roll holds."""
    s = launch("contact-force", seed=13, duration=30.0, out=runs / "cf", quiet=True)
    steps = s["force_steps"]
    assert [st["force_cmd_N"] for st in steps] == [3.0, 5.0]
    k_z = 10.0                                              # params/gains/hquad_drill.yaml impedance K_z
    for st in steps:
        assert st["force_law_N"] == pytest.approx(st["force_cmd_N"], rel=1e-6)       # F_d = K_z (z - z_d)
        assert abs(st["error_pct"]) <= 5.0, st
        assert st["z_t_ptp_mm"] < 2.0, st                                           # the board holds the tip
        assert st["z_d_t_mm"] == pytest.approx(-1000.0 * st["force_cmd_N"] / k_z, abs=3.0), st
    assert s["records"] == []                                # nothing cut with the spindle off
    _common(s)
    assert (runs / "cf" / "fig_5_4.png").is_file()
