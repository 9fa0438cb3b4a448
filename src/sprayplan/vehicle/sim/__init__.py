"""The built-in simulated autopilot that tests and dry runs fly against."""

from sprayplan.vehicle.sim.autopilot import SimAutopilot
from sprayplan.vehicle.sim.config import Faults, SimConfig
from sprayplan.vehicle.sim.link import free_udp_port, udp_link
from sprayplan.vehicle.sim.raw_link import RawLink
from sprayplan.vehicle.sim.runner import running

__all__ = [
    "Faults",
    "RawLink",
    "SimAutopilot",
    "SimConfig",
    "free_udp_port",
    "running",
    "udp_link",
]
