"""The re-fly time warp: smooth, bounded, and ending back on the plan at full speed."""

from __future__ import annotations

import numpy as np
import pytest

from sprayplan.vehicle.refly import RETRACE_RATE, Ramps, Warp, _phases, ramp_s


@pytest.mark.parametrize(
    ("s_lost", "s_back", "ramps"),
    [
        (48.1, 42.3, Ramps(3.6, 1.8, 3.6)),
        (10.0, 4.0, Ramps(3.6, 4.8, 9.6)),
        (10.0, 9.0, Ramps(1.0, 1.0, 1.0)),
    ],
)
def test_the_warp_is_smooth_bounded_and_ends_at_full_speed(
    s_lost: float, s_back: float, ramps: Ramps
) -> None:
    warp = Warp(_phases(s_lost, s_back, ramps))
    tau = np.linspace(0.0, warp.duration_s, 40001)
    s, rate, rate_dot, _ = map(np.array, zip(*(warp.at(t) for t in tau), strict=True))
    dt = tau[1] - tau[0]
    # each ramp changes the rate by at most 1.5 x its change / its duration per second
    steepest = max(1.5 / ramps.brake_s, 1.5 * RETRACE_RATE / ramps.retrace_s, 1.5 / ramps.reenter_s)
    assert np.max(np.abs(rate_dot)) <= steepest * 1.0001
    # continuous plan time and speed (no jumps at the phase boundaries)
    assert np.max(np.abs(np.diff(s))) <= dt * 1.0 + 1e-12
    assert np.max(np.abs(np.diff(rate))) <= dt * steepest * 1.0001 + 1e-12
    # the plan time is the integral of the rate, and the rate's derivative is rate_dot
    assert np.allclose(np.diff(s) / dt, 0.5 * (rate[1:] + rate[:-1]), atol=1e-6)
    assert np.allclose(np.gradient(rate, dt)[1:-1], rate_dot[1:-1], atol=1e-3)
    # forward no faster than planned, backwards at most the retrace rate
    assert rate.max() <= 1.0 + 1e-12 and rate.min() >= -RETRACE_RATE - 1e-12
    # brakes past the loss, backs up to s_back, ends at full speed half a ramp later
    assert rate[0] == 1.0 and rate[-1] == pytest.approx(1.0)
    assert s.min() == pytest.approx(s_back, abs=1e-9)
    assert s.max() == pytest.approx(s_lost + 0.5 * ramps.brake_s, abs=1e-9)
    assert warp.end_s == pytest.approx(s_back + 0.5 * ramps.reenter_s, abs=1e-9)


def test_ramps_keep_the_added_acceleration_within_half_the_limit() -> None:
    for speed, accel, change in [(3.0, 2.5, 1.0), (8.0, 2.5, 1.0), (8.0, 2.5, 0.5), (0.5, 5, 1)]:
        ramp = ramp_s(speed, accel, change)
        assert 1.5 * change * speed / ramp <= 0.5 * accel + 1e-12 and ramp >= 1.0
