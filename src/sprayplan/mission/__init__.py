"""Mission files: schema, loading, validation, and the validated :class:`MissionSpec`."""

from sprayplan.mission.load import check_mission, load_mission
from sprayplan.mission.model import Area, MissionSpec
from sprayplan.mission.schema import (
    FlightConfig,
    MissionDocument,
    PlanningConfig,
    SprayConfig,
    VehicleSpec,
)

__all__ = [
    "Area",
    "FlightConfig",
    "MissionDocument",
    "MissionSpec",
    "PlanningConfig",
    "SprayConfig",
    "VehicleSpec",
    "check_mission",
    "load_mission",
]
