"""sprayplan: plan, upload and fly pesticide-spraying missions for multicopters."""

from sprayplan.errors import MissionError, PlanningError, SprayplanError, VehicleError
from sprayplan.mission import MissionSpec, check_mission, load_mission

__version__ = "0.1.0"

__all__ = [
    "MissionError",
    "MissionSpec",
    "PlanningError",
    "SprayplanError",
    "VehicleError",
    "__version__",
    "check_mission",
    "load_mission",
]
