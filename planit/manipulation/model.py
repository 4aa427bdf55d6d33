"""A scene's instances of the attribute pairs, and the waypoint cost c(t) over them.

An instance is one held attribute with one target (PLANIT_MODEL.md,
"Manipulation extension"): a knife near a seated person and a laptop has the
instances sharp-human_head, sharp-human_body, sharp-electronic and
sharp-fragile; a hot mug of tea doubles them (hot-… and liquid-…). As in the
navigation mixture, the prior of instance i in scene E is
p(z_i | E) = η_pair(i) / Σ_{j ∈ E} η_pair(j), and the waypoint cost is

    c(t | E) = Σ_i p(z_i | E) Ψ_pair(i)(t),

summed in log space (log-sum-exp over the instances).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import logsumexp

from planit.affordance.densities import FloatArray
from planit.manipulation.densities import log_psi, pair_features
from planit.manipulation.params import (
    HELD_ATTRIBUTES,
    PAIR_INDEX,
    TARGET_ATTRIBUTES,
    IntArray,
    PairParams,
)
from planit.manipulation.spec import Attribute, ManipulationScene, targets


@dataclass(frozen=True)
class Instances:
    """A scene's (held attribute, target) instances: ``pair`` (I,) indices into PAIRS,
    target points ``position`` (I, 3), their tops ``height`` (I,), and ``owner`` ids."""

    pair: IntArray
    position: FloatArray
    height: FloatArray
    owner: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.pair)


def held_attributes(scene: ManipulationScene) -> list[Attribute]:
    """The held object's attributes the model has pairs for, in :data:`HELD_ATTRIBUTES` order."""
    return [a for a in HELD_ATTRIBUTES if a in scene.held.attributes]


def instances_of(scene: ManipulationScene) -> Instances:
    """Every instance of ``scene``: each modelled held attribute with each target."""
    pair, position, height, owner = [], [], [], []
    every = [t for t in targets(scene) if t.attribute in TARGET_ATTRIBUTES]
    for held in held_attributes(scene):
        for t in every:
            pair.append(PAIR_INDEX[(held, t.attribute)])
            position.append(t.position)
            height.append(t.height)
            owner.append(t.owner)
    return Instances(
        np.asarray(pair, dtype=np.int64),
        np.asarray(position, dtype=float).reshape(-1, 3),
        np.asarray(height, dtype=float),
        tuple(owner),
    )


def log_instance_priors(instances: Instances, p: PairParams) -> FloatArray:
    """log p(z_i | E) of one scene's instances, shape (I,)."""
    w = p.eta[instances.pair]
    return np.asarray(np.log(w) - np.log(w.sum()), dtype=float)


def log_terms(
    positions: FloatArray, axes: FloatArray, instances: Instances, p: PairParams
) -> FloatArray:
    """log p(z_i | E) + log Ψ_i(t), poses (N, 3) with axes (N, 3) by instances: (N, I)."""
    r, hbar, x = pair_features(positions, axes, instances.position, instances.height)
    return log_psi(r, hbar, x, instances.pair[None, :], p) + log_instance_priors(instances, p)


def log_cost(
    positions: FloatArray, axes: FloatArray, instances: Instances, p: PairParams
) -> FloatArray:
    """log c(t | E) at poses (N, 3) with axes (N, 3), shape (N,); -inf with no instance."""
    if len(instances) == 0:
        return np.full(len(positions), -np.inf)
    return np.asarray(logsumexp(log_terms(positions, axes, instances, p), axis=1), dtype=float)


def cost(
    positions: FloatArray, axes: FloatArray, instances: Instances, p: PairParams
) -> FloatArray:
    """c(t | E) at poses (N, 3) with axes (N, 3), shape (N,); 0 with no instance."""
    return np.asarray(np.exp(log_cost(positions, axes, instances, p)), dtype=float)
