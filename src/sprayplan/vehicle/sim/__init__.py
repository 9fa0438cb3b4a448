"""The built-in simulated autopilot that tests and dry runs fly against."""

from sprayplan.vehicle.sim.autopilot import (
    Faults,
    SimAutopilot,
    SimConfig,
    free_udp_port,
    running,
    udp_link,
)
from sprayplan.vehicle.sim.raw_link import RawLink

__all__ = [
    "Faults",
    "RawLink",
    "SimAutopilot",
    "SimConfig",
    "free_udp_port",
    "running",
    "udp_link",
]
