"""drill-vision flown end to end in SITL, one flight with its figures checked (`make experiments`, beside
the three flights of `make sitl SCENARIO=drill-vision`; 71 s on a quiet machine, out of `make test`,
whose drill-vision run is tests/test_vision_launcher_signals.py's): world with its camera, firmware,
ground, logger and the ground vision process as processes, lockstep.

The mark is where the world drew it (seed 1: mark_1 4.1 mm from the scene file's place, all the
ground knows), and the hole must land on the true mark: the vision estimate at the touch within
1 mm of it (issue 12: the target centre to 1 mm at 0.3 m), the hole within 1.5 mm (issue 12's aim;
the seed reports +-2.5 mm with vision), through, the push within 5 % of F_d, no unplanned
contact, and every frame answered by the vision process, whose record it wrote on the launcher's
SIGTERM."""
from __future__ import annotations

import json

import pytest

from ground.launcher import launch
from ground.work.scenarios import WORK_ALLOWANCE, _flight_time

pytestmark = pytest.mark.timeout(900)


def test_one_hole_aimed_by_the_camera_on_the_true_mark(tmp_path):
    s = launch("drill-vision", seed=1, duration=_flight_time(WORK_ALLOWANCE["drill"]), out=tmp_path, quiet=True)
    [hole] = s["holes"]
    v = s["vision"]
    [mark] = v["per_mark"]
    print(json.dumps({"hole": hole, "vision": {k: x for k, x in v.items()}}, indent=1))
    assert mark["prior_error_mm"] > 3.0, mark                 # the registered place alone would miss
    assert hole["mark"] == "mark_1" and hole["through"], hole
    assert hole["position_error_mm"] <= 1.5, hole
    assert mark["vision_error_mm"] is not None and mark["vision_error_mm"] <= 1.0, mark
    assert s["force_error_rms_pct"] is not None and s["force_error_rms_pct"] <= 5.0, s
    assert s["contacts"] == 0
    assert v["detections"] >= 1 and v["ok_frames"] >= 10 and v["answer_timeouts"] == 0, v   # up before the world
    assert v["frames"] == v["frames_rendered"], v               # every rendered frame reached the process
    assert (tmp_path / "vision.json").is_file()
