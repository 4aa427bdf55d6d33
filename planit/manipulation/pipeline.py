"""One simulated study end to end: scenes, paths, a crowd's labels, the bad waypoints, EM.

What the recovery benchmark and the heat-cloud picture share
(benchmarks/recovery_manipulation.py, docs/manipulation.md).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planit.affordance.densities import FloatArray
from planit.manipulation.em import (
    EMConfig,
    FitResult,
    TrainingSet,
    fit,
    segment_poses,
    training_set,
)
from planit.manipulation.generator import generate_scenes
from planit.manipulation.model import instances_of
from planit.manipulation.simulator import (
    MANIPULATION_BAD_SHARE,
    PREFERENCES,
    Labelled,
    simulate_labels,
    true_scores,
)
from planit.manipulation.spec import HeldPath, ManipulationScene
from planit.manipulation.trajectories import sample_paths


@dataclass(frozen=True)
class Study:
    scenes: list[ManipulationScene]
    paths: list[list[HeldPath]]
    #: True waypoint costs, per scene per path, (T,).
    costs: list[list[FloatArray]]
    labelled: list[Labelled]
    #: Noise-free scores per scene, (paths,).
    scores: list[np.ndarray]


def simulate_study(
    rng: np.random.Generator,
    *,
    n_scenes: int,
    paths_per_scene: int,
    preference: str = "pairs",
    annotators: int = 30,
    labels_per_path: int = 3,
    noise: float = 0.1,
    bad_share: float = MANIPULATION_BAD_SHARE,
) -> Study:
    """Scenes (held kinds in turn), diverse paths, true costs, labels and noise-free scores."""
    scenes = generate_scenes(rng, n_scenes)
    paths = [sample_paths(rng, s, paths_per_scene) for s in scenes]
    truth = PREFERENCES[preference]
    costs = [[truth(s, p) for p in per] for s, per in zip(scenes, paths, strict=True)]
    labelled = simulate_labels(
        scenes,
        paths,
        costs,
        rng,
        annotators=annotators,
        labels_per_path=labels_per_path,
        noise=noise,
        bad_share=bad_share,
    )
    return Study(scenes, paths, costs, labelled, true_scores(costs, bad_share=bad_share))


def bad_training_set(study: Study, scenes: Sequence[int]) -> TrainingSet:
    """The training rows of the bad segments of the paths of ``scenes`` (indices)."""
    keep = set(scenes)
    positions, axes, scene_of = [], [], []
    for item in study.labelled:
        if item.scene not in keep:
            continue
        for _, segments in item.labels:
            for seg in segments:
                if seg.label == "bad":
                    p, a = segment_poses(item.path, seg.start_s, seg.end_s)
                    positions.append(p)
                    axes.append(a)
                    scene_of += [item.scene] * len(p)
    instances = [instances_of(s) for s in study.scenes]
    return training_set(
        instances,
        np.concatenate(positions) if positions else np.zeros((0, 3)),
        np.concatenate(axes) if axes else np.zeros((0, 3)),
        scene_of,
    )


def fit_study(
    study: Study, scenes: Sequence[int], rng: np.random.Generator, config: EMConfig
) -> tuple[TrainingSet, FitResult]:
    """EM on the bad waypoints of ``scenes``."""
    data = bad_training_set(study, scenes)
    return data, fit(data, rng, config)
