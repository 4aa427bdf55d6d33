"""OMPL's RRT* on the learned cost (the ``rrtstar`` planner of :mod:`planit.planning.preference`).

The objective is a state-cost integral, ``∫ (1 + weight · c) ds``, written as
an :class:`ompl.base.OptimizationObjective` whose ``motionCost`` integrates
the cost grid along the motion (trapezoid rule, one step per grid cell): the
nanobind bindings dispatch a Python ``motionCost`` but not a Python
``stateCost`` on ``StateCostIntegralObjective`` (see preference's docstring).
``motionCostHeuristic`` (the straight-line distance, a lower bound since the
integrand is at least 1) lets RRT* prune and sample informed.

Determinism as in :mod:`planit.planning.ompl_planner`: OMPL's process-wide
seed is reset from ``seed`` before the query (its log silenced, since it calls
that an error), and every OMPL object lives inside the call.
"""

from __future__ import annotations

import math
import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from planit.planning.errors import NoPathFound
from planit.planning.free_space import FreeSpace
from planit.planning.objective import CostField, densify, path_cost, pull_string
from planit.world.geometry import FloatArray

#: Steering range, metres, and goal bias (measured in benchmarks/bench_planning.py).
RRT_RANGE_M = 0.5
RRT_GOAL_BIAS = 0.05
#: Motions of more grid steps than this are integrated with numpy, not in Python.
PYTHON_STEPS_MAX = 8
#: The raw tree path is densified to this spacing before string pulling, metres.
PULL_SPACING_M = 0.1


def _objective(info: object, cost: CostField, weight: float) -> object:
    values = cost.values.tolist()
    h, w = cost.values.shape
    ox, oy = float(cost.origin[0]), float(cost.origin[1])
    res = float(cost.resolution)

    def at(x: float, y: float) -> float:
        # Bilinear on cell centres, clamped at the edges (as CostField.at).
        u = min(max((x - ox) / res - 0.5, 0.0), w - 1.0)
        v = min(max((y - oy) / res - 0.5, 0.0), h - 1.0)
        j, i = min(int(u), w - 2) if w > 1 else 0, min(int(v), h - 2) if h > 1 else 0
        fu, fv = u - j, v - i
        r0, r1 = values[i], values[min(i + 1, h - 1)]
        j1 = min(j + 1, w - 1)
        top = r0[j] * (1 - fu) + r0[j1] * fu
        bottom = r1[j] * (1 - fu) + r1[j1] * fu
        return float(top * (1 - fv) + bottom * fv)

    class PreferenceObjective(ob.OptimizationObjective):  # type: ignore[misc]
        def __init__(self, si: object) -> None:
            super().__init__(si)

        def stateCost(self, state: object) -> object:  # noqa: N802 (OMPL's name)
            return ob.Cost(0.0)

        def motionCost(self, s1: object, s2: object) -> object:  # noqa: N802
            x1, y1 = s1[0], s1[1]  # type: ignore[index]
            x2, y2 = s2[0], s2[1]  # type: ignore[index]
            d = math.hypot(x2 - x1, y2 - y1)
            if weight == 0.0 or d == 0.0:
                return ob.Cost(d)
            n = max(1, math.ceil(d / res))
            if n > PYTHON_STEPS_MAX:
                # Rewiring asks for long motions early on: one vectorised call is cheaper.
                f = np.linspace(0.0, 1.0, n + 1)
                samples = np.column_stack([x1 + f * (x2 - x1), y1 + f * (y2 - y1)])
                c = cost.at(samples)
                mean = (float(c.sum()) - 0.5 * float(c[0] + c[-1])) / n
                return ob.Cost(d * (1.0 + weight * mean))
            total = 0.5 * (at(x1, y1) + at(x2, y2))
            for k in range(1, n):
                f_k = k / n
                total += at(x1 + f_k * (x2 - x1), y1 + f_k * (y2 - y1))
            return ob.Cost(d * (1.0 + weight * total / n))

        def motionCostHeuristic(self, s1: object, s2: object) -> object:  # noqa: N802
            return ob.Cost(math.hypot(s2[0] - s1[0], s2[1] - s1[1]))  # type: ignore[index]

    return PreferenceObjective(info)


def plan_rrtstar(
    free_space: FreeSpace,
    cost: CostField,
    start: FloatArray,
    goal: FloatArray,
    *,
    weight: float,
    time_limit_s: float,
    seed: int,
    max_iterations: int | None = None,
    informed: bool = True,
    simplify: bool = True,
) -> tuple[FloatArray, dict[str, float | int | str]]:
    """RRT* for ``time_limit_s`` (or ``max_iterations``), then J-aware string pulling
    (kept only if it does not raise J) -> ((K, 2) polyline, stats).

    ``time_limit_s`` is this one solve's share of the plan's budget
    (:func:`planit.planning.preference.plan` passes the time left); the string
    pulling after it is not bounded by it."""
    began = time.perf_counter()
    free = free_space.checker()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    ou.RNG.setSeed(int(seed) % (2**31 - 2) + 1)
    h, w = free_space.free.shape
    lo = free_space.origin
    hi = free_space.origin + np.array([w, h]) * free_space.resolution
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    for axis in range(2):
        bounds.setLow(axis, float(lo[axis]))
        bounds.setHigh(axis, float(hi[axis]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: free(s[0], s[1]))
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(free_space.resolution / 2 / float(np.max(hi - lo)))
    a, b = space.allocState(), space.allocState()
    a[0], a[1] = float(start[0]), float(start[1])
    b[0], b[1] = float(goal[0]), float(goal[1])
    setup.setStartAndGoalStates(a, b)
    objective = _objective(info, cost, weight)
    setup.setOptimizationObjective(objective)
    planner = og.RRTstar(info)
    planner.setRange(RRT_RANGE_M)
    planner.setGoalBias(RRT_GOAL_BIAS)
    # Rewire within a radius (OMPL caps it at the range) rather than to the k nearest,
    # which early on are metres away: every such motion is a long Python integral.
    planner.setKNearest(False)
    if informed:
        planner.setInformedSampling(True)
    setup.setPlanner(planner)
    done = ob.timedPlannerTerminationCondition(time_limit_s)
    if max_iterations is not None:
        limit = int(max_iterations)
        done = ob.plannerOrTerminationCondition(
            done, ob.PlannerTerminationCondition(lambda: planner.numIterations() >= limit)
        )
    status = setup.solve(done)
    solve_s = time.perf_counter() - began
    if not setup.haveExactSolutionPath() or not bool(status):
        raise NoPathFound(
            f"RRT* found no path from start to goal in {time_limit_s:.2f} s "
            f"({planner.numIterations()} iterations)"
        )
    tree_path = setup.getSolutionPath()
    raw = np.array(
        [
            [tree_path.getState(i)[0], tree_path.getState(i)[1]]
            for i in range(tree_path.getStateCount())
        ]
    )
    iterations = int(planner.numIterations())
    raw_j = path_cost(densify(raw, 0.05), cost, weight)[0]
    best = raw
    if simplify:
        pulled = pull_string(densify(raw, PULL_SPACING_M), free_space.segment_free, cost, weight)
        if path_cost(densify(pulled, 0.05), cost, weight)[0] <= raw_j:
            best = pulled
    stats: dict[str, float | int | str] = {
        "iterations": iterations,
        "solve_s": solve_s,
        "tree_cost": raw_j,
        "raw_vertices": len(raw),
        "vertices": len(best),
        "range_m": RRT_RANGE_M,
        "informed": int(informed),
        "plan_s": time.perf_counter() - began,
    }
    return best, stats
