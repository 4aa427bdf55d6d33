"""Features of a held-object pose against a target, and log Ψ of an attribute pair.

Ψ_pair(t) = N(r; g, sigma²) · B(h̄; alpha, β) · VM(x; μ, κ)   (target a head or a body)
Ψ_pair(t) = N(r; g, sigma²) · VM(x; μ, κ)                 (target an object's attribute)

with, for a held object at position t (3,) with axis a (3,, unit) and a target
at p (3,) whose top is at height h_obj:

- distance: r = |p - t|, in 3-D;
- normalised height (PLANIT_MODEL.md, "Manipulation extension"), h = t_z the
  held object's height above the floor: h̄ = h / h_obj below the target's top,
  h̄ = (h_max - h) / h_max above it, with :data:`H_MAX_M` = 2 m, the model's
  ceiling (above every workspace: the generator keeps workspaces under it).
  As the note defines it, h̄ jumps at h = h_obj, from 1 just below to
  1 - h_obj / h_max just above: a Beta with its mass near 1 means "just below
  the top of the head", one with mass near 1 - h_obj / h_max "just above it".
  h̄ is clipped into [:data:`HBAR_EPS`, 1 - :data:`HBAR_EPS`] so the Beta stays
  finite at the floor and at h_max;
- orientation (decision, also in docs/manipulation.md): the pair's local frame
  is horizontal, like the navigation frames: e_x the horizontal direction from
  the held object to the target, e_y = e_x turned +90° about z. The held
  axis a, projected on the floor plane and normalised, is the unit 2-vector
  x = (a · e_x, a · e_y): (1, 0) points the knife's tip (a glass's spilling
  side) horizontally at the target, (-1, 0) away, (0, ±1) across. Why not the
  3-D angle θ between a and the direction to the target, as (cos θ, sin θ)?
  Under axes uniform on the sphere θ has density sin θ / 2, so bad-labelled
  waypoints with any axes put a von Mises at θ = π/2 with κ ≈ 3-8 (measured:
  every pair learned μ ≈ 1.1-1.7 there, whatever the truth); the azimuth of a
  uniform axis is uniform on the circle, so the frame adds nothing of its own.
  Where the target is straight above or below (horizontal distance under
  :data:`COINCIDENT_M`) e_x is +x; where the axis is vertical (horizontal part
  under :data:`VERTICAL_AXIS_EPS`) x = (1, 0), as if pointing at the target.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planit.affordance.densities import FloatArray, log_beta, log_gaussian, log_vonmises
from planit.manipulation.params import HUMAN_PAIR, IntArray, PairParams

#: The model's ceiling h_max of the normalised height above a target, metres.
H_MAX_M = 2.0
#: h̄ stays this far inside (0, 1): the Beta density is 0 or infinite at the ends.
HBAR_EPS = 1e-3
#: Below this distance (m) a held object is on its target and has no direction to it.
COINCIDENT_M = 1e-6
#: With ``PairParams.volume``, distances below this (m) count as this: N(r) / (4π r²) stays
#: finite on the target; a held object's centre is never closer to a head than its radius.
SHELL_FLOOR_M = 0.05
#: Below this horizontal length an axis is vertical and has no direction in the floor plane.
VERTICAL_AXIS_EPS = 1e-6


def log_shell(r: ArrayLike) -> FloatArray:
    """log 4π r² (the area of the sphere of radius r), r floored at :data:`SHELL_FLOOR_M`."""
    rr = np.maximum(np.asarray(r, dtype=float), SHELL_FLOOR_M)
    return np.asarray(np.log(4.0 * np.pi) + 2.0 * np.log(rr), dtype=float)


def normalised_height(h: ArrayLike, h_obj: ArrayLike, h_max: float = H_MAX_M) -> FloatArray:
    """h̄ of held-object heights ``h`` against target tops ``h_obj`` (broadcast), clipped."""
    h = np.asarray(h, dtype=float)
    top = np.asarray(h_obj, dtype=float)
    hbar = np.where(h < top, h / top, (h_max - h) / h_max)
    return np.asarray(np.clip(hbar, HBAR_EPS, 1.0 - HBAR_EPS), dtype=float)


def orientation(positions: FloatArray, axes: FloatArray, targets: FloatArray) -> FloatArray:
    """The held axis in each pair's horizontal frame, a unit 2-vector (N, M, 2), for poses
    ``positions`` and ``axes`` (N, 3) against target points ``targets`` (M, 3)."""
    towards = targets[None, :, :2] - positions[:, None, :2]
    d = np.hypot(towards[..., 0], towards[..., 1])
    apart = d > COINCIDENT_M
    ex = np.where(apart, towards[..., 0] / np.where(apart, d, 1.0), 1.0)
    ey = np.where(apart, towards[..., 1] / np.where(apart, d, 1.0), 0.0)
    ax, ay = axes[:, None, 0], axes[:, None, 1]
    along = ax * ex + ay * ey
    across = -ax * ey + ay * ex
    norm = np.hypot(along, across)
    flat = norm > VERTICAL_AXIS_EPS
    safe = np.where(flat, norm, 1.0)
    return np.stack(
        [np.where(flat, along / safe, 1.0), np.where(flat, across / safe, 0.0)], axis=-1
    )


def pair_features(
    positions: FloatArray, axes: FloatArray, targets: FloatArray, heights: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(r (N, M), h̄ (N, M), x (N, M, 2)) of poses (N, 3) + axes (N, 3) against targets (M, 3)
    whose tops are at ``heights`` (M,)."""
    p = np.asarray(positions, dtype=float)
    a = np.asarray(axes, dtype=float)
    tg = np.asarray(targets, dtype=float)
    r = np.linalg.norm(tg[None, :, :] - p[:, None, :], axis=2)
    hbar = normalised_height(p[:, 2:3], np.asarray(heights, dtype=float)[None, :])
    return r, hbar, orientation(p, a, tg)


def log_psi(
    r: FloatArray, hbar: FloatArray, x: FloatArray, pair: IntArray, p: PairParams
) -> FloatArray:
    """log Ψ_pair of features ``r``, ``hbar`` (...,) and ``x`` (..., 2) whose pair indices
    ``pair`` broadcast against ``r``; same shape as ``r``."""
    pair = np.broadcast_to(np.asarray(pair), np.shape(r))
    out = log_gaussian(r, p.g[pair], p.s2[pair]) + log_vonmises(x, p.mu[pair], p.kappa[pair])
    if p.volume:
        out = out - log_shell(r)
    human = HUMAN_PAIR[pair]
    if human.any():
        hb = np.where(human, hbar, 0.5)
        a = np.where(human, p.alpha[pair], 2.0)
        b = np.where(human, p.beta[pair], 2.0)
        out = out + np.where(human, log_beta(hb, a, b), 0.0)
    return np.asarray(out, dtype=float)
