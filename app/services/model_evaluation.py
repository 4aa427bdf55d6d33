"""Scoring one stored model version on the labelled trajectories in the database.

The ``evaluate_model`` job (worker/handlers.py) runs :func:`evaluate_version`:
the version's learned cost ranks the trajectories of each room, and the
project's metrics (:func:`planit.evaluation.metrics.evaluate`: misclassification
rate and nDCG@1, 3, 5 and the full list, per room and averaged over rooms) say
how well that ranking matches people's scores, per room category and per
trajectory-cost aggregation (:data:`planit.evaluation.learned.AGGREGATIONS`).

The labels are those learning may use today (not excluded, annotator not banned;
:func:`app.services.learning.learnable_submissions`), split in two:

- ``held_out``: labels the version did not learn from: submissions newer than
  its ``last_submission_id``, and older ones by an annotator it did not use
  (banned when it learned, unbanned since);
- ``in_sample``: the labels it learned from. Its bad segments were the training
  data, so these numbers are optimistic; only ``held_out`` estimates how the
  model does on labels it has not seen.

A trajectory's ground truth is the median of its annotators' scores within the
split (:func:`planit.evaluation.protocol.truth`), so a trajectory labelled in
both splits is scored in each with its own labels. Each number comes with the
rooms, trajectories and labels behind it; a metric no room defines (say, every
trajectory of each room scored alike) is ``None``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    Environment,
    LabelSubmission,
    ModelVersion,
    ModelVersionAnnotator,
    Trajectory,
    utcnow,
)
from app.services import world
from app.services.errors import Invalid, NotFound
from app.services.learning import learnable_submissions
from planit.affordance.features import instances_of
from planit.affordance.model import cost_map
from planit.affordance.params import AffordanceParams, params_from_json
from planit.evaluation.learned import AGGREGATIONS, aggregate
from planit.evaluation.metrics import Summary, evaluate
from planit.evaluation.protocol import Labelled, Room, group_rooms, truth
from planit.evaluation.scores import Aggregate
from planit.segments import Segment
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec

#: Layout of the stored ``model_versions.evaluation`` document.
EVALUATION_SCHEMA = 1
HELD_OUT = "held_out"
IN_SAMPLE = "in_sample"
SPLITS: tuple[str, ...] = (HELD_OUT, IN_SAMPLE)
#: How several annotators' scores of one trajectory become its ground truth.
TRUTH: Aggregate = "median"

#: Trajectory -> [(annotator, segments)] of one split.
Labels = dict[str, list[tuple[str, list[Segment]]]]


def _split_labels(session: Session, version: ModelVersion) -> dict[str, Labels]:
    """The learnable labels by split (the module docstring), oldest first."""
    used = set(
        session.scalars(
            select(ModelVersionAnnotator.annotator_id).where(
                ModelVersionAnnotator.model_version_id == version.id
            )
        )
    )
    last = version.last_submission_id
    out: dict[str, Labels] = {s: {} for s in SPLITS}
    submissions = session.scalars(
        select(LabelSubmission)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .where(*learnable_submissions())
        .options(selectinload(LabelSubmission.segments))
        .order_by(LabelSubmission.id)
    )
    for sub in submissions:
        # A version from before annotators were recorded has no rows: its id bound decides.
        learned = last is not None and sub.id <= last and (not used or sub.annotator_id in used)
        segments = [Segment(s.start_s, s.end_s, s.label.value) for s in sub.segments]
        out[IN_SAMPLE if learned else HELD_OUT].setdefault(sub.trajectory_id, []).append(
            (str(sub.annotator_id), segments)
        )
    return out


def _rooms(session: Session, labels: dict[str, Labels]) -> dict[str, list[Room]]:
    ids = {t for split in labels.values() for t in split}
    trajectories = list(
        session.scalars(select(Trajectory).where(Trajectory.id.in_(ids), world.on_navigation()))
    )
    env_ids = {t.environment_id for t in trajectories}
    specs = [
        EnvironmentSpec.model_validate(e.spec)
        for e in session.scalars(select(Environment).where(Environment.id.in_(env_ids)))
    ]
    return {
        split: group_rooms(
            specs,
            [
                Labelled(t.id, t.environment_id, np.asarray(t.waypoints, dtype=float), by[t.id])
                for t in trajectories
                if t.id in by
            ],
        )
        for split, by in labels.items()
    }


def _summary(s: Summary) -> dict[str, Any]:
    def num(x: float) -> float | None:
        return float(x) if math.isfinite(x) else None

    return {"mean": num(s.mean), "se": num(s.se), "n_rooms": s.n}


def score_rooms(rooms: Sequence[Room], params: AffordanceParams) -> dict[str, Any]:
    """Metrics of ``params`` on ``rooms``, per category and aggregation, with their counts."""
    by_category: dict[str, dict[str, list[tuple[list[float], list[float]]]]] = {}
    counts: dict[str, dict[str, int]] = {}
    for room in rooms:
        instances = instances_of(room.spec, presence=params.presence)
        area = polygon_area(room.spec.room.polygon)
        scores = [truth(t, TRUTH) for t in room.trajectories]
        costs = [cost_map(t.waypoints[:, :2], instances, params) for t in room.trajectories]
        groups = by_category.setdefault(room.category, {})
        for how in AGGREGATIONS:
            totals = [aggregate(c, instances, params, how, area=area) for c in costs]
            groups.setdefault(how, []).append((totals, scores))
        n = counts.setdefault(room.category, {"rooms": 0, "trajectories": 0, "labels": 0})
        n["rooms"] += 1
        n["trajectories"] += len(room.trajectories)
        n["labels"] += sum(len(t.labels) for t in room.trajectories)
    return {
        category: {
            "n_rooms": counts[category]["rooms"],
            "n_trajectories": counts[category]["trajectories"],
            "n_labels": counts[category]["labels"],
            "metrics": {
                how: {name: _summary(s) for name, s in evaluate(groups[how]).items()}
                for how in AGGREGATIONS
            },
        }
        for category, groups in sorted(by_category.items())
    }


def evaluate_version(session_factory: SessionFactory, version_id: int) -> dict[str, Any]:
    """Score the version on today's labels, store it on the version, and return it.

    NotFound if the version does not exist; Invalid if its parameters are in a
    layout this code cannot read. Running it again replaces the stored result.
    """
    with session_factory() as session:
        version = session.get(ModelVersion, version_id)
        if version is None:
            raise NotFound(f"model version {version_id} does not exist")
        try:
            params = params_from_json(version.parameters)
        except ValueError as exc:
            raise Invalid(f"model version {version_id}: {exc}") from None
        rooms = _rooms(session, _split_labels(session, version))
    splits: dict[str, Any] = {}
    for split in SPLITS:
        categories = score_rooms(rooms[split], params)
        splits[split] = {
            "n_trajectories": sum(c["n_trajectories"] for c in categories.values()),
            "n_labels": sum(c["n_labels"] for c in categories.values()),
            "categories": categories,
        }
    result = {
        "schema": EVALUATION_SCHEMA,
        "truth": TRUTH,
        "aggregations": list(AGGREGATIONS),
        "last_submission_id": version.last_submission_id,
        "splits": splits,
    }
    with transaction(session_factory) as session:
        stored = session.get_one(ModelVersion, version_id)
        stored.evaluation = result
        stored.evaluated_at = utcnow()
    return result
