"""The background component's density b_E(t): where a bad waypoint lies when no pair explains it.

EM's background (:mod:`planit.manipulation.em`, ``TrainingSet.log_background``,
switchable, off by default) gives a bad waypoint of scene E the density

    p(t | E) = π₀ b_E(t) + (1 - π₀) c(t | E),

b_E fixed before EM. It competes with the pairs' Ψ, which with the volume term
(``EMConfig.volume``, on by default) is a density of held-object poses: per m³
of position and per radian of the held axis's azimuth (the pair's frame only
turns the azimuth; a uniform azimuth is 1 / 2π in any frame). So b_E is a
density in the same units. Two, chosen from two readings of the crowd's noise
(docs/manipulation.md, "A background component"):

- ``"coverage"``: the density of *where the paths went*, the scene's labelled
  waypoints (every waypoint of every labelled path of E, each path once): a
  flipped label, or the waypoints of a bad segment smeared in time away from
  what made it bad, are labelled waypoints picked with no regard to any pair.
  A kernel density estimate over position (a product of Gaussians, per m³)
  and the axis's azimuth in the world frame (a von Mises kernel, per radian,
  κ = 1 / h², h the bandwidth of the unit vector's two components), bandwidths
  by Scott's rule per column as in :mod:`planit.manipulation.coverage`
  (:func:`~planit.manipulation.coverage.scott_bandwidths`: d = 4, the two
  azimuth columns sharing one), per scene. The sample includes the bad
  waypoints themselves (they are labelled waypoints).
- ``"uniform"``: uniform over the scene's reachable workspace and the azimuth,
  b_E = 1 / (V_E · 2π), V_E the reachable volume (the workspace box's
  :data:`VOLUME_CELL_M` cells whose centres the scene's reachability hook
  accepts): the note's own "uniform background over the room" (PLANIT_MODEL.md),
  noise that falls anywhere the robot could hold the object.

- ``"rate"``: the uniform background, and each bad waypoint weighted by
  1 / (n_E · the ``"coverage"`` density at it), n_E the scene's number of
  labelled waypoints (:func:`pose_coverage_weights`), scaled to mean 1 over the
  bad waypoints. The bad waypoints of E lie like cov_E(t) · λ(t), λ the rate at
  which a labelled waypoint is called bad; weighted, like λ itself over the pose
  space, which is the mixture's reading if λ is a flat rate (the uniform
  background) plus the pairs' Ψ (densities in space: the volume term stays on).
  The weight is one per waypoint, common to its rows and to the background, so
  the E-step is unchanged and the weighted M-step is a (generalised: κ and the
  Beta are safeguarded approximate updates) EM step of the weighted
  log-likelihood. EM's trace, its stopping rule and the choice among restarts
  stay the *unweighted* log posterior (:mod:`planit.manipulation.em`), which
  such a step need not raise.

``"coverage"`` and ``"uniform"`` are not combined with the per-pair coverage weights
(:mod:`planit.manipulation.coverage`): those differ between a waypoint's rows, and a
background row has none.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from scipy.special import i0e

from planit.affordance.densities import LOG_2PI, FloatArray
from planit.manipulation.coverage import log_kde, scott_bandwidths
from planit.manipulation.densities import VERTICAL_AXIS_EPS
from planit.manipulation.spec import ManipulationScene
from planit.manipulation.trajectories import Reachable, reachable_mask

BackgroundKind = Literal["coverage", "uniform", "rate"]
BACKGROUNDS: tuple[BackgroundKind, ...] = ("coverage", "uniform", "rate")
#: Cells (m) of the reachable-volume count of the uniform background: the IK lattice's step
#: (pipeline.IK_GRID_STEP_M), so the count resolves what the reachability hook resolves.
VOLUME_CELL_M = 0.05


def azimuth_vectors(axes: FloatArray) -> FloatArray:
    """The held axes' horizontal parts normalised, unit 2-vectors (N, 2) in the world frame;
    a vertical axis (horizontal part under VERTICAL_AXIS_EPS) counts as (1, 0), as
    :func:`planit.manipulation.densities.orientation` does."""
    a = np.asarray(axes, dtype=float).reshape(-1, 3)
    norm = np.hypot(a[:, 0], a[:, 1])
    flat = norm > VERTICAL_AXIS_EPS
    safe = np.where(flat, norm, 1.0)
    return np.stack([np.where(flat, a[:, 0] / safe, 1.0), np.where(flat, a[:, 1] / safe, 0.0)], 1)


def pose_columns(positions: FloatArray, axes: FloatArray) -> FloatArray:
    """x, y, z, and the azimuth's unit vector (2): (N, 5)."""
    return np.column_stack(
        [np.asarray(positions, dtype=float).reshape(-1, 3), azimuth_vectors(axes)]
    )


def log_coverage_density(
    positions: FloatArray, axes: FloatArray, sample_positions: FloatArray, sample_axes: FloatArray
) -> FloatArray:
    """log of the kernel density (per m³ per radian) of the poses ``sample_*`` at the poses
    ``positions``, ``axes`` (module docstring, ``"coverage"``), (N,)."""
    sample = pose_columns(sample_positions, sample_axes)
    bandwidth = scott_bandwidths(sample)
    # log_kde is a density over the five columns; on the unit circle the Gaussian kernel of
    # the two azimuth columns, exp(-|u - u_j|² / 2h²) = exp(κ (cos - 1)) with κ = 1 / h², is
    # normalised by 2π I₀(κ) e^-κ = 2π i0e(κ) rather than by 2π h².
    h = float(bandwidth[-1])
    circle = 2.0 * math.log(h) - math.log(float(i0e(1.0 / h**2)))
    return np.asarray(
        log_kde(pose_columns(positions, axes), sample, bandwidth) + circle, dtype=float
    )


def reachable_volume(
    scene: ManipulationScene, reachable: Reachable, cell_m: float = VOLUME_CELL_M
) -> float:
    """The reachable part of the scene's workspace box, m³ (module docstring, ``"uniform"``)."""
    lo, hi = (np.asarray(c, dtype=float) for c in scene.workspace)
    ticks = [np.arange(a + cell_m / 2, b, cell_m) for a, b in zip(lo, hi, strict=True)]
    grid = np.stack(np.meshgrid(*ticks, indexing="ij"), axis=-1).reshape(-1, 3)
    n = int(reachable_mask(grid, reachable).sum())
    if n == 0:
        raise ValueError(f"scene {scene.id}: no reachable cell in the workspace")
    return n * cell_m**3


def log_uniform_density(
    scene: ManipulationScene, reachable: Reachable, cell_m: float = VOLUME_CELL_M
) -> float:
    """log 1 / (V_E · 2π), V_E the reachable volume (module docstring, ``"uniform"``)."""
    return -(math.log(reachable_volume(scene, reachable, cell_m)) + LOG_2PI)


def pose_coverage_weights(log_coverage: FloatArray, n_labelled: FloatArray) -> FloatArray:
    """Weights (W,) 1 / (n_E · cov_E(t)) of waypoints whose log coverage density is
    ``log_coverage`` (W,) in scenes of ``n_labelled`` (W,) labelled waypoints, scaled to
    mean 1 (module docstring, ``"rate"``)."""
    log_w = -(np.log(np.asarray(n_labelled, dtype=float)) + np.asarray(log_coverage, dtype=float))
    w = np.exp(log_w - log_w.max())
    return np.asarray(w / w.mean(), dtype=float)
