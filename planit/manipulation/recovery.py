"""Recovery judged on predictions: per attribute pair, learned against true Ψ over workspace cells.

For a pair, every scene that has an instance of it contributes its reachable
workspace cells (a 3-D grid of :data:`CELL_M` cells, kept where the
reachability hook says yes), each with every held axis of :data:`FIXED_AXES`
(the six directions ±x, ±y, ±z), against every target of that instance. Over
those (cell, axis, target) rows the learned Ψ_pair and the true Ψ_pair are
compared by Pearson's correlation (and Spearman's: the labels identify Ψ only
up to an increasing transform, docs/learning.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from planit.affordance.densities import FloatArray
from planit.evaluation.recovery import correlation
from planit.manipulation.densities import log_psi, pair_features
from planit.manipulation.model import instances_of
from planit.manipulation.params import N_PAIRS, PairParams
from planit.manipulation.spec import ManipulationScene
from planit.manipulation.trajectories import Reachable, reachable_mask, shoulder_reach

#: Side of the workspace grid's cells, metres.
CELL_M = 0.08
#: The held axes the grid is evaluated with: ±x, ±y, ±z.
FIXED_AXES = np.vstack([np.eye(3), -np.eye(3)])


def workspace_cells(
    scene: ManipulationScene, reachable: Reachable | None = None, cell_m: float = CELL_M
) -> FloatArray:
    """Centres (N, 3) of the workspace grid's cells that are reachable."""
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    ticks = [np.arange(a + cell_m / 2, b, cell_m) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*ticks, indexing="ij"), axis=-1).reshape(-1, 3)
    return np.asarray(grid[reachable_mask(grid, reachable or shoulder_reach(scene.robot))])


def pair_values(
    scenes: Sequence[ManipulationScene],
    params: Sequence[PairParams],
    pair: int,
    *,
    max_scenes: int = 10,
    cell_m: float = CELL_M,
    reachable: Sequence[Reachable] | None = None,
) -> list[FloatArray]:
    """Ψ_pair under each of ``params`` over the (cell, axis, target) rows of the first
    ``max_scenes`` scenes with an instance of ``pair``; one (N,) array per params. Cells
    are kept where the scene's ``reachable[i]`` says (default: the shoulder annulus)."""
    out: list[list[FloatArray]] = [[] for _ in params]
    used = 0
    for i, scene in enumerate(scenes):
        inst = instances_of(scene)
        mine = inst.pair == pair
        if not mine.any():
            continue
        cells = workspace_cells(scene, None if reachable is None else reachable[i], cell_m)
        positions = np.repeat(cells, len(FIXED_AXES), axis=0)
        axes = np.tile(FIXED_AXES, (len(cells), 1))
        r, hbar, x = pair_features(positions, axes, inst.position[mine], inst.height[mine])
        for k, p in enumerate(params):
            out[k].append(np.exp(log_psi(r, hbar, x, np.asarray(pair), p)).ravel())
        used += 1
        if used >= max_scenes:
            break
    return [np.concatenate(v) if v else np.zeros(0) for v in out]


def pair_correlations(
    scenes: Sequence[ManipulationScene],
    learned: PairParams,
    truth: PairParams,
    pair: int,
    reachable: Sequence[Reachable] | None = None,
) -> tuple[float, float, int]:
    """(Pearson, Spearman, number of rows) of learned and true Ψ_pair (module docstring)."""
    a, b = pair_values(scenes, [learned, truth], pair, reachable=reachable)
    return correlation(a, b), correlation(a, b, rank=True), len(a)


def all_pair_correlations(
    scenes: Sequence[ManipulationScene],
    learned: PairParams,
    truth: PairParams,
    reachable: Sequence[Reachable] | None = None,
) -> dict[int, tuple[float, float, int]]:
    """:func:`pair_correlations` of every pair with an instance in ``scenes`` (each scene's
    cells kept where ``reachable[i]`` says; default: the shoulder annulus)."""
    present = {int(i) for s in scenes for i in instances_of(s).pair}
    return {
        a: pair_correlations(scenes, learned, truth, a, reachable)
        for a in range(N_PAIRS)
        if a in present
    }
