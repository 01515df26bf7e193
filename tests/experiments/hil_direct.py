"""`make hil` for a few seconds in its direct variant (the firmware on SITL's own ptys), with the checks of
tests/experiments/hil_bench.py, whose bench variant covers the same loop through null-modem cables
(both in `make experiments`: 46 s and 22 s of wall clock, out of `make test`'s 10 minutes)."""
from __future__ import annotations

import pytest

from tests.experiments.hil_bench import _check, _hil

pytestmark = pytest.mark.timeout(180)


def test_hil_reports_the_loop_seen_on_the_servo_line(tmp_path):
    _check(_hil(tmp_path))
