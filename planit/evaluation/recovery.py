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
- :func:`room_correlation`: the learned c(t | E) against a preference's true
  cost (:mod:`planit.preferences`) over a room's free cells.

Ranking against the noise-free truth uses :func:`planit.crowd_sim.noise_free_scores`.

Both correlations also come as rank correlations (Spearman's, ``rank=True``).
Preferences reveal only an ordering: annotators who mark the places above a
cost threshold as bad mark the same places under any increasing function of
the cost (Ψ^s with the threshold raised to the power s, say), so no label can
tell κ from sκ, alpha - 1 from s(alpha - 1) or 1/sigma² from s/sigma². The rank
correlation is the same for every such transform: it measures what labels can
identify, and Pearson's measures that and the unidentifiable scale together
(docs/learning.md).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances, grid_features, instances_of
from planit.affordance.model import cost_map, log_psi
from planit.affordance.params import AffordanceParams
from planit.planning.collision import GRID_RESOLUTION_M, CollisionWorld
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.preferences import Preference
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import HUMAN_RADIUS_M, SEATED_HUMAN_RADIUS_M

#: Half the side of the activity grid, metres, and its cells per side.
GRID_HALF_M = 1.0
GRID_CELLS = 101
#: Cell size of the room grids, metres.
ROOM_CELL_M = 0.1


def correlation(a: FloatArray, b: FloatArray, *, rank: bool = False) -> float:
    """Pearson's correlation of two equally long arrays (Spearman's with ``rank``); NaN when
    either is constant."""
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    if rank:
        a, b = rankdata(a), rankdata(b)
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
    rank: bool = False,
) -> float:
    """Correlation of learned and true Ψ_a over the reachable cells of the local grid."""
    points, instance = activity_grid(type_index, distance, seated=seated)
    f = grid_features(points, instance)
    return correlation(np.exp(log_psi(f, learned)), np.exp(log_psi(f, truth)), rank=rank)


def free_cells(spec: EnvironmentSpec, cell_m: float = ROOM_CELL_M) -> FloatArray:
    """Centres (N, 2) of the room's cells where the robot's centre fits (clearance test)."""
    world = CollisionWorld.from_spec(spec)
    rows, cols = np.nonzero(world.clearance >= INSCRIBED_RADIUS_M)
    cells = np.column_stack([cols, rows]) * GRID_RESOLUTION_M + world.origin
    step = max(1, round(cell_m / GRID_RESOLUTION_M))
    keep = (rows % step == 0) & (cols % step == 0)
    return np.asarray(cells[keep], dtype=float)


def room_correlation(
    spec: EnvironmentSpec, learned: AffordanceParams, truth: Preference, *, rank: bool = False
) -> float:
    """Correlation of the learned c(t | E) and the true cost over the room's free cells."""
    points = free_cells(spec)
    return correlation(
        cost_map(points, instances_of(spec, presence=learned.presence), learned),
        truth(points, spec),
        rank=rank,
    )
