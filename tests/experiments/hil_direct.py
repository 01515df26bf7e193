"""`make hil` for a few seconds in its direct variant (the firmware on SITL's own ptys), with the checks of
tests/test_hil.py (`make experiments`; `make test` runs the bench variant, which covers the same loop
through null-modem cables)."""
from __future__ import annotations

import pytest

from tests.test_hil import _check, _hil

pytestmark = pytest.mark.timeout(180)


def test_hil_reports_the_loop_seen_on_the_servo_line(tmp_path):
    _check(_hil(tmp_path))
