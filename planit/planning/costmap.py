"""The learned cost over a room: per waypoint (with who is responsible) and on a grid.

Two quantities, both from one fitted model (:class:`AffordanceParams`):

* ``c(t | E)``, the mixture density of :func:`planit.affordance.model.cost_map`:
  what the model says about a point, in the fitted mixture's units. The cost
  map endpoints and pictures show it.
* the **planning cost per metre**, ``log(1 + c_act(t) / c_bg)``: the term the
  paper-form (``product``) aggregation sums per waypoint
  (:mod:`planit.evaluation.learned`). It is dimensionless, exactly 0 far from
  every activity, and grows where an annoyed person's label is more likely than
  a stray one. A planner minimises ``∫ (1 + weight · that) ds`` (see
  :mod:`planit.planning.preference`), so ``weight`` says how many metres of
  detour one unit of annoyance is worth.

Grid convention (the one ROS ``map_server`` uses): ``origin`` is the floor
position of the lower-left corner of cell ``[0, 0]``; row ``i`` covers
``y ∈ [origin_y + i·res, origin_y + (i+1)·res)``, so row 0 is the *lowest* y
(an image drawn from it must be flipped to put +y up). Values are sampled at
cell centres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from planit.affordance.features import Instances, instances_of
from planit.affordance.model import check_components, point_log_terms
from planit.affordance.params import AffordanceParams
from planit.evaluation.learned import activity_to_background
from planit.world import geometry
from planit.world.geometry import BoolArray, FloatArray
from planit.world.spec import EnvironmentSpec

#: Finest and coarsest grid the service computes, metres per cell. Finer than 1 cm
#: is below the model's own precision; coarser than 50 cm loses the person.
MIN_RESOLUTION_M = 0.01
MAX_RESOLUTION_M = 0.5
#: Most cells one grid may have (a 20 m x 20 m room at 1 cm is 4e6; this is 1e6).
MAX_CELLS = 1_000_000
#: Most (cell, instance) values a grid is computed with at once: the model's arrays are
#: cells x instances, so a 1e6-cell map of a 150-instance room is computed in pieces of
#: ~27 000 cells (a few arrays of 32 MB each) instead of at once (GBs).
CHUNK_VALUES = 4_000_000


@dataclass(frozen=True)
class WaypointCosts:
    """The model at N points of a room with I instances."""

    cost: FloatArray  # (N,) c(t | E)
    planning_cost: FloatArray  # (N,) log(1 + c_act / c_bg), per metre
    #: (N, I) each instance's share of c(t | E); rows sum to 1, or are 0 where c = 0.
    responsibilities: FloatArray


def room_instances(spec: EnvironmentSpec, params: AffordanceParams) -> Instances:
    """The instances the model scores in ``spec``: activities, and presences if it has them."""
    return instances_of(spec, presence=params.presence)


def waypoint_costs(
    points: FloatArray, spec: EnvironmentSpec, params: AffordanceParams
) -> WaypointCosts:
    """c(t | E), the planning cost and each instance's share at ``points`` (N, >=2)."""
    xy = np.asarray(points, dtype=float)[:, :2]
    instances = room_instances(spec, params)
    n, m = len(xy), len(instances)
    if m == 0:
        return WaypointCosts(np.zeros(n), np.zeros(n), np.zeros((n, 0)))
    check_components(instances, params)
    terms = np.exp(point_log_terms(xy, instances, params))
    cost = terms.sum(axis=1)
    shares = np.divide(terms, cost[:, None], out=np.zeros_like(terms), where=cost[:, None] > 0)
    area = geometry.polygon_area(spec.room.polygon)
    planning = np.log1p(activity_to_background(cost, instances, params, area))
    return WaypointCosts(cost, planning, shares)


@dataclass(frozen=True)
class CostGrid:
    """A room's learned cost sampled on a regular grid (module docstring: the convention)."""

    origin: FloatArray  # (2,) x, y of cell [0, 0]'s lower-left corner, metres
    resolution: float  # metres per cell
    cost: FloatArray  # (H, W) c(t | E) at cell centres; 0 outside the room
    planning_cost: FloatArray  # (H, W) log(1 + c_act / c_bg) at cell centres; 0 outside
    inside: BoolArray  # (H, W) cell centre on the room's floor
    #: (H, W) index (in :func:`room_instances` order) of the instance with the largest share
    #: of the cell's cost; -1 outside the room and where the cost is 0.
    dominant: NDArray[np.int64]

    @property
    def shape(self) -> tuple[int, int]:
        h, w = self.cost.shape
        return h, w

    def centres(self) -> FloatArray:
        """Floor position of every cell centre, (H, W, 2)."""
        return grid_centres(self.origin, self.resolution, self.shape)


def cells_per_chunk(n_instances: int, max_values: int = CHUNK_VALUES) -> int:
    """How many cells to compute at once for a room of ``n_instances`` (>= 1)."""
    return max(1, max_values // max(1, n_instances))


def grid_centres(origin: FloatArray, resolution: float, shape: tuple[int, int]) -> FloatArray:
    """Cell centres of a grid, (H, W, 2): ``[i, j] = origin + ((j, i) + 0.5) · resolution``."""
    h, w = shape
    xs = origin[0] + (np.arange(w) + 0.5) * resolution
    ys = origin[1] + (np.arange(h) + 0.5) * resolution
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx, gy], axis=-1)


def grid_shape(spec: EnvironmentSpec, resolution: float) -> tuple[int, int]:
    """(H, W) of the grid covering the room's bounding box at ``resolution``."""
    x0, y0, x1, y1 = spec.room.bounds
    return math.ceil((y1 - y0) / resolution - 1e-9), math.ceil((x1 - x0) / resolution - 1e-9)


def check_resolution(spec: EnvironmentSpec, resolution: float) -> None:
    """Refuse a resolution out of range, or one that makes too many cells (ValueError)."""
    if not (MIN_RESOLUTION_M <= resolution <= MAX_RESOLUTION_M) or not math.isfinite(resolution):
        raise ValueError(
            f"resolution must be between {MIN_RESOLUTION_M} and {MAX_RESOLUTION_M} m, "
            f"got {resolution}"
        )
    h, w = grid_shape(spec, resolution)
    if h * w > MAX_CELLS:
        raise ValueError(
            f"a {resolution} m grid over this room has {h * w} cells, more than {MAX_CELLS}: "
            "use a coarser resolution"
        )


def cost_grid(
    spec: EnvironmentSpec,
    params: AffordanceParams,
    resolution: float,
    *,
    chunk_cells: int | None = None,
) -> CostGrid:
    """The room's cost map at ``resolution`` metres per cell, over its bounding box.

    The cells are computed ``chunk_cells`` at a time (default :func:`cells_per_chunk`);
    every cell's numbers are its own, so the result does not depend on the chunk size.
    """
    check_resolution(spec, resolution)
    if chunk_cells is not None and chunk_cells < 1:
        raise ValueError(f"chunk_cells must be at least 1, got {chunk_cells}")
    x0, y0, _, _ = spec.room.bounds
    origin = np.array([x0, y0])
    shape = grid_shape(spec, resolution)
    centres = grid_centres(origin, resolution, shape).reshape(-1, 2)
    inside = geometry.points_in_polygon(centres, spec.room.polygon)
    floor = centres[inside]
    n_instances = len(room_instances(spec, params))
    step = chunk_cells or cells_per_chunk(n_instances)
    floor_cost = np.zeros(len(floor))
    floor_planning = np.zeros(len(floor))
    floor_dominant = np.full(len(floor), -1, dtype=np.int64)
    for start in range(0, len(floor), step):
        at = waypoint_costs(floor[start : start + step], spec, params)
        floor_cost[start : start + step] = at.cost
        floor_planning[start : start + step] = at.planning_cost
        if n_instances:
            who = np.argmax(at.responsibilities, axis=1)
            floor_dominant[start : start + step] = np.where(at.cost > 0, who, -1)

    def on_grid(values: np.ndarray, fill: float) -> np.ndarray:
        out = np.full(len(centres), fill, dtype=values.dtype)
        out[inside] = values
        return out.reshape(shape)

    return CostGrid(
        origin,
        resolution,
        on_grid(floor_cost, 0.0),
        on_grid(floor_planning, 0.0),
        inside.reshape(shape),
        on_grid(floor_dominant, -1),
    )
