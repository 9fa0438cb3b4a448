"""The simulator's geofence: the stored fence enforced as the autopilots enforce theirs.

Stored through the mission protocol with the fence type (:mod:`.missions`); polygons of
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION / _EXCLUSION items, parameter 1 the vertex
count. Armed and in the air, the vehicle's true position is checked every
:data:`CHECK_PERIOD_S`; a new breach (outside an inclusion zone, or inside an exclusion
zone) says "Fence Breached" and takes the action:

- ArduPilot: only with ``FENCE_ENABLE`` 1 and the polygon bit of ``FENCE_TYPE``;
  ``FENCE_ACTION`` 0 report, 1 and 3 RTL, 2 and 5 land, 4 brake (BRAKE, here the hold).
  ArduPilot requires the vehicle inside every inclusion zone.
- PX4: with a fence stored and ``GF_ACTION`` not 0: 1 warning, 2 Hold, 3 Return, 4
  terminate (here a land: the simulator has no falling airframe), 5 Land. PX4 requires
  the vehicle inside any inclusion zone.

A breach that persists is not acted on again (both autopilots act on the new breach);
leaving the fence clears it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import shapely
from shapely.geometry import Polygon

from sprayplan.geometry.frame import LocalFrame
from sprayplan.vehicle.sim.dynamics import PointMass
from sprayplan.vehicle.sim.missions import MissionStore
from sprayplan.vehicle.sim.modes import PX4_HOLD, PX4_LAND, PX4_RTL, Mode

FENCE_INCLUSION, FENCE_EXCLUSION = 5001, 5002
CHECK_PERIOD_S = 0.1
#: The action parameter's value -> the mode it switches to (None: report only).
ARDUPILOT_ACTIONS: dict[int, Mode | None] = {
    0: None,
    1: PX4_RTL,
    2: PX4_LAND,
    3: PX4_RTL,
    4: PX4_HOLD,
    5: PX4_LAND,
}
PX4_ACTIONS: dict[int, Mode | None] = {1: None, 2: PX4_HOLD, 3: PX4_RTL, 4: PX4_LAND, 5: PX4_LAND}


class FenceHost(Protocol):
    """What the fence needs of the vehicle it runs on."""

    t_s: float
    params: dict[str, float]
    armed: bool
    landed: bool
    mode: Mode
    frame: LocalFrame
    body: PointMass
    fence_store: MissionStore

    @property
    def ardupilot(self) -> bool: ...
    def say(self, text: str, severity: int = ...) -> None: ...
    def set_mode(self, mode: Mode) -> None: ...


@dataclass
class FenceWatch:
    """The parsed fence (rebuilt when the stored items change) and the breach state."""

    breached: bool = False
    breaches: list[float] = field(default_factory=list)  # sim times of new breaches
    _items: list[Any] | None = None
    _zones: list[tuple[bool, Polygon]] = field(default_factory=list)
    _next_s: float = 0.0

    def zones(self, sim: FenceHost) -> list[tuple[bool, Polygon]]:
        """(inclusion, polygon in local east, north) per zone of the stored fence."""
        items = sim.fence_store.items
        if items is not self._items:
            self._items, self._zones = items, []
            k = 0
            while k < len(items):
                count = max(1, int(items[k].param1))
                ring = items[k : k + count]
                lonlat = [[it.y / 1e7, it.x / 1e7] for it in ring]
                local = sim.frame.to_local(lonlat)
                if len(local) >= 3:
                    polygon = Polygon(local)
                    shapely.prepare(polygon)
                    self._zones.append((ring[0].command == FENCE_INCLUSION, polygon))
                k += count
        return self._zones

    def action(self, sim: FenceHost) -> tuple[bool, Mode | None]:
        """Whether the fence is enforced, and the mode a breach switches to."""
        p = sim.params
        if sim.ardupilot:
            on = p.get("FENCE_ENABLE", 0.0) >= 1.0 and int(p.get("FENCE_TYPE", 0.0)) & 4
            return bool(on), ARDUPILOT_ACTIONS.get(int(p.get("FENCE_ACTION", 0.0)))
        code = int(p.get("GF_ACTION", 0.0))
        return code != 0, PX4_ACTIONS.get(code)

    def outside(self, sim: FenceHost, east_m: float, north_m: float) -> bool:
        """Whether a point breaches the stored fence."""
        zones = self.zones(sim)
        point = shapely.Point(east_m, north_m)
        inclusions = [poly.contains(point) for inc, poly in zones if inc]
        if inclusions:
            inside = all(inclusions) if sim.ardupilot else any(inclusions)
            if not inside:
                return True
        return any(poly.contains(point) for inc, poly in zones if not inc)

    def check(self, sim: FenceHost) -> None:
        """Per physics step: a new breach takes the fence action."""
        if sim.t_s < self._next_s:
            return
        self._next_s = sim.t_s + CHECK_PERIOD_S
        enforced, mode = self.action(sim)
        if not (enforced and sim.armed and not sim.landed and self.zones(sim)):
            self.breached = False
            return
        north, east = (float(v) for v in np.asarray(sim.body.position_m)[:2])
        now = self.outside(sim, east, north)
        if now and not self.breached:
            self.breaches.append(sim.t_s)
            sim.say("Fence Breached")
            if mode is not None and sim.mode != mode:
                sim.set_mode(mode)
        self.breached = now
