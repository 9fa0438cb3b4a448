"""A field larger than one tank or one battery, flown as sorties from home and back.

When the single flight would spray more than ``vehicle.tank_l`` or take more than the
battery gives above ``vehicle.reserve_percent`` (:mod:`sprayplan.flight.energy`), the
route is split at strip ends into sorties, in flying order: each leaves home by the join
legs, takes the obstacle-free transit (the plan's own visibility graph of the transit
space) to its first strip, flies the plan's legs from there to the end of its last strip,
and returns the same way home. Each is its own trajectory, planned and checked like any
flight (corridors, limits, followability), so no sortie takes a way the plan never
checked. Strips keep their numbers across sorties (spray leg k of the plan is spray leg k
of whichever sortie flies it), as a resumed flight keeps them.

The split is greedy, which is what minimises the sorties for a route in a fixed order:
each sortie takes as many strips as fit its tank, then gives back strips from its end
until its own trajectory (the way home included) fits the battery above the reserve.
Each sortie is loaded with what it sprays. A sortie ends at a strip's end: a strip is not
cut in the middle (a strip longer than a tank is refused, naming it).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np

from sprayplan.errors import PlanningError
from sprayplan.flight.energy import EnergyUse, energy_use
from sprayplan.flight.followable import followable_path
from sprayplan.flight.footprint_report import liquid_l
from sprayplan.flight.path import FlightPath, check_flight_path
from sprayplan.flight.resume import spray_strips
from sprayplan.flight.schedule import FlightSchedule
from sprayplan.geometry.corridor import corridor
from sprayplan.mission.model import MissionSpec
from sprayplan.planning.coverage import CoveragePlan
from sprayplan.planning.route import Leg, Route, join_legs
from sprayplan.planning.transit import TransitGraph


@dataclass(frozen=True, slots=True, eq=False)
class Sortie:
    """One flight from home and back: its spray legs (numbered as in the whole plan)."""

    index: int  # 1-based, in flying order
    first_leg: int
    last_leg: int
    coverage: CoveragePlan  # the plan with this sortie's route
    path: FlightPath
    schedule: FlightSchedule
    liquid_l: float | None
    energy: EnergyUse | None

    @property
    def legs(self) -> int:
        return self.last_leg - self.first_leg + 1


def needs_sorties(spec: MissionSpec, schedule: FlightSchedule) -> bool:
    """Whether the single flight needs more than one tank or one battery."""
    liquid, tank = liquid_l(spec, schedule), spec.vehicle.tank_l
    use = energy_use(spec, schedule)
    return (liquid is not None and tank is not None and liquid > tank) or (
        use is not None and not use.fits
    )


def plan_sorties(plan: CoveragePlan, schedule: FlightSchedule) -> tuple[Sortie, ...]:
    """The sorties of ``plan`` whose single flight is ``schedule`` (see the module
    docstring); a PlanningError when a single strip needs more than a tank or a battery."""
    spec = plan.spec
    firsts = spray_strips(plan.route)
    per_leg = _liquid_per_leg(spec, schedule)
    if len(firsts) != len(per_leg):
        raise PlanningError(
            f"{len(per_leg)} spray runs for {len(firsts)} strips: sorties need one run per "
            "strip; please report this mission",
            stage="sorties",
        )
    graph = TransitGraph(plan.targets.transit_space)
    tank = spec.vehicle.tank_l
    sorties: list[Sortie] = []
    k = 0  # the next spray leg to fly (0-based)
    while k < len(firsts):
        last = k
        if tank is not None:
            while last + 1 < len(firsts) and sum(per_leg[k : last + 2]) <= tank:
                last += 1
        while True:
            sortie = _sortie(plan, graph, firsts, k, last, len(sorties) + 1)
            fits_tank = tank is None or sortie.liquid_l is None or sortie.liquid_l <= tank
            fits_battery = sortie.energy is None or sortie.energy.fits
            if fits_tank and fits_battery:
                break
            if last == k:
                raise PlanningError(
                    f"spray leg {k + 1} alone needs more than a sortie can give "
                    f"({_shortfall(sortie, tank)}); use a larger tank or battery",
                    stage="sorties",
                )
            last -= 1
        sorties.append(sortie)
        k = last + 1
    return tuple(sorties)


def _shortfall(sortie: Sortie, tank: float | None) -> str:
    if tank is not None and sortie.liquid_l is not None and sortie.liquid_l > tank:
        return f"{sortie.liquid_l:.1f} L, the tank holds {tank:g} L"
    use = sortie.energy
    assert use is not None
    reserve = 100.0 * (1.0 - use.usable_wh / use.battery_wh)
    return (
        f"{use.energy_wh:.1f} Wh, the battery gives {use.usable_wh:.1f} Wh above its "
        f"{reserve:g} % reserve"
    )


def _liquid_per_leg(spec: MissionSpec, schedule: FlightSchedule) -> list[float]:
    """Litres each spray run of ``schedule`` sprays (0 where the flow is unknown)."""
    flow = spec.pump_flow_l_min or 0.0
    t, frac = schedule.t_s, schedule.spray
    lead = spec.spray.latency_s
    out = []
    for a, b in schedule.spray_intervals_s:
        inside = (t >= a - lead) & (t < b - lead)
        dt = np.diff(t, append=t[-1])
        out.append(float(np.sum(frac[inside] * dt[inside])) * flow / 60.0)
    return out


def _sortie(
    plan: CoveragePlan, graph: TransitGraph, firsts: list[int], k: int, last: int, index: int
) -> Sortie:
    """Spray legs ``k`` to ``last`` (0-based) as one flight from home and back."""
    legs = plan.route.legs
    start = firsts[k]
    if start > 0 and legs[start - 1].lead_in:  # the strip is entered along its line
        start -= 1
    end = len(legs)
    if last + 1 < len(firsts):  # after the last SPRAY leg of that strip
        end = firsts[last] + 1
        while (
            end < len(legs)
            and legs[end].kind == "SPRAY"
            and legs[end].strip == legs[firsts[last]].strip
            and legs[end].piece == legs[firsts[last]].piece
        ):
            end += 1
    c = plan.spec.vehicle.corridor_half_width_m
    join = plan.route.join_m
    body: list[Leg] = list(join_legs(join, c)) if k > 0 else []
    if k > 0:
        body += _transit(graph, join[-1], legs[start].start_m, c, k + 1)
    body += legs[start if k > 0 else 0 : end]
    if end < len(legs):
        body += _transit(graph, legs[end - 1].end_m, join[-1], c, last + 1)
        body += join_legs(join[::-1], c)
    route = Route(join[0], tuple(body), plan.route.pieces)
    flown = replace(plan, route=route)
    path, schedule, _ = followable_path(flown)
    check_flight_path(flown, path)
    if len(schedule.spray_intervals_s) != last - k + 1:
        raise PlanningError(
            f"sortie {index} has {len(schedule.spray_intervals_s)} spray legs where it should "
            f"fly {last - k + 1}; please report this mission",
            stage="sorties",
        )
    spec = plan.spec
    return Sortie(
        index, k + 1, last + 1, flown, path, schedule, liquid_l(spec, schedule),
        energy_use(spec, schedule),
    )  # fmt: skip


def _transit(graph: TransitGraph, a: np.ndarray, b: np.ndarray, c: float, leg: int) -> list[Leg]:
    via = graph.path(a, b)
    if via is None:  # the route got there, so the transit space connects them
        raise PlanningError(
            f"no obstacle-free path between home and spray leg {leg}", stage="sorties"
        )
    return [
        Leg("TRANSIT", p, q, corridor(p, q, c), -1, -1)
        for p, q in itertools.pairwise(via)
        if not np.array_equal(p, q)
    ]
