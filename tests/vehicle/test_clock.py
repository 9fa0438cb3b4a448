"""The vehicle's clock for a sped-up SITL: its stamps, run on between them, never back."""

import pytest

from sprayplan.vehicle.clock import VehicleClock


def test_the_clock_runs_on_at_the_speedup_between_stamps_and_never_goes_back() -> None:
    wall = [100.0]
    clock = VehicleClock(10.0, wall=lambda: wall[0])
    with pytest.raises(RuntimeError):
        clock()
    clock.stamp(50.0)
    assert clock.stamped.is_set()
    wall[0] += 0.1
    assert clock() == pytest.approx(51.0)  # run on at 10x
    clock.stamp(50.5)  # the vehicle is slower than nominal (a busy machine)...
    assert clock() == pytest.approx(51.0)  # ...so the clock stands still, not back
    wall[0] += 0.1
    assert clock() == pytest.approx(51.5)  # and goes on from the vehicle's own time
    wall[0] += 2.0  # no stamps (a lost link): it keeps running, so the loss is seen
    assert clock() == pytest.approx(71.5)
