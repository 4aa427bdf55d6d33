"""One simulated study end to end: scenes, paths, a crowd's labels, the bad waypoints, EM.

What the recovery benchmark and the heat-cloud picture share
(benchmarks/recovery_manipulation.py, docs/manipulation.md).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

from planit.affordance.densities import FloatArray
from planit.manipulation.background import (
    BackgroundKind,
    log_coverage_density,
    log_uniform_density,
    pose_coverage_weights,
)
from planit.manipulation.em import (
    EMConfig,
    FitResult,
    TrainingSet,
    fit,
    segment_poses,
    training_set,
)
from planit.manipulation.exposure import Exposure, exposure_of
from planit.manipulation.exposure import fit as exposure_fit
from planit.manipulation.generator import generate_scenes
from planit.manipulation.model import instances_of
from planit.manipulation.params import IntArray
from planit.manipulation.simulator import (
    MANIPULATION_BAD_SHARE,
    PREFERENCES,
    Labelled,
    simulate_labels,
    true_scores,
)
from planit.manipulation.spec import HeldPath, ManipulationScene
from planit.manipulation.trajectories import Reachable, sample_paths, shoulder_reach

#: Where the sampler's ``reachable`` hook comes from: the shoulder annulus (cheap, the
#: default, trajectories.shoulder_reach) or pybullet inverse kinematics on the PR2 arm
#: through reach.py's lattice (docs/manipulation.md gives what each costs).
ReachKind = Literal["shoulder", "ik"]
#: Spacing of the inverse-kinematics lattice, m: about a tenth of a waypoint step's scale,
#: and filling it for every scene of a study is about 6 300 IK calls (25 s on a free core).
IK_GRID_STEP_M = 0.05


def reach_hook(kind: ReachKind) -> Callable[[ManipulationScene], Reachable]:
    """A scene's reachability hook of the named kind."""
    if kind == "shoulder":
        return lambda scene: shoulder_reach(scene.robot)
    from planit.manipulation.reach import reachability_for  # pybullet: only when asked for

    return lambda scene: reachability_for(scene, grid_step_m=IK_GRID_STEP_M)


@dataclass(frozen=True)
class Study:
    scenes: list[ManipulationScene]
    paths: list[list[HeldPath]]
    #: True waypoint costs, per scene per path, (T,).
    costs: list[list[FloatArray]]
    labelled: list[Labelled]
    #: Noise-free scores per scene, (paths,).
    scores: list[np.ndarray]
    #: Each scene's reachability hook, the one its paths were drawn with.
    reachable: list[Reachable]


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
    reach: ReachKind = "shoulder",
) -> Study:
    """Scenes (held kinds in turn), diverse paths drawn reachable by ``reach``'s hook, true
    costs, labels and noise-free scores."""
    scenes = generate_scenes(rng, n_scenes)
    hook = reach_hook(reach)
    reachable = [hook(s) for s in scenes]
    paths = [
        sample_paths(rng, s, paths_per_scene, r) for s, r in zip(scenes, reachable, strict=True)
    ]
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
    scores = true_scores(costs, bad_share=bad_share)
    return Study(scenes, paths, costs, labelled, scores, reachable)


def bad_waypoints(study: Study, scenes: Sequence[int]) -> tuple[FloatArray, FloatArray, IntArray]:
    """Positions, axes (W, 3) and scenes (W,) of the waypoints of the bad segments of the
    paths of ``scenes`` (indices), k = WAYPOINTS_PER_SEGMENT per segment."""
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
    return (
        np.concatenate(positions) if positions else np.zeros((0, 3)),
        np.concatenate(axes) if axes else np.zeros((0, 3)),
        np.asarray(scene_of, dtype=np.int64),
    )


def _log_coverage(
    study: Study, positions: FloatArray, axes: FloatArray, scene_of: IntArray
) -> tuple[FloatArray, FloatArray]:
    """The log coverage density (per m³ per radian) of each waypoint's scene at it, from the
    scene's labelled paths, and the scene's number of labelled waypoints; (W,) each."""
    log_cov, n_labelled = np.empty(len(scene_of)), np.empty(len(scene_of))
    for s in np.unique(scene_of):
        here = np.flatnonzero(scene_of == s)
        paths = [item.path.arrays() for item in study.labelled if item.scene == s]
        sample_p = np.concatenate([p for p, _, _ in paths])
        sample_a = np.concatenate([a for _, a, _ in paths])
        log_cov[here] = log_coverage_density(positions[here], axes[here], sample_p, sample_a)
        n_labelled[here] = len(sample_p)
    return log_cov, n_labelled


def log_background_density(
    study: Study,
    kind: BackgroundKind,
    positions: FloatArray,
    axes: FloatArray,
    scene_of: IntArray,
) -> FloatArray:
    """log b_E(t) of the background ``kind`` (:mod:`planit.manipulation.background`) at each
    waypoint (W,) of scenes ``scene_of``: ``coverage`` from the scene's labelled paths,
    ``uniform`` and ``rate`` over its reachable workspace (its paths' reachability hook)."""
    if kind == "coverage":
        return _log_coverage(study, positions, axes, scene_of)[0]
    out = np.empty(len(scene_of))
    for s in np.unique(scene_of):
        out[scene_of == s] = log_uniform_density(study.scenes[s], study.reachable[s])
    return out


def bad_training_set(
    study: Study, scenes: Sequence[int], background: BackgroundKind | None = None
) -> TrainingSet:
    """The training rows of the bad segments of the paths of ``scenes`` (indices); with
    ``background`` each waypoint's log density under that background component, and for
    ``rate`` each waypoint's weight 1 / its coverage (background.pose_coverage_weights)."""
    positions, axes, scene_of = bad_waypoints(study, scenes)
    log_b = (
        None
        if background is None
        else log_background_density(study, background, positions, axes, scene_of)
    )
    weight = None
    if background == "rate":
        weight = pose_coverage_weights(*_log_coverage(study, positions, axes, scene_of))
    instances = [instances_of(s) for s in study.scenes]
    return training_set(instances, positions, axes, scene_of, log_b, weight)


def coverage_training_set(study: Study, scenes: Sequence[int]) -> TrainingSet:
    """The rows of every waypoint of every labelled path of ``scenes``, bad or not: where the
    paths went (:mod:`planit.manipulation.coverage`)."""
    keep = set(scenes)
    positions, axes, scene_of = [], [], []
    for item in study.labelled:
        if item.scene in keep:
            p, a, _ = item.path.arrays()
            positions.append(p)
            axes.append(a)
            scene_of += [item.scene] * len(p)
    return training_set([instances_of(s) for s in study.scenes], np.concatenate(positions),
                        np.concatenate(axes), scene_of)  # fmt: skip


def study_exposure(study: Study, scenes: Sequence[int]) -> Exposure:
    """Every waypoint of every labelled path of ``scenes``, each weighted by its path's number
    of labels: where the crowd saw the held object go (:mod:`planit.manipulation.exposure`)."""
    keep = set(scenes)
    positions: list[list[FloatArray]] = [[] for _ in study.scenes]
    axes: list[list[FloatArray]] = [[] for _ in study.scenes]
    weights: list[list[FloatArray]] = [[] for _ in study.scenes]
    for item in study.labelled:
        if item.scene in keep and item.labels:
            p, a, _ = item.path.arrays()
            positions[item.scene].append(p)
            axes[item.scene].append(a)
            weights[item.scene].append(np.full(len(p), float(len(item.labels))))

    def joined(parts: list[FloatArray], shape: tuple[int, ...]) -> FloatArray:
        return np.concatenate(parts) if parts else np.zeros(shape)

    return exposure_of(
        [instances_of(s) for s in study.scenes],
        [joined(p, (0, 3)) for p in positions],
        [joined(a, (0, 3)) for a in axes],
        [joined(w, (0,)) for w in weights],
    )


def fit_study(
    study: Study,
    scenes: Sequence[int],
    rng: np.random.Generator,
    config: EMConfig,
    *,
    coverage: bool = False,
    background: BackgroundKind | None = None,
    exposure: bool = False,
) -> tuple[TrainingSet, FitResult]:
    """EM on the bad waypoints of ``scenes``; with ``coverage`` each bad row weighted by
    1 / the coverage density of its pair (:func:`planit.manipulation.coverage.coverage_weights`,
    off by default: docs/manipulation.md has both measured); with ``background`` a background
    component of that density (:mod:`planit.manipulation.background`, off by default). The two
    are not combined, nor is a background with the note's distance term (``config.volume``
    off: Ψ is then no density in space, b_E is), ValueError: background.py's docstring says
    why. With ``exposure`` the note's fit is refitted by the exposure-normalised EM
    (:mod:`planit.manipulation.exposure`), with neither weights nor a background."""
    if exposure and (coverage or background is not None):
        raise ValueError("the exposure refit takes neither coverage weights nor a background")
    if coverage and background is not None:
        raise ValueError("the coverage weights and a background component are not combined")
    if background is not None and not config.volume:
        raise ValueError(
            "a background component needs the volume term (EMConfig.volume): b_E is a density "
            "in space, which the note's distance term is not"
        )
    data = bad_training_set(study, scenes, background)
    if coverage:
        from planit.manipulation.coverage import coverage_weights

        weights = coverage_weights(data, coverage_training_set(study, scenes))
        data = replace(data, weight=weights)
    result = fit(data, rng, config)
    if exposure:
        result = exposure_fit(data, study_exposure(study, scenes), result.params, config)
    return data, result
