"""The manipulation model in the learn job: its data, its fit, its place in a model version.

The learn job (:func:`app.services.learning.prepare`) fits the navigation
model and, when manipulation paths have bad-labelled segments, the
attribute-pair model of :mod:`planit.manipulation.em` on them too, in the same
version: its parameters sit in the version's ``parameters`` under
``"manipulation"`` (:func:`document`), beside the navigation ones, which
readers of those ignore. The fit is the benchmarks' (docs/manipulation.md):
``learn_waypoints_per_segment`` waypoints per bad segment, the volume term on,
MAP priors of strength :data:`PRIOR_STRENGTH` pseudo-waypoints per pair; then,
with ``learn_exposure`` (as for navigation), the exposure-normalised refit of
:mod:`planit.manipulation.exposure` over every waypoint of the labelled paths of
the scenes with bad labels, each counted once per learnable label.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import (
    Annotator,
    Environment,
    EnvironmentCategory,
    LabelSegment,
    LabelSubmission,
    SegmentLabel,
    Trajectory,
)
from app.services import manipulation
from planit.manipulation import exposure
from planit.manipulation.em import (
    ConvergenceWarning,
    EMConfig,
    NothingToLearn,
    Prior,
    TrainingSet,
    fit,
    segment_poses,
    training_set,
)
from planit.manipulation.model import instances_of
from planit.manipulation.params import PairParams, params_from_json, params_to_json
from planit.manipulation.spec import ManipulationScene

#: Where a version's parameters keep the manipulation model.
KEY = "manipulation"
#: MAP prior strength, pseudo-waypoints per pair (the benchmarks' value).
PRIOR_STRENGTH = 5.0


@dataclass(frozen=True)
class ManipulationData:
    training: TrainingSet
    n_labels: int
    #: Where the crowd saw the held object go, for the exposure refit; None: no refit.
    seen: exposure.Exposure | None = None
    #: The training set's scenes, in its order.
    scene_ids: tuple[str, ...] = ()


def snapshot(
    session: Session, k: int, learnable: list[Any], *, with_exposure: bool = False
) -> ManipulationData | None:
    """The bad segments of manipulation paths as EM's training rows (up to ``k`` waypoints a
    segment), under the learn job's ``learnable`` filter; None when there are none. With
    ``with_exposure``, also every waypoint of those scenes' labelled paths
    (:func:`labelled_poses`)."""
    rows = session.execute(
        select(
            LabelSubmission.id,
            Trajectory.waypoints,
            LabelSegment.start_s,
            LabelSegment.end_s,
            Environment.id.label("scene_id"),
            Environment.spec,
        )
        .join(LabelSegment, LabelSegment.submission_id == LabelSubmission.id)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .join(Trajectory, Trajectory.id == LabelSubmission.trajectory_id)
        .join(Environment, Environment.id == Trajectory.environment_id)
        .where(
            *learnable,
            LabelSegment.label == SegmentLabel.bad,
            Environment.category == EnvironmentCategory.manipulation,
        )
    ).all()
    if not rows:
        return None
    scene_index: dict[str, int] = {}
    scenes: list[ManipulationScene] = []
    positions, axes, scene_of = [], [], []
    for row in rows:
        if row.scene_id not in scene_index:
            scene_index[row.scene_id] = len(scenes)
            scenes.append(ManipulationScene.model_validate(row.spec))
        p, a = segment_poses(manipulation.held_path(row.waypoints), row.start_s, row.end_s, k)
        positions.append(p)
        axes.append(a)
        scene_of += [scene_index[row.scene_id]] * len(p)
    try:
        data = training_set(
            [instances_of(s) for s in scenes],
            np.concatenate(positions),
            np.concatenate(axes),
            scene_of,
        )
    except NothingToLearn:  # every bad segment too short to hold a waypoint
        return None
    seen = labelled_poses(session, list(scene_index), scenes, learnable) if with_exposure else None
    return ManipulationData(data, len({row.id for row in rows}), seen, tuple(scene_index))


def labelled_poses(
    session: Session,
    scene_ids: list[str],
    scenes: list[ManipulationScene],
    learnable: list[Any],
) -> exposure.Exposure:
    """Every held pose of the scenes' paths that learnable labels saw, each weighted by how
    many did: the exposure of :mod:`planit.manipulation.exposure`, scenes in ``scene_ids``'
    order (the training set's)."""
    counted = (
        select(LabelSubmission.trajectory_id, func.count().label("n"))
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .join(Trajectory, Trajectory.id == LabelSubmission.trajectory_id)
        .where(*learnable, Trajectory.environment_id.in_(scene_ids))
        .group_by(LabelSubmission.trajectory_id)
        .subquery()
    )
    paths = session.execute(
        select(Trajectory.environment_id, Trajectory.waypoints, counted.c.n)
        .join(counted, counted.c.trajectory_id == Trajectory.id)
        .order_by(Trajectory.id)
    )
    index = {scene_id: i for i, scene_id in enumerate(scene_ids)}
    parts: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = [[] for _ in scene_ids]
    for scene_id, waypoints, n in paths:
        positions, axes, _ = manipulation.held_path(waypoints).arrays()
        weight = np.full(len(positions), float(n))
        parts[index[scene_id]].append((positions, axes, weight))

    def joined(s: int, j: int, width: int) -> np.ndarray:
        got = [part[j] for part in parts[s]]
        return np.concatenate(got) if got else np.zeros((0, width) if width else 0)

    return exposure.exposure_of(
        [instances_of(s) for s in scenes],
        [joined(s, 0, 3) for s in range(len(scenes))],
        [joined(s, 1, 3) for s in range(len(scenes))],
        [joined(s, 2, 0) for s in range(len(scenes))],
    )


def document(data: ManipulationData, seed: int) -> dict[str, Any]:
    """Fit the pair model on ``data``; what a version keeps under :data:`KEY`."""
    config = EMConfig(prior=Prior(PRIOR_STRENGTH))
    with warnings.catch_warnings():
        # Not converging is recorded in the document ("converged"), as for navigation.
        warnings.simplefilter("ignore", ConvergenceWarning)
        result = fit(data.training, np.random.default_rng(seed), config)
        if data.seen is not None:
            result = exposure.fit(data.training, data.seen, result.params, config)
    return {
        "volume": result.params.volume,
        "exposure_normalised": data.seen is not None,
        "pairs": params_to_json(result.params),
        "n_iter": result.n_iter,
        "converged": result.converged,
        "n_waypoints": result.n_waypoints,
        "n_labels": data.n_labels,
        "log_likelihood_trace": result.trace,
    }


def version_pair_params(parameters: dict[str, Any]) -> PairParams | None:
    """The manipulation model of a version's ``parameters``; None when it has none.
    ValueError when the document is there but unreadable."""
    doc = parameters.get(KEY)
    if doc is None:
        return None
    if not isinstance(doc, dict) or not isinstance(doc.get("pairs"), dict):
        raise ValueError(f"{KEY}: expected an object with 'pairs'")
    return params_from_json(doc["pairs"], volume=bool(doc.get("volume", False)))
