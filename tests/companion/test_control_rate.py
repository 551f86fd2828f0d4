"""Lockstep needs an answer to every position report sent at the control rate: no period may be skipped."""

from __future__ import annotations

import pytest

from companion.control import Controller
from guidance import GuidanceParams
from params import ParamValues
from params.definitions import COMPANION_SPECS, GUIDANCE_SPECS

pytestmark = [pytest.mark.timeout(30)]

VALUES = ParamValues(GUIDANCE_SPECS + COMPANION_SPECS)


@pytest.mark.parametrize("rate_hz", [10.0, 8.0, 7.0, 3.0])
def test_every_report_at_the_control_rate_is_stepped_despite_ms_rounding(rate_hz):
    controller = Controller(GuidanceParams.from_values(VALUES), rate_hz)
    period_s = 1.0 / rate_hz
    # FC time in whole milliseconds, as time_boot_ms carries it, over a long mission (float drift too).
    times = [round(k * period_s * 1000.0) / 1000.0 for k in range(20_000)]
    assert all(controller.due(t) for t in times)


def test_jitter_of_a_millisecond_either_way_skips_nothing():
    controller = Controller(GuidanceParams.from_values(VALUES), 10.0)
    times = [0.1 * k + (0.001 if k % 2 else -0.001) for k in range(1, 5_000)]
    assert all(controller.due(round(t, 3)) for t in times)
