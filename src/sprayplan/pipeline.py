"""The whole planning pipeline as one pure function: a validated mission in, a checked plan out.

:func:`plan_mission` reads like the paper: the geometric plan (regions, convex pieces,
strips and the route; sections II and IV), the minimum-snap trajectory inside the
corridors (section V), the timed setpoints and spray commands, the flown footprint, and
the autopilot's mission items. Every guarantee is checked on the way (coverage,
containment, limits, the footprint, no-spray intrusion); a plan that fails one raises
:class:`~sprayplan.errors.PlanningError` and is never returned, so it can never be
written or flown. No files, no console, no clocks beyond the timings it reports:
:func:`sprayplan.output.write_plan` writes the files.

Example::

    from sprayplan import load_mission, plan_mission, write_plan

    plan = plan_mission(load_mission("missions/demo.yaml"), autopilot="ardupilot")
    write_plan(plan, Path("out/demo"))      # plan.json, mission.plan, report.json, ...
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from sprayplan.errors import MissionError, PlanningError
from sprayplan.flight.followable import Prediction, followable_path
from sprayplan.flight.footprint_report import (
    FootprintFigures,
    away_from_home_s,
    check_footprint,
    footprint_figures,
)
from sprayplan.flight.geofence import Geofence, plan_fence
from sprayplan.flight.mavlink_items import MissionPlan, check_item_limit, mission_items
from sprayplan.flight.mission_check import CheckedMission, checked_mission, mission_liquid_l
from sprayplan.flight.mission_flight import MissionPrediction, prediction_of
from sprayplan.flight.path import FlightPath, check_flight_path
from sprayplan.flight.resume import (
    CarriedFrom,
    LogProgress,
    all_done,
    first_unfinished,
    resume_from,
    unfinished,
)
from sprayplan.flight.schedule import FlightSchedule, spray_intervals
from sprayplan.flight.sorties import (
    MISSION_TANK_SHARE,
    Sortie,
    SortieReason,
    carried_sorties,
    plan_sorties,
    sortie_reasons,
)
from sprayplan.mission.model import MissionSpec
from sprayplan.planning.coverage import CoveragePlan, PlanChecks, check_plan, plan_coverage

Autopilot = Literal["px4", "ardupilot"]
FlightMode = Literal["offboard", "mission"]

#: The stages :func:`plan_mission` reports to its ``progress`` callback, in order (the
#: geometric planner's four, then the trajectory and the checks).
STAGES = ("regions", "decomposition", "strips", "route", "trajectory", "checks")


@dataclass(frozen=True, slots=True, eq=False)
class Plan:
    """A planned mission whose every check passed: what the files, the report and a flight
    need.

    ``mission`` is None when the plan has no mission items (``mission_problem`` says why,
    e.g. more items than the vehicle stores); that is an error only for a mission flight.
    ``first_leg`` is 1, or the first spray leg of a resumed flight (:func:`resume_plan`).
    """

    spec: MissionSpec
    coverage: CoveragePlan
    checks: PlanChecks
    path: FlightPath
    schedule: FlightSchedule
    footprint: FootprintFigures
    mission: MissionPlan | None
    mission_problem: str | None
    prediction: Prediction | None = None  # the controller model's, offboard
    first_leg: int = 1
    #: the autopilot's own navigation through the items, for a mission flight
    mission_flight: MissionPrediction | None = None
    #: what the autopilot keeps the vehicle in (None with ``flight.fence_action: off``)
    fence: Geofence | None = None
    #: the flights from the refill point (home) and back a field larger than one tank or
    #: battery needs (:mod:`sprayplan.flight.sorties`); empty: one flight
    sorties: tuple[Sortie, ...] = ()
    #: for one sortie's flight (:func:`flights_to_fly`): its number among the plan's sorties
    sortie: int | None = None
    #: for a sortie carried on after a tank ran dry: where from (logged, for ``--resume``)
    carried: CarriedFrom | None = None
    #: why the field is flown as sorties (the tank, the battery, the mission's items)
    sortie_reasons: tuple[SortieReason, ...] = ()
    #: a mission flight's items with the autopilot's predicted path through them, held
    #: to the trajectory's promises (:mod:`sprayplan.flight.mission_check`)
    mission_check: CheckedMission | None = None

    @property
    def planned_flight_time_s(self) -> float:
        """What the flight should take: the trajectory's time, or in mission mode the
        autopilot's navigation through the items where it is modelled."""
        if self.spec.flight.mode == "mission" and self.mission_flight is not None:
            return self.mission_flight.flight_time_s
        return self.schedule.duration_s


def with_overrides(
    spec: MissionSpec, autopilot: Autopilot | None = None, mode: FlightMode | None = None
) -> MissionSpec:
    """The mission flown by another autopilot or in another mode than its file names."""
    flight = spec.flight
    if autopilot is not None and autopilot != flight.autopilot:
        flight = dataclasses.replace(flight, autopilot=autopilot)
    if mode is not None and mode != flight.mode:
        flight = dataclasses.replace(flight, mode=mode)
    return spec if flight is spec.flight else dataclasses.replace(spec, flight=flight)


def plan_mission(
    spec: MissionSpec,
    *,
    autopilot: Autopilot | None = None,
    mode: FlightMode | None = None,
    progress: Callable[[str], None] | None = None,
) -> Plan:
    """Plan a validated mission, checking every guarantee on the way.

    Parameters
    ----------
    spec
        The mission, from :func:`sprayplan.load_mission`.
    autopilot, mode
        Fly it with another autopilot (``"px4"``, ``"ardupilot"``) or in another mode
        (``"offboard"``, ``"mission"``) than the mission file names; the mission items
        and spray commands are built for that autopilot.
    progress
        Called with each stage's name (:data:`STAGES`) as it starts.

    Returns
    -------
    Plan
        The checked plan: geometry, trajectory, setpoints, spray schedule, flown
        footprint and, where they fit the vehicle, mission items.

    Raises
    ------
    PlanningError
        When the geometry leaves nothing to spray or no way there, or a check fails
        (``stage`` and ``where_m`` say which and where). A mission flight whose items do
        not fit the vehicle also raises.
    """
    say = progress or (lambda _stage: None)
    spec = with_overrides(spec, autopilot, mode)
    coverage = plan_coverage(spec, say)
    say("trajectory")
    path, schedule, prediction = followable_path(coverage)
    say("checks")
    checks = check_plan(coverage)
    if not checks.ok:
        raise PlanningError(
            f"plan failed its own checks (coverage {checks.coverage_ratio:.9f}, "
            f"{checks.corridors_outside_free_space} corridors outside free space, "
            f"{checks.spray_legs_outside_leg_space} spray legs outside the spray-leg space); "
            "nothing written: please report this mission",
            stage="checks",
        )
    check_flight_path(coverage, path)
    figures = footprint_figures(
        spec,
        coverage.sprayable,
        path.trajectory,
        spray_intervals(path),
        away_from_home_s(path.trajectory, coverage.route),
    )
    check_footprint(figures)
    reasons = sortie_reasons(coverage, schedule)
    whole = None
    if not reasons and spec.flight.mode == "mission":
        # what flies is the mission: its own path may spray more than the trajectory
        whole = _mission_of(coverage)
        if not _fits_tank(spec, whole.checked):
            reasons, whole = ("tank",), None
    sorties = plan_sorties(coverage, path, schedule) if reasons else ()
    # a field of sorties flies their missions, never its whole one
    whole = whole or _mission_of(coverage, flown=not sorties)
    flown = [(s.coverage, s.mission) for s in sorties] or [(coverage, whole.checked)]
    return Plan(
        spec,
        coverage,
        checks,
        path,
        schedule,
        figures,
        whole.mission,
        whole.problem,
        prediction,
        mission_flight=whole.prediction,
        fence=_fence_over(spec, *flown),
        sorties=sorties,
        sortie_reasons=reasons,
        mission_check=whole.checked,
    )


def sortie_plan(
    plan: Plan,
    sortie: Sortie,
    carried: CarriedFrom | None = None,
    fence: Geofence | None = None,
) -> Plan:
    """One sortie of ``plan`` as a plan to fly (its own route, trajectory, schedule and
    mission items), in ``fence`` (None: the plan's, which covers every planned sortie);
    ``carried``: where the sorties it is one of were carried on from."""
    flown = _mission_of(sortie.coverage, f"sortie {sortie.index}'s mission", sortie.mission)
    return _flown_as(
        plan,
        sortie.coverage,
        sortie.path,
        sortie.schedule,
        sortie.first_leg,
        flown,
        sorties=(),
        sortie=sortie.index,
        carried=carried,
        fence=plan.fence if fence is None else fence,
    )


def _flown_as(
    plan: Plan,
    coverage: CoveragePlan,
    path: FlightPath,
    schedule: FlightSchedule,
    first_leg: int,
    mission: _Mission,
    **more: Any,
) -> Plan:
    """``plan`` flying another route of its own (a sortie, a resumed flight): that route's
    trajectory, schedule and mission items."""
    return dataclasses.replace(
        plan,
        spec=coverage.spec,  # a sortie's: taking off at the refill point
        coverage=coverage,
        path=path,
        schedule=schedule,
        mission=mission.mission,
        mission_problem=mission.problem,
        first_leg=first_leg,
        mission_flight=mission.prediction,
        mission_check=mission.checked,
        **more,
    )


def sortie_missions(plan: Plan) -> list[MissionPlan | None]:
    """Each sortie's own mission items (None where they cannot be built, as for the plan)."""
    return [
        _mission_of(s.coverage, f"sortie {s.index}'s mission", s.mission).mission
        for s in plan.sorties
    ]


def _fits_tank(spec: MissionSpec, checked: CheckedMission | None) -> bool:
    """Whether a mission flight's own path sprays within the tank (with the share a
    mission's predicted liquid may take: :data:`MISSION_TANK_SHARE`)."""
    tank = spec.vehicle.tank_l
    if checked is None or tank is None:
        return True
    liquid = mission_liquid_l(spec, checked.path)
    return liquid is None or liquid <= MISSION_TANK_SHARE * tank


@dataclass(frozen=True, slots=True, eq=False)
class _Mission:
    """A flight's mission items (None: ``problem`` says why there are none) and, for a
    mission flight, their predicted path, checked."""

    mission: MissionPlan | None
    problem: str | None
    checked: CheckedMission | None

    @property
    def prediction(self) -> MissionPrediction | None:
        return None if self.checked is None else prediction_of(self.checked)


def _mission_of(
    coverage: CoveragePlan,
    what: str | None = None,
    checked: CheckedMission | None = None,
    *,
    flown: bool = True,
) -> _Mission:
    """The mission items that fit one upload, or why there are none; fatal only when the
    mission is what flies (mission mode, and ``flown``: not the whole of a field of
    sorties), and then checked on the autopilot's own path (``checked``: already so).
    ``what`` names the mission in the item limit's message."""
    mission_mode = coverage.spec.flight.mode == "mission"
    try:
        if checked is None and mission_mode and flown:
            checked = checked_mission(coverage)
        mission = checked.mission if checked is not None else mission_items(coverage)
        limit = coverage.spec.flight.mission_item_limit
        check_item_limit(mission, limit, what or "the mission")
        return _Mission(mission, None, checked)
    except PlanningError as exc:
        if mission_mode and flown:
            raise
        return _Mission(None, str(exc), None)


def resume_plan(plan: Plan, progress: LogProgress, plan_sha256: str) -> Plan:
    """The plan that continues the flight logged in ``progress`` from its first unfinished
    spray leg (see :mod:`sprayplan.flight.resume`); ``plan_sha256`` is the fingerprint of
    ``plan``'s plan.json, which the log must name.

    Raises
    ------
    MissionError
        When the log is of another plan, or every leg is already done.
    PlanningError
        When the re-routed flight fails its checks.
    """
    first_leg = first_unfinished(progress, plan_sha256)
    resumed = resume_from(plan.coverage, plan.path, plan.schedule, first_leg)
    mission = _mission_of(resumed.plan)
    return _flown_as(
        plan,
        resumed.plan,
        resumed.path,
        resumed.schedule,
        first_leg,
        mission,
        fence=_fence_over(plan.spec, (resumed.plan, mission.checked)),
    )


def flights_to_fly(plan: Plan, progress: LogProgress | None, plan_sha256: str) -> list[Plan]:
    """The flights, in order, that fly ``plan`` (it whole, or its sorties), or that
    continue the flight logged in ``progress`` (``plan_sha256``: see :func:`resume_plan`).

    A plan of sorties continues at the logged sortie's first unfinished leg (re-routed from
    home, as :func:`resume_plan` does, or the sortie as planned when none of it was done),
    then flies the sorties after it; a logged sortie flown to its end continues with the
    next one. A flight whose tank ran dry, or that stopped in a leg (aborted, or its
    ground station killed), continues with the rest of the plan from where its spray is
    proven to have stopped (:mod:`sprayplan.flight.resume`), as new sorties
    (:func:`sprayplan.flight.sorties.carried_sorties`) numbered on from it; a log of one of
    those is resumed among them.

    Raises
    ------
    MissionError
        When the log is of another plan, or every leg is already done.
    PlanningError
        When a re-routed flight fails its checks.
    """
    if progress is None:
        return [sortie_plan(plan, s) for s in plan.sorties] or [plan]
    left = unfinished(progress, plan_sha256)
    if progress.stop is not None:  # a tank ran dry, or a leg was cut short: from there
        leg, stopped_xy_m = progress.stop
        finished = leg in progress.done  # it ran dry in the transit after that leg
        origin = (leg + 1, None) if finished else (leg, stopped_xy_m)
        carried: CarriedFrom = (*origin, (progress.sortie or 1) + 1)
        return _sortie_flights(plan, _sorties_of(plan, carried), carried) or _done(progress)
    if progress.carried is None and not plan.sorties:
        return [resume_plan(plan, progress, plan_sha256)]
    sorties = _sorties_of(plan, progress.carried)
    logged = [s for s in sorties if s.index == progress.sortie]
    if not logged:
        raise MissionError.one(
            progress.source,
            "--resume",
            "the log does not say which of this plan's sorties it flew; resume from the "
            "log of a sortie (a flight folder of this plan's fly or dry-run)",
        )
    (sortie,) = logged
    after = tuple(s for s in sorties if s.index > sortie.index)
    if not left:
        return _sortie_flights(plan, after, progress.carried) or _done(progress)
    if left[0] == sortie.first_leg:
        return _sortie_flights(plan, (sortie, *after), progress.carried)
    resumed = resume_from(
        sortie.coverage, sortie.path, sortie.schedule, left[0] - sortie.first_leg + 1
    )
    mission = _mission_of(resumed.plan, f"sortie {sortie.index}'s mission")
    # one fence over what is left to fly, kept on the vehicle from one flight to the next
    fence = _fence_over(
        plan.spec, (resumed.plan, mission.checked), *((s.coverage, s.mission) for s in after)
    )
    rest = _flown_as(
        plan,
        resumed.plan,
        resumed.path,
        resumed.schedule,
        left[0],
        mission,
        sorties=(),
        sortie=sortie.index,
        carried=progress.carried,
        fence=fence,
    )
    return [rest, *_sortie_flights(plan, after, progress.carried, fence)]


def _done(progress: LogProgress) -> list[Plan]:
    raise all_done(progress)


def _sorties_of(plan: Plan, carried: CarriedFrom | None) -> tuple[Sortie, ...]:
    """The plan's sorties, or those carried on from where a tank ran dry."""
    if carried is None:
        return plan.sorties
    leg, stopped_xy_m, first_index = carried
    return carried_sorties(plan.coverage, plan.path, plan.schedule, leg, stopped_xy_m, first_index)


def _sortie_flights(
    plan: Plan,
    chosen: tuple[Sortie, ...],
    carried: CarriedFrom | None,
    fence: Geofence | None = None,
) -> list[Plan]:
    """Those sorties as flights (the plan's own, or carried on from ``carried``), in
    ``fence``, or the plan's for its own sorties, or one over those carried on."""
    if carried is not None and fence is None:
        fence = _fence_over(plan.spec, *((s.coverage, s.mission) for s in chosen))
    return [sortie_plan(plan, s, carried, fence) for s in chosen]


def _fence_over(
    spec: MissionSpec, *flown: tuple[CoveragePlan, CheckedMission | None]
) -> Geofence | None:
    """One fence over every route of ``flown`` and, for mission flights, the autopilot's
    predicted path through its items (kept on the vehicle from one sortie to the next)."""
    legs = [leg for plan, _ in flown for leg in plan.route.legs]
    homes = tuple(plan.spec.home_m for plan, _ in flown)
    paths = tuple(checked.path.off_the_legs() for _, checked in flown if checked is not None)
    return plan_fence(spec, legs, homes, paths)
