"""The geometric planner (paper sections II and IV): regions, convex pieces, strips,
transits and the route, each stage in its own module; :func:`plan_coverage` chains them.
"""

from sprayplan.planning.coverage import CoveragePlan, Piece, PlanChecks, check_plan, plan_coverage

__all__ = ["CoveragePlan", "Piece", "PlanChecks", "check_plan", "plan_coverage"]
