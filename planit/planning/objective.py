"""The objective every planner minimises, and its one evaluator.

``J = ∫ (1 + weight · c(s)) ds`` over a base path, ``c`` the learned planning
cost per metre on a grid (:class:`CostField`, the convention of
:mod:`planit.planning.costmap`). :func:`path_cost` interpolates the grid
bilinearly and integrates each segment by the trapezoid rule at
``EVAL_SPACING_M`` steps; being additive over segments is what lets
:func:`pull_string` promise never to raise J.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from planit.affordance.params import AffordanceParams
from planit.planning import paths
from planit.planning.costmap import cost_grid, grid_shape
from planit.world.geometry import FloatArray
from planit.world.spec import EnvironmentSpec

#: ``(a, b) -> bool``: whether the base may move straight from a to b (both (2,)).
SegmentTest = Callable[[FloatArray, FloatArray], bool]
#: Step of the evaluator's trapezoid rule, metres (a fifth of the default grid's cell).
EVAL_SPACING_M = 0.01
#: String pulling stops scanning ahead after this many vertices that do not shorten J.
PULL_LOOKAHEAD = 12


@dataclass(frozen=True)
class CostField:
    """The planning cost per metre on a grid of cell centres (costmap's convention)."""

    origin: FloatArray  # (2,) lower-left corner of cell [0, 0]
    resolution: float
    values: FloatArray  # (H, W)

    @classmethod
    def of(
        cls, spec: EnvironmentSpec, params: AffordanceParams | None, resolution: float
    ) -> CostField:
        if params is None:
            x0, y0, _, _ = spec.room.bounds
            return cls(np.array([x0, y0]), resolution, np.zeros(grid_shape(spec, resolution)))
        grid = cost_grid(spec, params, resolution)
        return cls(grid.origin, grid.resolution, grid.planning_cost)

    def at(self, points: FloatArray) -> FloatArray:
        """Bilinear interpolation at (N, 2) floor points -> (N,); edge values outside."""
        col = (points[:, 0] - self.origin[0]) / self.resolution - 0.5
        row = (points[:, 1] - self.origin[1]) / self.resolution - 0.5
        result: FloatArray = ndimage.map_coordinates(
            self.values, [row, col], order=1, mode="nearest"
        )
        return result


def segment_costs(points: FloatArray, cost: CostField) -> FloatArray:
    """∫ c ds over each segment of a (K, 2) polyline -> (K-1,), trapezoid rule at
    ``EVAL_SPACING_M`` (at least one step per segment)."""
    a, b = points[:-1, :2], points[1:, :2]
    lengths = np.linalg.norm(b - a, axis=1)
    steps = np.maximum(1, np.ceil(lengths / EVAL_SPACING_M).astype(np.int64))
    owner = np.repeat(np.arange(len(a)), steps + 1)
    # Position of every sample within its segment, 0 … 1.
    first = np.concatenate([[0], np.cumsum(steps + 1)[:-1]])
    local = (np.arange(len(owner)) - first[owner]) / steps[owner]
    samples = a[owner] + local[:, None] * (b - a)[owner]
    values = cost.at(samples)
    ends = values[first] + values[first + steps]
    sums = np.add.reduceat(values, first) if len(first) else np.zeros(0)
    # Trapezoid: (sum of all samples - half of both ends) * step length.
    result: FloatArray = (sums - 0.5 * ends) * lengths / steps
    return result


def path_cost(points: FloatArray, cost: CostField, weight: float) -> tuple[float, float, float]:
    """The evaluator: (J, ∫ c ds, length) of a (K, >=2) polyline."""
    if len(points) < 2:
        return 0.0, 0.0, 0.0
    preference = float(segment_costs(points, cost).sum())
    length = paths.path_length(points)
    return length + weight * preference, preference, length


def densify(points: FloatArray, spacing: float) -> FloatArray:
    """The same polyline (K, 2) with points at most ``spacing`` apart, every vertex kept."""
    out = [points[:1]]
    for a, b in itertools.pairwise(points):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing - 1e-9))
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def pull_string(
    points: FloatArray,
    segment_free: SegmentTest,
    cost: CostField,
    weight: float,
    *,
    passes: int = 3,
) -> FloatArray:
    """Replace runs of vertices by straight segments that are free and no costlier in J.

    points : (K, 2) -> (K', 2), same ends. Each replacement lowers or keeps the
    segment-additive J of :func:`path_cost`, so the result's J is no higher.
    """
    current = np.asarray(points, dtype=float)
    for _ in range(passes):
        if len(current) < 3:
            break
        seg_j = np.linalg.norm(np.diff(current, axis=0), axis=1)
        seg_j = seg_j + weight * segment_costs(current, cost)
        chain = np.concatenate([[0.0], np.cumsum(seg_j)])
        kept = [0]
        k = 0
        while k < len(current) - 1:
            best, misses = k + 1, 0
            for m in range(k + 2, len(current)):
                if _segment_ok(
                    current[k], current[m], chain[m] - chain[k], segment_free, cost, weight
                ):
                    best, misses = m, 0
                else:
                    misses += 1
                    if misses > PULL_LOOKAHEAD:
                        break
            kept.append(best)
            k = best
        if len(kept) == len(current):
            break
        current = current[kept]
    return current


def _segment_ok(
    a: FloatArray,
    b: FloatArray,
    budget: float,
    segment_free: SegmentTest,
    cost: CostField,
    weight: float,
) -> bool:
    if not segment_free(a, b):
        return False
    pair = np.stack([a, b])
    j = float(np.linalg.norm(b - a)) + weight * float(segment_costs(pair, cost)[0])
    return j <= budget + 1e-12


#: Vertex relaxation: first step, metres, halved this many times.
RELAX_STEP_M = 0.1
RELAX_HALVINGS = 4


def relax_vertices(
    points: FloatArray,
    segment_free: SegmentTest,
    cost: CostField,
    weight: float,
) -> FloatArray:
    """Move interior vertices of a (K, 2) polyline one at a time by shrinking steps along
    x and y, keeping a move only where both adjacent segments stay free and their J
    falls (so the path's J never rises) -> (K, 2), same ends."""
    current = np.array(points, dtype=float)
    moves = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    step = RELAX_STEP_M
    for _ in range(RELAX_HALVINGS + 1):
        for k in range(1, len(current) - 1):
            before = _local_j(current[k - 1], current[k], current[k + 1], cost, weight)
            for move in moves:
                trial = current[k] + step * move
                j = _local_j(current[k - 1], trial, current[k + 1], cost, weight)
                if (
                    j < before - 1e-12
                    and segment_free(current[k - 1], trial)
                    and segment_free(trial, current[k + 1])
                ):
                    current[k], before = trial, j
        step /= 2
    return current


def _local_j(a: FloatArray, b: FloatArray, c: FloatArray, cost: CostField, weight: float) -> float:
    three = np.stack([a, b, c])
    length = float(np.linalg.norm(b - a) + np.linalg.norm(c - b))
    return length + weight * float(segment_costs(three, cost).sum())
