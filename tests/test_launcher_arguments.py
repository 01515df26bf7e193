"""ground/launcher.launch refuses what it cannot honour before anything starts (no run folder made)."""
from __future__ import annotations

import pytest

from ground.launcher import launch


def test_the_deployed_firmware_scheduling_is_refused_in_lockstep(tmp_path):
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="real-time runs"):
        launch("circle", duration=1.0, out=out, firmware_rt=(80, 1))      # lockstep: realtime 0
    assert not out.exists()
