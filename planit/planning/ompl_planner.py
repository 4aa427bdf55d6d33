"""Base paths from OMPL's RRT-Connect in the plane.

The state is the base's position; a state is valid when the footprint's
inscribed disk fits (:meth:`CollisionWorld.point_checker`). Headings are chosen
afterwards (:func:`planit.planning.paths.assign_headings`), when the exact
square is checked.

Determinism: OMPL draws from one process-wide seed generator. Reseeding it
before every query (``RNG.setSeed``) makes each plan depend only on its seed;
OMPL logs that reseeding as an error, so its log is silenced while we plan.
All OMPL objects live inside one call, so nothing outlives the query (nanobind
otherwise reports "leaked" objects at interpreter exit).
"""

from __future__ import annotations

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planit.planning.collision import CollisionWorld
from planit.world.geometry import FloatArray

#: RRT-Connect's extension step, metres (the original system used 0.15 m).
RRT_RANGE_M = 0.15
#: A query gives up after this many state validity checks. Counting checks rather
#: than seconds keeps a plan independent of how busy the machine is, so the same
#: seed gives the same path on a loaded CI machine and on a laptop.
MAX_VALIDITY_CHECKS = 60_000
#: Safety net only (a check costs about a microsecond): a query still running then is dropped.
PLAN_TIME_LIMIT_S = 10.0


def plan_path(
    world: CollisionWorld,
    start: FloatArray,
    goal: FloatArray,
    *,
    radius: float,
    seed: int,
    time_limit_s: float = PLAN_TIME_LIMIT_S,
) -> FloatArray | None:
    """A collision-free polyline (K, 2) from ``start`` to ``goal``, or ``None``."""
    free = world.point_checker(radius)
    if not (free(float(start[0]), float(start[1])) and free(float(goal[0]), float(goal[1]))):
        return None
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    lo = world.polygon.min(axis=0)
    hi = world.polygon.max(axis=0)
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for axis in range(2):
        bounds.setLow(axis, float(lo[axis]))
        bounds.setHigh(axis, float(hi[axis]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    checks = 0

    def valid(state: object) -> bool:
        nonlocal checks
        checks += 1
        return free(state[0], state[1])  # type: ignore[index]

    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    extent = float(np.max(hi - lo))
    info.setStateValidityCheckingResolution(0.02 / extent)
    a, b = space.allocState(), space.allocState()
    a[0], a[1] = float(start[0]), float(start[1])
    b[0], b[1] = float(goal[0]), float(goal[1])
    setup.setStartAndGoalStates(a, b)
    planner = og.RRTConnect(info)
    planner.setRange(RRT_RANGE_M)
    setup.setPlanner(planner)
    done = ob.plannerOrTerminationCondition(
        ob.PlannerTerminationCondition(lambda: checks > MAX_VALIDITY_CHECKS),
        ob.timedPlannerTerminationCondition(time_limit_s),
    )
    status = setup.solve(done)
    if not setup.haveExactSolutionPath() or not bool(status):
        return None
    path = setup.getSolutionPath()
    return np.array(
        [[path.getState(i)[0], path.getState(i)[1]] for i in range(path.getStateCount())]
    )
