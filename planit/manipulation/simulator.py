"""The manipulation crowd simulator: true preferences, and annotators who label held-object paths.

Two true preferences, each mapping a scene and a path to a cost per waypoint (T,):

- ``pairs``: the attribute-pair mixture c(t | E) (:mod:`planit.manipulation.model`)
  with :data:`TRUE_PARAMS`, the family that is fitted; learning on it
  measures recovery. The truths (also in docs/manipulation.md): a knife is
  disliked near a head (g 0.10 m, sigma 0.25 m), at face height (Beta mass near
  h̄ = 1: just below the top of the head) and pointing at it (μ = 0, κ = 3),
  a little less near a body; a glass of water (liquid) is disliked close
  to electronics, which over a table means above them, spilling side towards
  them (κ = 1), and near soft things and people; a hot mug near heads and
  bodies. Every other pair is a weak, narrow preference with a small η.
- ``clearance``: a hand-written clearance rule (:func:`clearance_cost`) that the
  family cannot represent exactly; learning on it measures what the model
  misses.

The annotators are :mod:`planit.crowd_sim`'s (thresholds at quantiles of the
pooled waypoint costs, flips, jitter, delay, spammers): a path's waypoints
``[x, y, z, t]`` stand in for the navigation waypoints, whose fourth column is
their time. A video of a path of T waypoints at :data:`RATE_HZ` lasts T / RATE_HZ s.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from planit.affordance.densities import FloatArray
from planit.crowd_sim import (
    GOOD_SHARE,
    Crowd,
    SimulatedAnnotator,
    make_crowd,
    noise_free_scores,
    personal_thresholds,
)
from planit.manipulation.model import cost, instances_of
from planit.manipulation.params import HUMAN_PAIR, N_PAIRS, PAIR_INDEX, PairParams
from planit.manipulation.spec import Attribute, HeldPath, ManipulationScene, targets
from planit.manipulation.trajectories import RATE_HZ
from planit.segments import Segment

A = Attribute

#: (g m, sigma m, alpha, β, μ rad, κ, η) of the pairs with a preference; the rest get :data:`WEAK`.
TRUTHS: dict[
    tuple[Attribute, Attribute], tuple[float, float, float, float, float, float, float]
] = {
    (A.sharp, A.human_head): (0.10, 0.25, 5.0, 1.5, 0.0, 3.0, 3.0),
    (A.sharp, A.human_body): (0.15, 0.25, 3.0, 2.0, 0.0, 2.0, 2.0),
    (A.sharp, A.fragile): (0.05, 0.15, np.nan, np.nan, 0.0, 1.0, 0.4),
    (A.sharp, A.electronic): (0.05, 0.15, np.nan, np.nan, 0.0, 1.0, 0.4),
    (A.liquid, A.electronic): (0.10, 0.20, np.nan, np.nan, 0.0, 1.0, 3.0),
    (A.liquid, A.soft): (0.10, 0.20, np.nan, np.nan, 0.0, 1.0, 1.0),
    (A.liquid, A.human_head): (0.20, 0.30, 3.0, 1.5, 0.0, 1.0, 1.0),
    (A.liquid, A.human_body): (0.20, 0.30, 2.0, 2.0, 0.0, 1.0, 1.0),
    (A.hot, A.human_head): (0.15, 0.30, 4.0, 1.5, 0.0, 1.0, 3.0),
    (A.hot, A.human_body): (0.20, 0.30, 2.0, 2.0, 0.0, 1.0, 2.0),
    (A.hot, A.electronic): (0.10, 0.20, np.nan, np.nan, 0.0, 0.5, 0.5),
    (A.hot, A.fragile): (0.10, 0.20, np.nan, np.nan, 0.0, 0.5, 0.3),
}
#: Every other pair: close (5 cm, sigma 10 cm), hardly oriented, rare.
WEAK = (0.05, 0.10, 2.0, 2.0, np.pi / 2, 0.5, 0.05)


def _true_params() -> PairParams:
    table = np.array([WEAK] * N_PAIRS, dtype=float)
    for pair, values in TRUTHS.items():
        table[PAIR_INDEX[pair]] = values
    table[~HUMAN_PAIR, 2:4] = np.nan
    g, sd, alpha, beta, mu, kappa, eta = table.T
    return PairParams(
        g=g, s2=sd**2, alpha=alpha, beta=beta, mu=mu, kappa=kappa, eta=eta / eta.sum()
    )


TRUE_PARAMS = _true_params()

#: The clearance rule: (held, target) -> (clearance m, weight, extra weight when pointing at it).
CLEARANCE_RULES: dict[tuple[Attribute, Attribute], tuple[float, float, float]] = {
    (A.sharp, A.human_head): (0.45, 3.0, 2.0),
    (A.sharp, A.human_body): (0.35, 2.0, 1.0),
    (A.sharp, A.fragile): (0.15, 0.5, 0.0),
    (A.sharp, A.electronic): (0.15, 0.5, 0.0),
    (A.liquid, A.human_head): (0.35, 1.0, 0.5),
    (A.liquid, A.human_body): (0.30, 1.0, 0.5),
    (A.liquid, A.soft): (0.20, 0.5, 0.0),
    (A.hot, A.human_head): (0.45, 3.0, 0.0),
    (A.hot, A.human_body): (0.35, 2.0, 0.0),
}
#: Liquid above electronics: within this horizontal radius (m) of their top, at most this high.
ABOVE_RADIUS_M = 0.20
ABOVE_HEIGHT_M = 0.60
ABOVE_WEIGHT = 2.0


def pair_cost(scene: ManipulationScene, path: HeldPath) -> FloatArray:
    """The in-family truth: c(t | E) with :data:`TRUE_PARAMS` at the path's waypoints, (T,)."""
    positions, axes, _ = path.arrays()
    return cost(positions, axes, instances_of(scene), TRUE_PARAMS)


def clearance_cost(scene: ManipulationScene, path: HeldPath) -> FloatArray:
    """The out-of-family truth, (T,): per rule, weight · max(0, 1 - r / clearance)² ·
    (1 + pointing weight · max(0, cos θ)), θ the angle between the held axis and the
    direction to the target; plus a liquid held within :data:`ABOVE_RADIUS_M` horizontally
    above an electronic target's top, weighted by how little above it is."""
    positions, axes, _ = path.arrays()
    total = np.zeros(len(positions))
    held = scene.held.attributes
    for t in targets(scene):
        p = np.asarray(t.position)
        d = p[None, :] - positions
        r = np.linalg.norm(d, axis=1)
        cos = (d * axes).sum(axis=1) / np.maximum(r, 1e-9)
        for h in held:
            rule = CLEARANCE_RULES.get((h, t.attribute))
            if rule is not None:
                clear, weight, pointing = rule
                near = np.maximum(0.0, 1.0 - r / clear) ** 2
                total += weight * near * (1.0 + pointing * np.maximum(0.0, cos))
            if h is A.liquid and t.attribute is A.electronic:
                horizontal = np.hypot(d[:, 0], d[:, 1])
                above = positions[:, 2] - t.height
                inside = (horizontal < ABOVE_RADIUS_M) & (above > 0) & (above < ABOVE_HEIGHT_M)
                total += np.where(inside, ABOVE_WEIGHT * (1.0 - above / ABOVE_HEIGHT_M), 0.0)
    return total


#: The share of the pooled waypoints the manipulation crowd calls bad (navigation's is
#: crowd_sim.BAD_SHARE = 0.2). Decision: most of a held-object path is far from anything,
#: and a crowd that calls a fifth of every path bad labels stretches 0.6-0.9 m from a head
#: as bad; docs/manipulation.md gives the numbers at both shares.
MANIPULATION_BAD_SHARE = 0.1

Preference = Callable[[ManipulationScene, HeldPath], FloatArray]
PREFERENCES: dict[str, Preference] = {"pairs": pair_cost, "clearance": clearance_cost}


def timed(path: HeldPath) -> FloatArray:
    """The path as ``[x, y, z, t]`` (T, 4), the form :mod:`planit.crowd_sim` judges."""
    positions, _, times = path.arrays()
    return np.column_stack([positions, times])


@dataclass(frozen=True)
class Labelled:
    """One path of one scene with the segments each annotator marked on it."""

    scene: int
    path: HeldPath
    labels: list[tuple[SimulatedAnnotator, list[Segment]]]


def simulate_labels(
    scenes: Sequence[ManipulationScene],
    paths: Sequence[Sequence[HeldPath]],
    costs: Sequence[Sequence[FloatArray]],
    rng: np.random.Generator,
    *,
    annotators: int = 30,
    labels_per_path: int = 3,
    noise: float = 0.1,
    spammers: float = 0.0,
    bad_share: float = MANIPULATION_BAD_SHARE,
    good_share: float = GOOD_SHARE,
) -> list[Labelled]:
    """Every path of every scene labelled by ``labels_per_path`` annotators of one crowd
    judging the true waypoint ``costs`` (one (T,) array per path); the population calls the
    costliest ``bad_share`` of the pooled waypoints bad, the cheapest ``good_share`` good."""
    people = make_crowd(annotators, noise=noise, spammers=spammers, rng=rng, prefix="manip")
    pooled = [c for per_scene in costs for c in per_scene]
    crowd = Crowd(
        people, personal_thresholds(pooled, people, bad_share=bad_share, good_share=good_share)
    )
    out = []
    for s in range(len(scenes)):
        for path, c in zip(paths[s], costs[s], strict=True):
            n = len(path.times)
            labels = crowd.label(
                timed(path), c, k=labels_per_path, duration_s=n / RATE_HZ, fps=RATE_HZ, rng=rng
            )
            out.append(Labelled(s, path, labels))
    return out


def true_scores(
    costs: Sequence[Sequence[FloatArray]],
    *,
    bad_share: float = MANIPULATION_BAD_SHARE,
    good_share: float = GOOD_SHARE,
) -> list[np.ndarray]:
    """The noise-free score (1, 3 or 5) of every path, per scene, from its true costs
    (:func:`planit.crowd_sim.noise_free_scores` over the pooled paths, at the crowd's shares)."""
    flat = [c for per_scene in costs for c in per_scene]
    scores = noise_free_scores(flat, bad_share=bad_share, good_share=good_share)
    out, i = [], 0
    for per_scene in costs:
        out.append(scores[i : i + len(per_scene)])
        i += len(per_scene)
    return out
