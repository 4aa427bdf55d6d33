"""The manipulation model in the learn job: its data, its fit, its place in a model version.

The learn job (:func:`app.services.learning.prepare`) fits the navigation
model and, when manipulation paths have bad-labelled segments, the
attribute-pair model of :mod:`planit.manipulation.em` on them too, in the same
version: its parameters sit in the version's ``parameters`` under
``"manipulation"`` (:func:`document`), beside the navigation ones, which
readers of those ignore. The fit is the benchmarks' (docs/manipulation.md):
``learn_waypoints_per_segment`` waypoints per bad segment, the volume term on,
MAP priors of strength :data:`PRIOR_STRENGTH` pseudo-waypoints per pair.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np
from sqlalchemy import select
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


def snapshot(session: Session, k: int, learnable: list[Any]) -> ManipulationData | None:
    """The bad segments of manipulation paths as EM's training rows (up to ``k`` waypoints a
    segment), under the learn job's ``learnable`` filter; None when there are none."""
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
    return ManipulationData(data, len({row.id for row in rows}))


def document(data: ManipulationData, seed: int) -> dict[str, Any]:
    """Fit the pair model on ``data``; what a version keeps under :data:`KEY`."""
    config = EMConfig(prior=Prior(PRIOR_STRENGTH))
    with warnings.catch_warnings():
        # Not converging is recorded in the document ("converged"), as for navigation.
        warnings.simplefilter("ignore", ConvergenceWarning)
        result = fit(data.training, np.random.default_rng(seed), config)
    return {
        "volume": result.params.volume,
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
