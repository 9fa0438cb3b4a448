"""Running the simulator beside a flight: in a background thread for the length of a block."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

from sprayplan.vehicle.sim.autopilot import SimAutopilot


@contextlib.contextmanager
def running(
    sim: SimAutopilot, speedup: float = 1.0, join_s: float = 10.0
) -> Iterator[SimAutopilot]:
    """The simulator stepping in a background thread for the block; stopped and joined
    on every exit path (dry runs, tests and benchmarks fly against it like this)."""
    stop = threading.Event()
    thread = threading.Thread(
        target=sim.run, kwargs={"speedup": speedup, "stop": stop}, daemon=True
    )
    thread.start()
    try:
        yield sim
    finally:
        stop.set()
        thread.join(join_s)
