"""The built-in simulated autopilot that tests and dry runs fly against."""

from sprayplan.vehicle.sim.autopilot import Faults, SimAutopilot, SimConfig, udp_link

__all__ = ["Faults", "SimAutopilot", "SimConfig", "udp_link"]
