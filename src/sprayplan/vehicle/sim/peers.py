"""Who may talk to the simulated vehicle: its ground station, and no one else.

A UDP endpoint hears anyone who can reach it, and MAVLink has no authentication: a third
program on the network (or a second ground station) could arm, disarm or steer the
simulator mid-flight. The simulator therefore takes messages only from the systems in
``SimConfig.allowed_sysids`` or, when that is empty, from the first system it hears (the
ground station that connected: MAVSDK's 245, QGroundControl's 255); everything from any
other system is dropped, and named once in a STATUSTEXT so the operator sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(slots=True)
class PeerGate:
    """The systems whose messages the simulator acts on."""

    allowed: frozenset[int] = frozenset()  # configured; empty: the first one heard
    peer: int | None = None
    refused: set[int] = field(default_factory=set)

    def admits(self, sysid: int) -> tuple[bool, str | None]:
        """(act on it, a text to say once): whether a message from ``sysid`` is taken."""
        if self.allowed:
            ok = sysid in self.allowed
        else:
            if self.peer is None:
                self.peer = sysid
            ok = sysid == self.peer
        if ok or sysid in self.refused:
            return ok, None
        self.refused.add(sysid)
        return False, f"Ignoring system {sysid}: not this vehicle's ground station"
