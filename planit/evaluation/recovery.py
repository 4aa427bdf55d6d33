"""Recovery judged on predictions: does the learned cost look like the true one where it matters?

Ψ is a product of feature densities, not a density in the plane, so its
parameters are not exactly identifiable from bad-labelled points
(PLANIT_MODEL.md); what a user needs is the cost *map*. Three measures:

- :func:`activity_correlation`: Pearson's correlation of learned and true Ψ_a
  over the cells of the activity's local 2 m x 2 m grid (human at the centre,
  the target on +x) that the robot's centre can reach (:func:`reachable_cells`:
  where the PR2 fits around most of the type's instances in the rooms; the
  seat under a sitting person or the desk before a worker are never reached,
  and no label can say anything about them). The target sits at ``distance``
  (for at-a-distance types, pass the typical human-target distance of the
  rooms: at the heatmaps' 1 m the robot could not pass between the two).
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

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from scipy.stats import rankdata

from planit.affordance.densities import FloatArray
from planit.affordance.features import Instances, grid_features, instances_of
from planit.affordance.model import cost_map, log_psi
from planit.affordance.params import AffordanceParams
from planit.planning.collision import GRID_RESOLUTION_M, CollisionWorld
from planit.planning.robot import INSCRIBED_RADIUS_M
from planit.preferences import Preference
from planit.world.spec import EnvironmentSpec
from planit.world.vocabulary import HUMAN_RADIUS_M

#: Half the side of the activity grid, metres, and its cells per side.
GRID_HALF_M = 1.0
GRID_CELLS = 101
#: Cell size of the room grids, metres.
ROOM_CELL_M = 0.1
#: A local-grid cell is reachable when the robot fits there around this share of the instances.
MIN_REACHABLE_SHARE = 0.5


def correlation(a: FloatArray, b: FloatArray, *, rank: bool = False) -> float:
    """Pearson's correlation of two equally long arrays (Spearman's with ``rank``); NaN when
    either is constant."""
    if len(a) < 2 or np.ptp(a) == 0 or np.ptp(b) == 0:
        return float("nan")
    if rank:
        a, b = rankdata(a), rankdata(b)
    return float(np.corrcoef(a, b)[0, 1])


def local_grid() -> FloatArray:
    """The cells (N, 2) of an activity's local 2 m x 2 m grid, human at the origin, target on +x."""
    ticks = np.linspace(-GRID_HALF_M, GRID_HALF_M, GRID_CELLS)
    xs, ys = np.meshgrid(ticks, ticks)
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def reachable_cells(
    type_index: int, specs: Sequence[EnvironmentSpec], *, min_share: float = MIN_REACHABLE_SHARE
) -> NDArray[np.bool_]:
    """Which cells of the local grid (N,) the robot's centre can reach around this activity.

    Each instance of the type in ``specs`` lays the grid into its room in its
    own frame; a cell counts when the PR2 fits there (clearance of furniture,
    walls and people at least its inscribed radius) around at least
    ``min_share`` of the instances. With no instance, every cell farther from
    the human than a person's radius plus the robot's counts.
    """
    points = local_grid()
    free: list[NDArray[np.bool_]] = []
    for spec in specs:
        instances = instances_of(spec)
        mine = np.flatnonzero(instances.type_index == type_index)
        if not len(mine):
            continue
        world = CollisionWorld.from_spec(spec)
        for i in mine:
            h, o = instances.human[i], instances.target[i]
            axis = o - h
            length = float(np.hypot(*axis))
            if length > 1e-9:
                ex = axis / length
            else:
                ex = np.array([np.cos(instances.facing[i]), np.sin(instances.facing[i])])
            ey = np.array([-ex[1], ex[0]])
            placed = h + points[:, :1] * ex + points[:, 1:] * ey
            free.append(world.clearance_at(placed) >= INSCRIBED_RADIUS_M)
    if not free:
        return np.asarray(
            np.hypot(points[:, 0], points[:, 1]) >= HUMAN_RADIUS_M + INSCRIBED_RADIUS_M
        )
    return np.asarray(np.mean(free, axis=0) >= min_share)


def activity_correlation(
    learned: AffordanceParams,
    truth: AffordanceParams,
    type_index: int,
    distance: float,
    cells: NDArray[np.bool_],
    *,
    rank: bool = False,
) -> float:
    """Correlation of learned and true Ψ_a over the ``cells`` (N,) of the local grid, the
    target at ``distance`` metres."""
    instance = Instances(
        np.array([type_index], dtype=np.int64),
        np.zeros((1, 2)),
        np.array([[distance, 0.0]]),
        np.zeros(1),
    )
    f = grid_features(local_grid()[cells], instance)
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
