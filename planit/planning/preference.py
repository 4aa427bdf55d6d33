"""Planning with the learned cost: the optimum on a grid, OMPL's RRT*, and the shortest path.

**Objective.** Every planner minimises, over collision-free base paths from
``start`` to ``goal``,

    J = ∫ (1 + weight · c(s)) ds,

where ``c`` is the learned *planning cost per metre*, ``log(1 + c_act/c_bg)``
(:mod:`planit.planning.costmap`): ``weight`` says how many metres of detour one
unit of annoyance is worth. ``shortest`` plans with ``weight = 0`` (length only)
but its result is scored with the requested weight, so the two can be compared.

**One evaluator** (:func:`planit.planning.objective.path_cost`) scores
every planner's final path: the cost grid (cell centres at ``resolution``) is
interpolated bilinearly, and each segment is integrated by the trapezoid rule
at ``EVAL_SPACING_M`` steps. It is additive over segments, which is what lets
the post-processing below promise never to raise J.

**Free space** (:mod:`planit.planning.free_space`): the cost grid's cells
where the PR2 footprint square fits at some heading. The exact oriented
square is checked again on every waypoint of the returned path (headings from
:func:`paths.assign_headings`, then :meth:`CollisionWorld.footprint_collisions`).
Between cell centres it can still touch something (most often where an optimum
hugs a wall); then the query is planned again with a larger square
(``FOOTPRINT_MARGINS_M``) until the planner's own path passes, and the lowest-J
candidate that passed, at any margin, is returned. A colliding path is never
returned.

**Planners.**

* ``grid``: :class:`skimage.graph.MCP_Geometric` (8-connected) on the cost grid,
  cells outside the free space impassable; then J-aware string pulling
  (:func:`planit.planning.objective.pull_string`), which replaces a run of
  vertices by a straight segment only where it is free *and* has no higher J,
  and vertex relaxation (:func:`planit.planning.objective.relax_vertices`),
  which moves a vertex only where J falls. The shortest path, refined the same
  way, is a second start (:func:`grid_candidates`); the lower J is returned.
* ``rrtstar``: OMPL's RRT* in the plane. The nanobind bindings do *not*
  dispatch a Python override of ``StateCostIntegralObjective.stateCost`` (an
  override is never called; the plan is then the plain path-length one,
  measured), but they do dispatch ``OptimizationObjective.motionCost``, so the
  objective (:mod:`planit.planning.rrtstar`) is a state-cost integral written as
  its motion cost: the trapezoid rule on the cost grid along each motion, with
  the straight-line length as an admissible heuristic (``1 + weight·c ≥ 1``).
  OMPL is reseeded from ``seed`` before the query (as in
  :mod:`planit.planning.ompl_planner`); the run stops at its share of
  ``time_limit_s`` (below) or, when given, after ``max_iterations`` (a plan
  that depends only on the seed needs the latter: wall-clock stops depend on
  the machine). The path is then
  densified and string-pulled like the grid's, kept only if J does not rise.
* ``shortest``: the grid planner with ``weight = 0``; ``params`` may be ``None``
  (then ``cost`` is the length and ``preference_cost`` 0).

**One budget per plan.** :func:`plan` takes its deadline at entry, so the cost
grid, every free space and every retry count against it:

* ``rrtstar`` gets ``time_limit_s`` in all. RRT* is anytime (a timed solve runs
  to its stop), so a solve that took all the time left would leave no retry any
  time: each solve but the last margin's gets ``RRT_SOLVE_SHARE`` (three
  quarters) of what is left, or all of it when that share would be under
  ``MIN_SOLVE_S``. No solve starts with less than ``MIN_SOLVE_S`` left; then
  :class:`PlanningTimeout` (a :class:`NoPathFound`) says the time ran out. A query
  that passes at the first margin (most do) loses a quarter of its solve time; one
  that needs a retry gets a short second solve and a worse J than before, when it
  took twice its time limit (measured in docs/planning.md, "One time budget").
* ``grid`` and ``shortest`` are deterministic, and a wall-clock stop would make
  their result depend on the machine's load; ``time_limit_s`` does not apply to
  them. They get a fixed cap, ``GRID_TIME_LIMIT_S`` (10 s; a query at
  ``MAX_PLAN_CELLS`` took 0.75 s a margin on this loaded 2-core machine, so all
  four margins fit about three times over), checked between margins and between
  the candidate searches; past it, the lowest-J path that already passed the
  footprint check is returned (``stats["out_of_time"] = 1``), or
  :class:`PlanningTimeout` raised.

A plan can overrun its budget by the one step that was running when the
deadline passed (a search, a free space, the footprint check), not by a retry.
``MAX_PLAN_CELLS`` bounds those steps: a finer grid is refused before any work.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Literal, get_args

import numpy as np
from skimage.graph import MCP_Geometric

from planit.affordance.params import AffordanceParams
from planit.planning import paths
from planit.planning.collision import CollisionWorld
from planit.planning.costmap import check_resolution, grid_shape
from planit.planning.errors import EndpointNotFree, NoPathFound
from planit.planning.free_space import FreeSpace
from planit.planning.objective import (
    CostField,
    densify,
    path_cost,
    pull_string,
    relax_vertices,
)
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.planning.rrtstar import plan_rrtstar
from planit.world import geometry
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

PlannerName = Literal["grid", "rrtstar", "shortest"]
PLANNERS: tuple[str, ...] = get_args(PlannerName)
__all__ = [
    "PLANNERS",
    "EndpointNotFree",
    "NoPathFound",
    "PlanResult",
    "PlannerName",
    "PlanningTimeout",
    "check_plan_cells",
    "plan",
]

#: Bounds on the inputs: a weight must be finite and >= 0; a time limit in (0, 30] s.
MAX_WEIGHT = 1e6
MAX_TIME_LIMIT_S = 30.0
#: Spacing of the returned path's waypoints, metres: each one's footprint is checked.
PATH_SPACING_M = 0.05
#: Extra side added to the footprint square of the free space, tried in turn when the
#: exact check of a returned path fails between cell centres (metres).
FOOTPRINT_MARGINS_M: tuple[float, ...] = (0.0, 0.03, 0.06, 0.12)
#: The grid path is densified to this spacing before its vertices are relaxed, metres.
RELAX_SPACING_M = 0.25
#: Headings at which an endpoint's square may fit (a square repeats every 90°).
ENDPOINT_HEADINGS_RAD = tuple(math.radians(d) for d in range(0, 90, 15))
#: Most cells a planning grid may have: a 25 m x 25 m room at 5 cm, 10 m x 10 m at the
#: API's finest 2 cm. A grid query on 248,000 cells took 0.75 s a margin on this 2-core
#: machine, so four margins fit well inside GRID_TIME_LIMIT_S; the cost grid's own cap
#: (costmap.MAX_CELLS, 1e6) let one plan run 4 free spaces and 8 searches on 1e6 cells.
MAX_PLAN_CELLS = 250_000
#: The wall-clock budget of ``grid`` and ``shortest`` (they ignore ``time_limit_s``:
#: see the module docstring), seconds.
GRID_TIME_LIMIT_S = 10.0
#: Share of the time left that an ``rrtstar`` solve gets when a larger margin may follow:
#: most queries pass at the first margin, so it gets most; a retry still gets a solve.
RRT_SOLVE_SHARE = 0.75
#: No RRT* solve starts with less time left than this, seconds.
MIN_SOLVE_S = 0.05


class PlanningTimeout(NoPathFound):
    """The plan's time budget ran out before a collision-free path passed the footprint check."""


@dataclass(frozen=True)
class _Deadline:
    """When a plan must stop (a ``time.perf_counter`` instant) and why."""

    at: float
    budget_s: float
    planner: str

    def left(self) -> float:
        return self.at - time.perf_counter()

    def check(self, before: str) -> None:
        """Raise :class:`PlanningTimeout` if the deadline has passed."""
        if self.left() <= 0.0:
            raise self.timeout(before)

    def timeout(self, before: str) -> PlanningTimeout:
        what = "time_limit_s" if self.planner == "rrtstar" else "GRID_TIME_LIMIT_S"
        return PlanningTimeout(
            f"no path found in time: the {self.planner!r} planner's budget of "
            f"{self.budget_s:g} s ({what}) ran out before {before}"
        )


@dataclass(frozen=True)
class PlanResult:
    """A planned base path and what it costs under the one evaluator (:func:`path_cost`)."""

    path: FloatArray  # (K, 3) x, y, theta every PATH_SPACING_M, start and goal included
    length_m: float
    cost: float  # J = ∫ (1 + weight · c) ds
    preference_cost: float  # ∫ c ds
    planner: str
    stats: dict[str, float | int | str] = field(default_factory=dict)


# -- the entry point ---------------------------------------------------------------


def plan(
    spec: EnvironmentSpec,
    params: AffordanceParams | None,
    start: FloatArray | tuple[float, float],
    goal: FloatArray | tuple[float, float],
    *,
    planner: PlannerName,
    weight: float = 1.0,
    time_limit_s: float = 1.0,
    seed: int = 0,
    resolution: float = 0.05,
    max_iterations: int | None = None,
) -> PlanResult:
    """A collision-free base path from ``start`` to ``goal`` (x, y) minimising J.

    ``rrtstar`` stops within ``time_limit_s``, ``grid`` and ``shortest`` within
    ``GRID_TIME_LIMIT_S``, each counted from entry, give or take the one step
    running at the deadline (module docstring).

    Raises :class:`EndpointNotFree` (``.which`` is ``"start"`` or ``"goal"``),
    :class:`NoPathFound` (:class:`PlanningTimeout` when the budget ran out), and
    ValueError for an unknown planner, a weight that is negative or not finite,
    a time limit outside (0, 30] s, a bad resolution
    (:func:`costmap.check_resolution`), a planning grid of more than
    ``MAX_PLAN_CELLS`` cells (:func:`check_plan_cells`), ``max_iterations < 1``,
    or ``params=None`` with a planner other than ``shortest``.
    """
    began = time.perf_counter()
    budget_s = time_limit_s if planner == "rrtstar" else GRID_TIME_LIMIT_S
    deadline = _Deadline(began + budget_s, budget_s, planner)
    _check_arguments(params, planner, weight, time_limit_s, max_iterations)
    check_resolution(spec, resolution)
    check_plan_cells(spec, resolution)
    a = _point(start, "start")
    b = _point(goal, "goal")
    world = CollisionWorld.from_spec(spec)
    _check_endpoint(world, a, "start")
    _check_endpoint(world, b, "goal")
    cost_began = time.perf_counter()
    cost = CostField.of(spec, params, resolution)
    cost_s = time.perf_counter() - cost_began
    plan_weight = 0.0 if planner == "shortest" else weight
    attempts: list[str] = []
    best: PlanResult | None = None
    best_plan_j = math.inf
    out_of_time = False
    for margin_index, margin in enumerate(FOOTPRINT_MARGINS_M):
        last_margin = margin_index == len(FOOTPRINT_MARGINS_M) - 1
        try:
            deadline.check(f"the free space at margin {margin:.2f} m")
            space = FreeSpace.of(
                world, cost.origin, cost.resolution, cost.values.shape, margin=margin
            )
            space = space.with_cells_free(a, b)
            if planner == "rrtstar":
                found = plan_rrtstar(
                    space,
                    cost,
                    a,
                    b,
                    weight=weight,
                    time_limit_s=_solve_time(deadline, margin, last_margin),
                    seed=seed,
                    max_iterations=max_iterations,
                )
                candidates = [found]
            else:
                candidates = grid_candidates(
                    space, cost, a, b, weight=plan_weight, deadline=deadline
                )
        except PlanningTimeout:
            if best is None:
                raise
            out_of_time = True
            break  # return what passed before
        except NoPathFound:
            if best is None:
                raise
            break  # a larger square closed the way; keep what passed before
        planner_passed = False
        for index, (polyline, stats) in enumerate(candidates):
            poses = footprint_checked(polyline, world)
            if poses is None:
                continue
            planner_passed |= index == 0
            plan_j = path_cost(poses, cost, plan_weight)[0]
            if best is None or plan_j < best_plan_j:
                j, preference, length = path_cost(poses, cost, weight)
                stats = {**stats, "footprint_margin_m": margin, "attempts": len(attempts) + 1}
                best, best_plan_j = PlanResult(poses, length, j, preference, planner, stats), plan_j
        if planner_passed:
            break
        attempts.append(f"{margin:.2f}")
    if best is None:
        raise NoPathFound(
            "no path from start to goal on which the PR2 footprint fits "
            f"(tried extra footprint margins {', '.join(attempts)} m)"
        )
    best.stats.update(
        cost_grid_s=cost_s,
        total_s=time.perf_counter() - began,
        budget_s=budget_s,
        out_of_time=int(out_of_time),
        weight=weight,
        resolution_m=resolution,
    )
    return best


def check_plan_cells(spec: EnvironmentSpec, resolution: float) -> None:
    """Refuse a planning grid of more than ``MAX_PLAN_CELLS`` cells (ValueError naming
    the coarsest-needed resolution)."""
    h, w = grid_shape(spec, resolution)
    if h * w <= MAX_PLAN_CELLS:
        return
    x0, y0, x1, y1 = spec.room.bounds
    coarser = math.ceil(1000 * math.sqrt((x1 - x0) * (y1 - y0) / MAX_PLAN_CELLS)) / 1000
    while math.prod(grid_shape(spec, coarser)) > MAX_PLAN_CELLS:
        coarser += 0.001
    raise ValueError(
        f"a {resolution:g} m planning grid over this room has {h * w} cells, more than "
        f"{MAX_PLAN_CELLS}: use a coarser resolution (at least {coarser:.3f} m here)"
    )


def _solve_time(deadline: _Deadline, margin: float, last_margin: bool) -> float:
    """The seconds one RRT* solve may take (see the module docstring)."""
    left = deadline.left()
    if left < MIN_SOLVE_S:
        raise deadline.timeout(f"the RRT* solve at margin {margin:.2f} m")
    share = left * RRT_SOLVE_SHARE
    return left if last_margin or share < MIN_SOLVE_S else share


def footprint_checked(polyline: FloatArray, world: CollisionWorld) -> FloatArray | None:
    """(K, 2) -> (T, 3) poses every ``PATH_SPACING_M`` with headings at which the exact
    footprint touches nothing, or ``None`` if some waypoint fits at no heading."""
    dense = densify(polyline, PATH_SPACING_M)
    headings = paths.assign_headings(dense, world)
    if headings is None:
        return None
    poses = np.column_stack([dense, headings])
    return None if world.footprint_collisions(poses).any() else poses


def _check_arguments(
    params: AffordanceParams | None,
    planner: str,
    weight: float,
    time_limit_s: float,
    max_iterations: int | None,
) -> None:
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {', '.join(PLANNERS)}, got {planner!r}")
    if not (math.isfinite(weight) and 0.0 <= weight <= MAX_WEIGHT):
        raise ValueError(f"weight must be finite and between 0 and {MAX_WEIGHT:g}, got {weight}")
    if not (math.isfinite(time_limit_s) and 0.0 < time_limit_s <= MAX_TIME_LIMIT_S):
        raise ValueError(
            f"time_limit_s must be in (0, {MAX_TIME_LIMIT_S:g}] seconds, got {time_limit_s}"
        )
    if max_iterations is not None and max_iterations < 1:
        raise ValueError(f"max_iterations must be at least 1, got {max_iterations}")
    if params is None and planner != "shortest":
        raise ValueError(
            f"the {planner!r} planner needs a model (params); only 'shortest' does not"
        )


def _point(value: FloatArray | tuple[float, float], which: str) -> FloatArray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (2,) or not np.isfinite(array).all():
        raise ValueError(f"{which} must be two finite numbers x, y, got {value!r}")
    return array


def _check_endpoint(
    world: CollisionWorld, point: FloatArray, which: Literal["start", "goal"]
) -> None:
    if not geometry.points_in_polygon(point[None], world.polygon)[0]:
        raise EndpointNotFree(which, point, "it is outside the room")
    if world.clearance_at(point[None])[0] < INSCRIBED_RADIUS_M:
        raise EndpointNotFree(
            which, point, "the PR2 footprint would touch a wall, an obstacle or a person there"
        )
    poses = np.array([[point[0], point[1], h] for h in ENDPOINT_HEADINGS_RAD])
    if world.footprint_collisions(poses).all():
        raise EndpointNotFree(which, point, "the PR2 footprint fits there at no heading")


# -- grid --------------------------------------------------------------------------


def plan_grid(
    space: FreeSpace,
    cost: CostField,
    start: FloatArray,
    goal: FloatArray,
    *,
    weight: float,
    deadline: _Deadline | None = None,
) -> tuple[FloatArray, dict[str, float | int | str]]:
    """The MCP optimum over the free cells, string-pulled and relaxed -> ((K, 2), stats).

    Raises :class:`PlanningTimeout` if ``deadline`` passes during the search."""
    began = time.perf_counter()
    free = space.free
    s_cell, g_cell = space.cell(start), space.cell(goal)
    per_cell = np.where(free, 1.0 + weight * cost.values, np.inf)
    # 8-connected: scikit-image's MCP_Geometric refuses longer moves (knight moves).
    mcp = MCP_Geometric(per_cell, fully_connected=True)
    cumulative, _ = mcp.find_costs([s_cell], [g_cell])
    if not math.isfinite(float(cumulative[g_cell])):
        raise NoPathFound("no path from start to goal: they are in parts of the room not joined")
    cells = np.array(mcp.traceback(g_cell), dtype=float)  # (K, 2) row, col
    centres = cost.origin + (cells[:, ::-1] + 0.5) * cost.resolution
    raw = np.vstack([start, centres[1:-1], goal]) if len(centres) > 2 else np.stack([start, goal])
    mcp_s = time.perf_counter() - began
    if deadline is not None:
        deadline.check("refining the grid path")
    pulled = refine(raw, space, cost, weight)
    stats: dict[str, float | int | str] = {
        "grid_cells": int(free.size),
        "free_cells": int(free.sum()),
        "mcp_cost": float(cumulative[g_cell]) * cost.resolution,
        "raw_vertices": len(raw),
        "vertices": len(pulled),
        "mcp_s": mcp_s,
        "plan_s": time.perf_counter() - began,
    }
    return pulled, stats


def refine(points: FloatArray, space: FreeSpace, cost: CostField, weight: float) -> FloatArray:
    """String pulling, vertex relaxation, string pulling: (K, 2) -> (K', 2), J no higher."""
    pulled = pull_string(points, space.segment_free, cost, weight)
    relaxed = relax_vertices(densify(pulled, RELAX_SPACING_M), space.segment_free, cost, weight)
    return pull_string(relaxed, space.segment_free, cost, weight)


def grid_candidates(
    space: FreeSpace,
    cost: CostField,
    start: FloatArray,
    goal: FloatArray,
    *,
    weight: float,
    deadline: _Deadline | None = None,
) -> list[tuple[FloatArray, dict[str, float | int | str]]]:
    """The grid planner's paths, of which :func:`plan` returns the lowest J.

    The MCP optimum is exact on the grid's 8-connected graph, but that graph's
    lengths and the evaluator's differ by up to 8 % (a 22.5° line), so it can
    miss the continuous optimum's route. The shortest path, and it refined under
    J, are tried too (a second start for the local refinement); that also makes
    ``grid``'s J never above ``shortest``'s for the same query. Raises
    :class:`PlanningTimeout` if ``deadline`` passes between the searches.
    """
    optimum, stats = plan_grid(space, cost, start, goal, weight=weight, deadline=deadline)
    out = [(optimum, {**stats, "grid_start": "mcp"})]
    if weight > 0:
        if deadline is not None:
            deadline.check("the shortest path's search")
        shortest, shortest_stats = plan_grid(
            space, cost, start, goal, weight=0.0, deadline=deadline
        )
        if deadline is not None:
            deadline.check("refining the shortest path")
        refined = refine(shortest, space, cost, weight)
        out.append((refined, {**shortest_stats, "grid_start": "shortest, refined"}))
        out.append((shortest, {**shortest_stats, "grid_start": "shortest"}))
    return out
