"""A hand-made crowd for the annotator stats and admin annotator pages' tests: annotators,
labeling sessions, submitted tasks with known times, labels with known scores."""

from __future__ import annotations

import datetime as dt

from sqlalchemy.orm import Session

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    LabelSegment,
    LabelSubmission,
    SegmentLabel,
)
from tests.crowd_fixtures import seed_trajectories

T0 = dt.datetime(2026, 3, 1, 12, 0, tzinfo=dt.UTC)


def add_annotator(session: Session, name: str, **values: object) -> Annotator:
    annotator = Annotator(source=AnnotatorSource.generic, external_id=name, created_at=T0, **values)
    session.add(annotator)
    session.flush()
    return annotator


def add_labeling_session(
    session: Session, annotator: Annotator, *, study: str | None = None, platform: str | None = None
) -> LabelingSession:
    labeling = LabelingSession(
        annotator_id=annotator.id,
        n_tasks=5,
        study_id=study,
        platform_session_id=platform,
        consented_at=T0,
    )
    session.add(labeling)
    session.flush()
    return labeling


def add_label(
    session: Session,
    labeling: LabelingSession,
    trajectory_id: str,
    labels: list[SegmentLabel],
    *,
    seconds: float = 10.0,
    excluded: bool = False,
    minutes: int = 0,
) -> LabelSubmission:
    """A submitted task: the assignment reserved at T0 + minutes, submitted ``seconds`` later."""
    reserved = T0 + dt.timedelta(minutes=minutes)
    task = Assignment(
        session_id=labeling.id,
        annotator_id=labeling.annotator_id,
        trajectory_id=trajectory_id,
        position=0,
        status=AssignmentStatus.submitted,
        reserved_at=reserved,
        expires_at=reserved + dt.timedelta(hours=1),
        submitted_at=reserved + dt.timedelta(seconds=seconds),
    )
    session.add(task)
    session.flush()
    submission = LabelSubmission(
        client_submission_id=f"s-{task.id}",
        assignment_id=task.id,
        annotator_id=labeling.annotator_id,
        trajectory_id=trajectory_id,
        excluded=excluded,
        created_at=reserved + dt.timedelta(seconds=seconds),
        segments=[
            LabelSegment(start_s=0.5 * i, end_s=0.5 * (i + 1), label=label)
            for i, label in enumerate(labels)
        ],
    )
    session.add(submission)
    session.flush()
    return submission


BAD, NEUTRAL, GOOD = SegmentLabel.bad, SegmentLabel.neutral, SegmentLabel.good


def seed_crowd(session_factory: SessionFactory) -> dict[str, int]:
    """Five annotators on three trajectories; returns their ids by name.

    t0: ann bad, bob bad+good (score 1), cat bad, dan good -> ann, bob, cat agree fully
    (the others' median 1), dan 4 points off (0). t1: ann good, bob neutral -> 0.5 each.
    t2: dan's excluded label and eve's: excluded labels do not count, so eve shares nothing.
    """
    t0, t1, t2 = seed_trajectories(session_factory, 3)
    with transaction(session_factory) as session:
        ann = add_annotator(session, "ann", reliability=0.8, n_gold_scored=2)
        bob = add_annotator(session, "bob", last_seen_at=T0 + dt.timedelta(days=2))
        cat = add_annotator(session, "cat")
        dan = add_annotator(session, "dan", reliability=None, n_gold_scored=0)
        eve = add_annotator(session, "eve")
        ann_s1 = add_labeling_session(session, ann, study="study-1", platform="ps-1")
        ann_s2 = add_labeling_session(session, ann, study="study-1", platform="ps-2")
        add_label(session, ann_s1, t0, [BAD], seconds=10)
        add_label(session, ann_s2, t1, [GOOD], seconds=30, minutes=5)
        # A reservation never submitted: not a video's time.
        session.add(
            Assignment(
                session_id=ann_s2.id,
                annotator_id=ann.id,
                trajectory_id=t2,
                position=1,
                status=AssignmentStatus.reserved,
                reserved_at=T0,
                expires_at=T0 + dt.timedelta(hours=1),
            )
        )
        bob_s = add_labeling_session(session, bob)
        add_label(session, bob_s, t0, [BAD, GOOD], seconds=4)
        add_label(session, bob_s, t1, [NEUTRAL], seconds=6)
        add_label(session, add_labeling_session(session, cat), t0, [BAD])
        dan_s = add_labeling_session(session, dan)
        add_label(session, dan_s, t0, [GOOD])
        add_label(session, dan_s, t2, [BAD], excluded=True)
        add_label(session, add_labeling_session(session, eve), t2, [GOOD], minutes=60)
        return {a.external_id: a.id for a in (ann, bob, cat, dan, eve)}
