"""Rooms, trajectories and video rows for crowd tests, and sessions to label them with.

``add_annotator`` and ``add_submission`` store labels directly (no assignment), for
tests of what is shown and scored. The video rows describe files that are not
there: the assignment and label services only read a video's fps and frame count.
Tests that play videos render real ones (``tests/test_crowd_browser.py``).
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Sequence

from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    GoldSegment,
    LabelingSession,
    LabelSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    Video,
    utcnow,
)
from app.services import annotators, assignment, labels, world
from app.services.assignment import AssignmentPolicy
from planit.dataset import EnvironmentRecord, TrajectoryRecord, generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from planit.render.video import frame_count
from planit.segments import Segment
from planit.world.describe import describe
from planit.world.spec import EnvironmentSpec
from tests.world_fixtures import base_spec

FPS = 10.0
DURATION_S = 2.0
N_FRAMES = frame_count(DURATION_S, FPS)  # 21 frames: the video lasts 2.1 s
VIDEO_DURATION_S = N_FRAMES / FPS


def trajectory_ids(n: int) -> list[str]:
    return [f"test-room-t{i:02d}" for i in range(n)]


def seed_trajectories(
    factory: SessionFactory, n: int, *, n_gold: int = 0, with_video: bool = True
) -> list[str]:
    """``n`` trajectories of one room with video rows; the last ``n_gold`` are gold.

    Gold trajectories have one bad reference segment over [0.5, 1.5) s.
    """
    spec = EnvironmentSpec.model_validate(base_spec())
    ids = trajectory_ids(n)
    steps = [i / 10 for i in range(21)]
    with transaction(factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=spec.id, description=describe(spec), spec=spec)]
        )
        world.add_trajectories(
            session,
            [
                TrajectoryRecord(
                    id=tid,
                    environment_id=spec.id,
                    speed_mps=0.5,
                    length_m=1.0,
                    duration_s=DURATION_S,
                    waypoints=[(1.0 + 0.5 * t, 3.2, 0.0, t) for t in steps],
                )
                for tid in ids
            ],
        )
        if with_video:
            session.add_all(
                Video(
                    trajectory_id=tid,
                    path=f"videos/{tid}.webm",
                    poster_path=f"videos/{tid}.jpg",
                    fps=FPS,
                    duration_s=VIDEO_DURATION_S,
                    n_frames=N_FRAMES,
                    width=160,
                    height=120,
                    codec="vp8",
                    size_bytes=1,
                    sha256="0" * 64,
                )
                for tid in ids
            )
        session.add_all(
            GoldSegment(trajectory_id=tid, start_s=0.5, end_s=1.5, label=SegmentLabel.bad)
            for tid in ids[len(ids) - n_gold :]
            if n_gold
        )
    return ids


def open_session(
    factory: SessionFactory,
    external_id: str,
    *,
    n_tasks: int = 3,
    now: dt.datetime | None = None,
) -> tuple[int, str]:
    """A labeling session of a new generic annotator; returns (session id, token)."""
    with transaction(factory) as session:
        labeling, token = annotators.start_session(
            session,
            annotators.Arrival(AnnotatorSource.generic, external_id),
            n_tasks=n_tasks,
            now=now or dt.datetime.now(dt.UTC),
        )
        return labeling.id, token


def load_session(factory: SessionFactory, session_id: int) -> LabelingSession:
    with factory() as session:
        return session.get_one(LabelingSession, session_id)


def next_task(
    factory: SessionFactory, session_id: int, policy: AssignmentPolicy, now: dt.datetime
) -> Assignment | None:
    """The session's task under ``policy`` (reserving one), in a transaction of its own."""
    with transaction(factory) as session:
        labeling = session.merge(load_session(factory, session_id))
        return assignment.next_assignment(session, labeling, policy, now)


def submit_task(
    factory: SessionFactory, session_id: int, task: Assignment, now: dt.datetime
) -> None:
    """Label ``task`` of the session (one bad segment) through the labels service."""
    with transaction(factory) as session:
        labels.submit_labels(
            session,
            session.merge(load_session(factory, session_id)),
            client_submission_id=f"sub-{task.id:08d}",
            assignment_id=task.id,
            trajectory_id=task.trajectory_id,
            segments=[Segment(0.0, 1.0, "bad")],
            max_segments=100,
            now=now,
        )


def seed_sampled_rooms(
    factory: SessionFactory, *, per_category: int = 2, per_room: int = 5
) -> list[str]:
    """Generated rooms with sampled trajectories and video rows; returns the trajectory ids."""
    generated = generate_rooms(per_category, per_category, seed=5)
    ids: list[str] = []
    with transaction(factory) as session:
        world.add_environments(session, generated)
        for room in generated:
            records = sample_room(room.spec, 5, SamplerConfig(n_trajectories=per_room))
            world.add_trajectories(session, records)
            ids += [r.id for r in records]
            session.add_all(
                Video(
                    trajectory_id=r.id,
                    path=f"videos/{r.id}.webm",
                    fps=FPS,
                    n_frames=frame_count(r.duration_s, FPS),
                    duration_s=frame_count(r.duration_s, FPS) / FPS,
                    width=160,
                    height=120,
                    codec="vp8",
                    size_bytes=1,
                    sha256="0" * 64,
                )
                for r in records
            )
    return ids


def add_annotator(session_factory: SessionFactory, external_id: str) -> int:
    """A new generic annotator; returns its id."""
    with transaction(session_factory) as session:
        annotator = Annotator(source=AnnotatorSource.generic, external_id=external_id)
        session.add(annotator)
        session.flush()
        return annotator.id


def add_submission(
    session_factory: SessionFactory,
    annotator_id: int,
    trajectory_id: str,
    segments: Sequence[tuple[float, float, str]],
    *,
    gold_agreement: float | None = None,
    excluded: bool = False,
    source: LabelSource = LabelSource.crowd,
) -> int:
    """A stored submission (as the labels service stores one), without the gold scoring."""
    with transaction(session_factory) as session:
        n = session.scalar(select(func.count()).select_from(LabelSubmission))
        sub = LabelSubmission(
            client_submission_id=f"sub-{n}-{annotator_id}",
            annotator_id=annotator_id,
            trajectory_id=trajectory_id,
            source=source,
            excluded=excluded,
            gold_agreement=gold_agreement,
            created_at=utcnow(),
            segments=[
                LabelSegment(start_s=a, end_s=b, label=SegmentLabel(lab)) for a, b, lab in segments
            ],
        )
        session.add(sub)
        session.flush()
        if gold_agreement is not None:  # what labels._score_gold keeps: a running mean
            annotator = session.get_one(Annotator, annotator_id)
            total = (annotator.reliability or 0.0) * annotator.n_gold_scored + gold_agreement
            annotator.n_gold_scored += 1
            annotator.reliability = total / annotator.n_gold_scored
        return sub.id
