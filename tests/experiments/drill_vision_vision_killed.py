"""drill-vision's first flight with the ground vision process killed in the approach (`make experiments`):
the world SIGKILLs it (``--fault vision-kill@T``, params/faults.py) after the mission has taken the
vision target and started towards the board, before the touch.  The guide's target then goes stale
(0.5 s) and the approach retreats 0.3 s later (ground/work/mission.py): the tool never touches the
board, the vehicle returns and lands, and the summary says why -- the hole's ``stopped`` and the
fault's judgement (ground/fault_criteria.py: no touch after T, a report naming vision within 1.5 s,
landed at the end, no unplanned contact, no other program crashed).

T is sim time: seed 1's first approach starts at APPROACH_AT s (its event in a full run) and the tip
needs over a second of pulses to reach the board, so KILL_AT is in the approach; the test checks that
it was: "vision lost before the touch" is the approach's own retreat (an align without a target
returns with "no vision target")."""
from __future__ import annotations

import json

import pytest

from ground.launcher import launch
from ground.work.scenarios import WORK_ALLOWANCE, _flight_time

pytestmark = pytest.mark.timeout(900)
APPROACH_AT = 11.81     # s, seed 1's mark_1 APPROACH event (after its re-aim on the prior, runs of this session)
KILL_AT = APPROACH_AT + 0.25


def test_the_vision_process_killed_in_the_approach_leaves_the_board_untouched(tmp_path):
    s = launch("drill-vision", seed=1, duration=_flight_time(WORK_ALLOWANCE["drill"]), out=tmp_path, quiet=True,
               faults=[f"vision-kill@{KILL_AT:g}"])
    [hole] = s["holes"]
    [verdict] = s["faults"]
    print(json.dumps({"hole": hole, "fault": verdict}, indent=1))
    messages = verdict["measured"]["messages"]
    assert verdict["pass"], verdict                                   # no touch after T, reported, landed
    assert s["failure"] is None, s["failure"]
    assert not hole["through"] and hole["depth_mm"] == 0.0, hole
    assert hole["stopped"] == "vision lost before the touch", hole  # the summary says why
    assert s["contacts"] == 0 and s["operations_touched"] == 0, s
    assert not any("WORK (touch)" in text for _, text in messages), messages
