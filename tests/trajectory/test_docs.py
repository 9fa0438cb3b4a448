"""The examples in the docs run as written."""

from __future__ import annotations

import doctest
import importlib


def test_the_trajectory_example_runs() -> None:
    # the module, not the function of the same name that sprayplan.trajectory exports
    module = importlib.import_module("sprayplan.trajectory.min_snap")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 6 and result.failed == 0
