"""Dataset export and import between the database and the JSON Lines layout."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session, selectinload

from app.models import (
    Annotator,
    AnnotatorSource,
    Environment,
    GoldSegment,
    LabelSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    Trajectory,
)
from app.services import world
from planit.dataset import (
    AnnotatorRef,
    Dataset,
    LabelRecord,
    SegmentRecord,
    read_dataset,
    write_dataset,
)


def export_dataset(session: Session, directory: Path) -> dict[str, int]:
    """Write every navigation room, trajectory and label to ``directory``; returns counts.

    Manipulation scenes are not in the dataset format (docs/dataset.md) and are left out.
    """
    environments = [
        world.environment_record(e)
        for e in session.scalars(
            select(Environment).where(world.is_navigation()).order_by(Environment.id)
        )
    ]
    gold: dict[str, list[GoldSegment]] = defaultdict(list)
    for segment in session.scalars(select(GoldSegment)):
        gold[segment.trajectory_id].append(segment)
    trajectories = [
        world.trajectory_record(t, gold[t.id])
        for t in session.scalars(
            select(Trajectory).where(world.on_navigation()).order_by(Trajectory.id)
        )
    ]
    annotators = {a.id: a for a in session.scalars(select(Annotator))}
    submissions = session.scalars(
        select(LabelSubmission)
        .where(world.labels_on_navigation())
        .options(selectinload(LabelSubmission.segments))
        .order_by(LabelSubmission.client_submission_id)
    )
    labels = [label_record(s, annotators[s.annotator_id]) for s in submissions]
    return write_dataset(Dataset(environments, trajectories, labels), directory)


def label_record(submission: LabelSubmission, annotator: Annotator) -> LabelRecord:
    """One line of ``labels.jsonl``: a submission with its segments, by its annotator."""
    return LabelRecord(
        id=submission.client_submission_id,
        trajectory_id=submission.trajectory_id,
        annotator=AnnotatorRef(source=annotator.source.value, external_id=annotator.external_id),
        source=submission.source.value,
        excluded=submission.excluded,
        created_at=submission.created_at,
        segments=[
            SegmentRecord(start_s=g.start_s, end_s=g.end_s, label=g.label.value)
            for g in submission.segments
        ],
    )


def import_dataset(session: Session, directory: Path) -> dict[str, int]:
    """Validate the whole dataset, then insert it; on any problem nothing is written.

    Raises :class:`planit.dataset.DatasetError` (bad files) or
    :class:`app.services.world.AlreadyExists` (ids already in the database).
    """
    dataset = read_dataset(directory)
    world.add_environments(session, dataset.environments)
    world.add_trajectories(session, dataset.trajectories)
    annotators: dict[tuple[str, str], Annotator] = {}
    for label in dataset.labels:
        key = (label.annotator.source, label.annotator.external_id)
        if key not in annotators:
            annotators[key] = _annotator(session, AnnotatorSource(key[0]), key[1])
    known = (
        set(
            session.scalars(
                select(LabelSubmission.client_submission_id).where(
                    LabelSubmission.client_submission_id.in_([r.id for r in dataset.labels])
                )
            )
        )
        if dataset.labels
        else set()
    )
    if known:
        raise world.AlreadyExists(f"labels already exist: {', '.join(sorted(known)[:5])}")
    for label in dataset.labels:
        annotator = annotators[(label.annotator.source, label.annotator.external_id)]
        submission = LabelSubmission(
            client_submission_id=label.id,
            annotator_id=annotator.id,
            trajectory_id=label.trajectory_id,
            source=LabelSource(label.source),
            excluded=label.excluded,
            created_at=label.created_at,
            segments=[
                LabelSegment(start_s=s.start_s, end_s=s.end_s, label=SegmentLabel(s.label))
                for s in label.segments
            ],
        )
        session.add(submission)
    session.flush()
    return {
        "environments": len(dataset.environments),
        "trajectories": len(dataset.trajectories),
        "labels": len(dataset.labels),
    }


def _annotator(session: Session, source: AnnotatorSource, external_id: str) -> Annotator:
    found = session.scalar(
        select(Annotator).where(Annotator.source == source, Annotator.external_id == external_id)
    )
    if found is None:
        found = Annotator(source=source, external_id=external_id)
        session.add(found)
        session.flush()
    return found
