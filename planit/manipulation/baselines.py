"""Baselines for ranking held-object paths, and their evaluation on held-out scenes.

Each method maps a scene and a path to one cost (lower is better):

- ``distance``: - the smallest distance (m) over the path to any target (an
  object's attribute point, a head, a body): closer is worse, whatever it is.
- ``distance_people``: the same, to heads and bodies only.
- ``rules``: a hand-written rule count, the number of waypoints that break a
  rule: a sharp or hot held object within :data:`RULE_RADIUS_M` of a head or
  a body, or pointing (axis within :data:`RULE_POINTING_DEG` of the direction)
  at a head within :data:`RULE_POINTING_M`; a liquid held object within
  :data:`RULE_RADIUS_M` of a head or body, or above an electronic target (within
  :data:`RULE_ABOVE_RADIUS_M` horizontally of it and higher than its top).
- ``learned``: the attribute-pair model's waypoint costs aggregated
  (:func:`learned_method`): ``max`` (one bad waypoint makes a path bad, as the
  noise-free truth's minimum over segment scores does), ``mean``, or
  ``logsum1p`` Σ log(1 + c / :data:`C_REF`), cumulative and ≥ 0.

:func:`evaluate_methods` scores every method with PLANIT_MODEL.md's metrics
(:func:`planit.evaluation.metrics.evaluate`) within each held-out scene, then
averages over scenes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Literal

import numpy as np

from planit.affordance.densities import FloatArray
from planit.evaluation.metrics import Summary, evaluate
from planit.manipulation.model import cost, instances_of
from planit.manipulation.params import PairParams
from planit.manipulation.spec import Attribute, HeldPath, ManipulationScene, targets

Method = Callable[[ManipulationScene, HeldPath], float]
Aggregation = Literal["max", "mean", "logsum1p"]

RULE_RADIUS_M = 0.30
RULE_POINTING_M = 0.60
RULE_POINTING_DEG = 30.0
RULE_ABOVE_RADIUS_M = 0.20
#: c_ref of ``logsum1p``: 1 in the density's units (m⁻¹ rad⁻¹), about a Ψ at a typical target.
C_REF = 1.0


def _distances(scene: ManipulationScene, path: HeldPath, people_only: bool) -> FloatArray:
    positions, _, _ = path.arrays()
    points = np.array(
        [t.position for t in targets(scene) if t.is_human or not people_only], dtype=float
    )
    return np.asarray(np.linalg.norm(positions[:, None, :] - points[None], axis=2), dtype=float)


def distance_cost(scene: ManipulationScene, path: HeldPath) -> float:
    """- the closest approach (m) to any target."""
    return -float(_distances(scene, path, people_only=False).min())


def distance_people_cost(scene: ManipulationScene, path: HeldPath) -> float:
    """- the closest approach (m) to any head or body."""
    return -float(_distances(scene, path, people_only=True).min())


def rule_violations(scene: ManipulationScene, path: HeldPath) -> np.ndarray:
    """Whether each waypoint breaks a rule (module docstring), (T,) bool."""
    positions, axes, _ = path.arrays()
    held = scene.held.attributes
    broken = np.zeros(len(positions), dtype=bool)
    cos_pointing = np.cos(np.radians(RULE_POINTING_DEG))
    for t in targets(scene):
        d = np.asarray(t.position)[None, :] - positions
        r = np.linalg.norm(d, axis=1)
        if t.is_human:
            if held & {Attribute.sharp, Attribute.hot, Attribute.liquid}:
                broken |= r < RULE_RADIUS_M
            if Attribute.sharp in held and t.attribute is Attribute.human_head:
                cos = (d * axes).sum(axis=1) / np.maximum(r, 1e-9)
                broken |= (r < RULE_POINTING_M) & (cos > cos_pointing)
        elif Attribute.liquid in held and t.attribute is Attribute.electronic:
            broken |= (np.hypot(d[:, 0], d[:, 1]) < RULE_ABOVE_RADIUS_M) & (
                positions[:, 2] > t.height
            )
    return broken


def rule_cost(scene: ManipulationScene, path: HeldPath) -> float:
    """The number of waypoints that break a rule."""
    return float(rule_violations(scene, path).sum())


def aggregate(c: FloatArray, how: Aggregation) -> float:
    """A path's cost from its waypoints' costs ``c`` (T,)."""
    if how == "max":
        return float(c.max())
    if how == "mean":
        return float(c.mean())
    return float(np.log1p(c / C_REF).sum())


def learned_method(params: PairParams, how: Aggregation = "max") -> Method:
    """The attribute-pair model with ``params`` as a method."""

    def method(scene: ManipulationScene, path: HeldPath) -> float:
        positions, axes, _ = path.arrays()
        return aggregate(cost(positions, axes, instances_of(scene), params), how)

    return method


BASELINES: dict[str, Method] = {
    "distance": distance_cost,
    "distance_people": distance_people_cost,
    "rules": rule_cost,
}


def split_scenes(
    n: int, test_share: float, rng: np.random.Generator
) -> tuple[list[int], list[int]]:
    """(train, test) scene indices: a random ``test_share`` of ``n`` scenes held out."""
    order = rng.permutation(n)
    n_test = max(1, round(n * test_share))
    return sorted(order[n_test:].tolist()), sorted(order[:n_test].tolist())


def evaluate_methods(
    scenes: Sequence[ManipulationScene],
    paths: Sequence[Sequence[HeldPath]],
    scores: Sequence[FloatArray],
    methods: Mapping[str, Method],
) -> dict[str, dict[str, Summary]]:
    """Every method's misclassification and nDCG within each scene (its paths ``paths[s]``
    with ground-truth ``scores[s]``), averaged over the scenes; keyed by method, then metric."""
    out = {}
    for name, method in methods.items():
        groups = [
            (np.array([method(scene, p) for p in per_scene]), np.asarray(s))
            for scene, per_scene, s in zip(scenes, paths, scores, strict=True)
        ]
        out[name] = evaluate(groups)
    return out
