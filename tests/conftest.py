"""Shared test fixtures."""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

import params

# No test reads or writes the user's signing key (~/.config/arcflight): the session has its own
# config folder, which the programs the tests start inherit; a key the user exported is not used.
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="arcflight-test-config-")
atexit.register(shutil.rmtree, os.environ["XDG_CONFIG_HOME"], True)
os.environ.pop("ARCFLIGHT_SIGNING_KEY", None)

ROOT = Path(__file__).resolve().parents[1]
VEHICLE_FILE = ROOT / "params" / "vehicles" / "hquad.yaml"
Z_GROUND = params.standing_height(params.load_vehicle(VEHICLE_FILE))
"""The H-quad's standing height (params.physics.standing_height of its vehicle file), m."""


@pytest.fixture(scope="session")
def vehicle():
    return params.load_vehicle(VEHICLE_FILE)


def file_variant(source: Path, tmp_path: Path, old: str, new: str) -> Path:
    """A copy of a parameter file in ``tmp_path`` with the first ``old`` replaced by ``new``."""
    text = source.read_text()
    assert old in text, old
    out = tmp_path / source.name
    out.write_text(text.replace(old, new, 1))
    return out


# Test files whose programs run on the wall clock (real-time stacks, the firmware on its monotonic
# clock, MAVSDK/MAVProxy flights, latency figures): `make test` runs them after the others, one at a
# time, with the cores to themselves -- starved of CPU their vehicles really do fly worse.
REALTIME_FILES = frozenset({
    "test_gcs_stack.py", "test_gcs_stack_drilling.py", "test_chapter5_gcs.py",
    "test_fc_setup.py", "test_launcher_signals.py", "test_logger_ready.py", "test_firmware_robustness.py",
    "test_firmware_program.py", "test_mocap_natnet.py", "test_radio_program.py",
    "test_sitl_process.py", "test_rig_launch_signals.py", "test_vision_launcher_signals.py",
})


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in REALTIME_FILES:
            item.add_marker(pytest.mark.realtime)
