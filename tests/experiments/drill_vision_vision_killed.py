"""drill-vision's first flight with the ground vision process killed in the approach (`make experiments`):
the world SIGKILLs it (``--fault vision-kill@spindle+0.25``, params/faults.py) KILL_AFTER s after it sees
the drill's spindle start -- the mission turns it on where the approach starts (ground/work/mission.py) --
so the kill follows the approach wherever the flight's timing puts it (re-aims, a slower align), before
the touch: the tip needs over a second of pulses to reach the board.  The guide's target then goes stale
(0.5 s) and the approach retreats 0.3 s later: the tool never touches the board, the vehicle returns and
lands, and the summary says why -- the hole's ``stopped`` and the fault's judgement
(ground/fault_criteria.py: no touch after T, a report naming vision within 1.5 s, landed at the end, no
unplanned contact, no other program crashed).

The test checks that the kill was in the approach: KILL_AFTER after the logged APPROACH event (plus the
command's way to the actuator board: the radio, the firmware's 300 Hz loop, the servo controller's serial
line, < 0.1 s), and "vision lost before the touch" is the approach's own retreat (an align without a
target returns with "no vision target")."""
from __future__ import annotations

import json

import pytest
from pyulog import ULog

from ground.launcher import launch
from ground.work.scenarios import WORK_ALLOWANCE, _flight_time

pytestmark = pytest.mark.timeout(900)
KILL_AFTER = 0.25       # s after the spindle starts (the approach's start as the world sees it)
COMMAND_PATH_S = 0.1    # s: the approach's spindle command from the ground to the actuator board, at most


def test_the_vision_process_killed_in_the_approach_leaves_the_board_untouched(tmp_path):
    s = launch("drill-vision", seed=1, duration=_flight_time(WORK_ALLOWANCE["drill"]), out=tmp_path, quiet=True,
               faults=[f"vision-kill@spindle+{KILL_AFTER:g}"])
    [hole] = s["holes"]
    [verdict] = s["faults"]
    sitl = json.loads((tmp_path / "sitl.json").read_text())["faults"]
    approach = [m.timestamp * 1e-6 for m in ULog(str(tmp_path / "log.ulg")).logged_messages
                if "mark_1 APPROACH" in m.message]
    print(json.dumps({"hole": hole, "fault": verdict, "events": sitl["events"], "approach_s": approach}, indent=1))
    messages = verdict["measured"]["messages"]
    assert approach, "the flight never approached"
    spindle, [kill] = sitl["events"]["spindle"], [e["t"] for e in sitl["injected"] if e["did"] != "ended"]
    assert approach[0] <= spindle <= approach[0] + COMMAND_PATH_S, (approach, spindle)
    assert kill == pytest.approx(spindle + KILL_AFTER, abs=0.01), (spindle, kill)
    assert verdict["pass"], verdict                                   # no touch after T, reported, landed
    assert s["failure"] is None, s["failure"]
    assert not hole["through"] and hole["depth_mm"] == 0.0, hole
    assert hole["stopped"] == "vision lost before the touch", hole  # the summary says why
    assert s["contacts"] == 0 and s["operations_touched"] == 0, s
    assert not any("WORK (touch)" in text for _, text in messages), messages
