"""Recovery judged on predictions: does the learned cost look like the true one where it matters?

Ψ is a product of feature densities, not a density in the plane, so its
parameters are not exactly identifiable from bad-labelled points
(PLANIT_MODEL.md); what a user needs is the cost *map*. Three measures:

- :func:`activity_correlation`: Pearson's correlation of learned and true Ψ_a
  over the cells of the activity's local 2 m x 2 m grid (human at the centre,
  facing the target on +x) that the robot's centre can reach, i.e. farther
  from the human than the human's radius plus the PR2's inscribed radius. The
  target sits at ``distance`` (for at-a-distance types, pass the typical
  human-target distance of the rooms: at the heatmaps' 1 m the robot could
  not pass between the two at all).
- :func:`room_correlation`: the same for c(t | E) over a room's free cells.
- :func:`noise_free_scores`: each trajectory's score from the true cost with
  the crowd's thresholds and no annotator noise, to rank against.

Both correlations also come in log space (``log=True``, over the cells where
both costs are positive). Preferences reveal only an ordering: annotators who
mark the places above a cost threshold as bad mark the same places under
Ψ^s for every s > 0 (with the threshold raised to the same power), so no label
can tell κ from sκ, alpha - 1 from s(alpha - 1) or 1/sigma² from s/sigma². log Ψ is linear in
those natural parameters, so its correlation is the same for every such s: it
measures what labels can identify, and the plain correlation measures that and
the temperature s together (docs/learning.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances, grid_features, instances_of
from planit.affordance.model import cost_map, log_psi
from planit.affordance.params import AffordanceParams
from planit.planning.collision import GRID_RESOLUTION_M, CollisionWorld
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import HUMAN_RADIUS_M, SEATED_HUMAN_RADIUS_M

#: Half the side of the activity grid, metres, and its cells per side.
GRID_HALF_M = 1.0
GRID_CELLS = 101
#: Cell size of the room grids, metres.
ROOM_CELL_M = 0.1


def pearson(a: FloatArray, b: FloatArray, *, log: bool = False) -> float:
    """Pearson's correlation of two equally long arrays of costs (of their logs where both
    are positive, with ``log``); NaN when either is constant."""
    if log:
        both = (a > 0) & (b > 0)
        a, b = np.log(a[both]), np.log(b[both])
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def activity_grid(
    type_index: int, distance: float, *, seated: bool
) -> tuple[FloatArray, Instances]:
    """The reachable cells (N, 2) of one activity's local grid, and that activity alone."""
    ticks = np.linspace(-GRID_HALF_M, GRID_HALF_M, GRID_CELLS)
    xs, ys = np.meshgrid(ticks, ticks)
    points = np.stack([xs.ravel(), ys.ravel()], axis=1)
    body = SEATED_HUMAN_RADIUS_M if seated else HUMAN_RADIUS_M
    reachable = np.hypot(points[:, 0], points[:, 1]) >= body + INSCRIBED_RADIUS_M
    instance = Instances(
        np.array([type_index], dtype=np.int64),
        np.zeros((1, 2)),
        np.array([[distance, 0.0]]),
        np.zeros(1),
    )
    return points[reachable], instance


def activity_correlation(
    learned: AffordanceParams,
    truth: AffordanceParams,
    type_index: int,
    distance: float,
    *,
    seated: bool = False,
    log: bool = False,
) -> float:
    """Correlation of learned and true Ψ_a over the reachable cells of the local grid."""
    points, instance = activity_grid(type_index, distance, seated=seated)
    f = grid_features(points, instance)
    return pearson(np.exp(log_psi(f, learned)), np.exp(log_psi(f, truth)), log=log)


def free_cells(spec: EnvironmentSpec, cell_m: float = ROOM_CELL_M) -> FloatArray:
    """Centres (N, 2) of the room's cells where the robot's centre fits (clearance test)."""
    world = CollisionWorld.from_spec(spec)
    rows, cols = np.nonzero(world.clearance >= INSCRIBED_RADIUS_M)
    cells = np.column_stack([cols, rows]) * GRID_RESOLUTION_M + world.origin
    step = max(1, round(cell_m / GRID_RESOLUTION_M))
    keep = (rows % step == 0) & (cols % step == 0)
    return np.asarray(cells[keep], dtype=float)


def room_correlation(
    spec: EnvironmentSpec, learned: AffordanceParams, truth: AffordanceParams, *, log: bool = False
) -> float:
    """Correlation of learned and true c(t | E) over the room's free cells."""
    points = free_cells(spec)
    instances = instances_of(spec)
    return pearson(
        cost_map(points, instances, learned), cost_map(points, instances, truth), log=log
    )


def noise_free_scores(
    costs: Sequence[FloatArray], *, bad_above: float, good_below: float
) -> FloatArray:
    """Scores (N,) of trajectories whose true waypoint costs are ``costs``: the worst level.

    A waypoint is bad (1) above ``bad_above``, good (5) below ``good_below``,
    neutral (3) between, as a noise-free annotator with the crowd's thresholds
    would mark it; a trajectory scores its worst waypoint.
    """
    scores = []
    for c in costs:
        levels = np.where(c >= bad_above, 1.0, np.where(c <= good_below, 5.0, 3.0))
        scores.append(float(levels.min()))
    return np.asarray(scores, dtype=float)
