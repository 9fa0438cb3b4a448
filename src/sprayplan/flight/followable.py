"""Plan slower where the vehicle's controller is predicted to leave the tolerance.

The trajectory keeps the speed, acceleration and jerk limits exactly, but a real
controller still lags where the commanded acceleration changes quickly while spraying (a
bend in a strip, a strip too short to reach spray speed). :mod:`.follow_model` predicts the
true track for the autopilot flown; where it leaves :data:`TARGET_SHARE` of
``tracking_tolerance_m`` while spraying, the legs flown within :data:`AROUND_S` of those
moments are stretched by :data:`SLOWDOWN` and the trajectory is planned again, for at most
:data:`ROUNDS` rounds. Slower rather than hope: the report states the prediction that
remains. Mission flights are flown by the autopilot's own navigation and are left as they
are.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sprayplan.flight.follow_model import CONTROLLERS, predicted_errors
from sprayplan.flight.path import FlightPath, plan_flight_path
from sprayplan.flight.schedule import FlightSchedule, build_schedule
from sprayplan.planning.coverage import CoveragePlan

ROUNDS = 3
SLOWDOWN = 1.3
TARGET_SHARE = 0.7
AROUND_S = 1.5


@dataclass(frozen=True, slots=True)
class Prediction:
    """The controller model's verdict on the final plan."""

    autopilot: str
    max_cross_track_m: float  # while spraying
    p95_cross_track_m: float
    slowed_legs: int  # route legs planned slower for it
    rounds: int


def followable_path(
    plan: CoveragePlan,
) -> tuple[FlightPath, FlightSchedule, Prediction | None]:
    """The flight path and schedule, slowed where needed (see the module docstring), and
    the prediction (None for a mission flight)."""
    spec = plan.spec
    path = plan_flight_path(plan)
    schedule = build_schedule(spec, path)
    if spec.flight.mode != "offboard":
        return path, schedule, None
    autopilot = spec.flight.autopilot
    model = CONTROLLERS[autopilot]
    limit = TARGET_SHARE * spec.vehicle.tracking_tolerance_m
    slow = np.ones(len(plan.route.legs))
    rounds = 0
    times, dist = predicted_errors(schedule, model)
    while rounds < ROUNDS and len(dist) and float(dist.max()) > limit:
        traj = path.trajectory
        start = traj.start_s + schedule.takeoff_s
        end = start + traj.durations_s
        bad = times[dist > limit]
        near = np.any(
            (start[:, None] <= bad[None, :] + AROUND_S) & (end[:, None] >= bad[None, :] - AROUND_S),
            axis=1,
        )
        legs = np.unique(traj.leg[near])
        slow[legs] *= SLOWDOWN
        rounds += 1
        path = plan_flight_path(plan, slow)
        schedule = build_schedule(spec, path)
        times, dist = predicted_errors(schedule, model)
    worst = float(dist.max()) if len(dist) else 0.0
    p95 = float(np.percentile(dist, 95)) if len(dist) else 0.0
    return path, schedule, Prediction(autopilot, worst, p95, int((slow > 1).sum()), rounds)
