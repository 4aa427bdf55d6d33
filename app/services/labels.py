"""Storing an annotator's segments for a task: validated, all or nothing, exactly once.

Every check runs before the first write, so a refused submission leaves the
database as it was. A client-generated ``client_submission_id`` makes a retry
safe: the same id from the same session for the same assignment returns the
stored submission (``replayed``) and writes nothing. Two copies racing each
other meet the unique index: the loser's ``INSERT ... ON CONFLICT DO NOTHING``
stores nothing and it reads the winner's row.

The hot path (a new submission) is Core statements, seven in all with the
session's look-up: the ORM's unit of work would cost more than the SQL.
"""

from __future__ import annotations

import datetime as dt
import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, cast

from sqlalchemy import Float, Integer, Select, String, Table, bindparam, func, select, update
from sqlalchemy import insert as sql_insert
from sqlalchemy.dialects.postgresql import insert as postgresql_insert
from sqlalchemy.dialects.sqlite import insert as sqlite_insert
from sqlalchemy.orm import Session, aliased, selectinload
from sqlalchemy.sql.dml import Insert, ReturningInsert, Update

from app.models import (
    Annotator,
    Assignment,
    AssignmentStatus,
    GoldSegment,
    LabelingSession,
    LabelSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    SessionStatus,
    Trajectory,
    TrajectoryLoad,
    Video,
)
from app.services.annotators import complete_session
from app.services.core_dml import table_of, update_by_id
from app.services.errors import Conflict, Invalid, NotFound
from planit.segments import Segment, SegmentError, agreement, validate_segments


@dataclass(frozen=True)
class StoredSubmission:
    """A submission as stored: what the answer to its request shows."""

    id: int
    client_submission_id: str
    assignment_id: int | None
    trajectory_id: str
    created_at: dt.datetime
    segments: tuple[Segment, ...]

    @classmethod
    def of(cls, row: LabelSubmission) -> StoredSubmission:
        return cls(
            id=row.id,
            client_submission_id=row.client_submission_id,
            assignment_id=row.assignment_id,
            trajectory_id=row.trajectory_id,
            created_at=row.created_at,
            segments=tuple(Segment(g.start_s, g.end_s, g.label.value) for g in row.segments),
        )


@dataclass(frozen=True)
class SubmitOutcome:
    submission: StoredSubmission
    replayed: bool


@functools.cache
def _stored_id_query() -> Select[int]:
    return select(LabelSubmission.id).where(
        LabelSubmission.client_submission_id == bindparam("client_submission_id", type_=String)
    )


def stored_submission(session: Session, client_submission_id: str) -> LabelSubmission | None:
    # Almost always there is none: look the id up on its index before loading anything.
    found = session.scalar(_stored_id_query(), {"client_submission_id": client_submission_id})
    if found is None:
        return None
    return session.scalars(
        select(LabelSubmission)
        .where(LabelSubmission.client_submission_id == client_submission_id)
        .options(selectinload(LabelSubmission.segments))
    ).one_or_none()


def _replay(
    session: Session, stored: LabelSubmission, labeling: LabelingSession, assignment_id: int
) -> SubmitOutcome:
    # Only the session that stored it may read it back: the same annotator's other
    # session (or anyone who learnt the id) gets a refusal that names nothing of it.
    task = None if stored.assignment_id is None else session.get(Assignment, stored.assignment_id)
    if stored.assignment_id != assignment_id or task is None or task.session_id != labeling.id:
        raise Conflict(
            f"client_submission_id {stored.client_submission_id!r} was already used for another "
            "submission; generate a new id for each task"
        )
    return SubmitOutcome(StoredSubmission.of(stored), replayed=True)


@dataclass(frozen=True)
class _Task:
    """An assignment with what storing its labels needs to know of its trajectory."""

    assignment: Assignment
    #: Its video's frame grid, when it has a video.
    fps: float | None
    n_frames: int | None
    #: Whether the trajectory has gold segments now (None: its load row is missing).
    is_gold: bool | None
    #: How many tasks of the assignment's session are submitted.
    n_submitted: int


@functools.cache
def _task_query() -> Select[Assignment, float, int, bool, Any]:
    """The assignment ``:assignment_id`` with its video's frame grid, its trajectory's gold
    flag and its session's submitted count. Built once: building and keying a statement
    costs more than running it."""
    submitted = aliased(Assignment)
    n_submitted = (
        select(func.count())
        .where(
            submitted.session_id == Assignment.session_id,
            submitted.status == AssignmentStatus.submitted,
        )
        .scalar_subquery()
    )
    return (
        select(Assignment, Video.fps, Video.n_frames, TrajectoryLoad.is_gold, n_submitted)
        .outerjoin(Video, Video.trajectory_id == Assignment.trajectory_id)
        .outerjoin(TrajectoryLoad, TrajectoryLoad.trajectory_id == Assignment.trajectory_id)
        .where(Assignment.id == bindparam("assignment_id", type_=Integer))
    )


def _check_assignment(
    session: Session, labeling: LabelingSession, assignment_id: int, trajectory_id: str
) -> _Task:
    """The assignment if this very session holds it; the refusals name nothing else.

    An assignment of another session, of the same annotator or not, is refused exactly
    like one that does not exist, so ids cannot be probed. One statement reads it with
    its video's frame grid and whether its trajectory is gold.
    """
    row = session.execute(_task_query(), {"assignment_id": assignment_id}).first()
    assignment = None if row is None else row[0]
    if assignment is None or assignment.session_id != labeling.id:
        raise NotFound(f"assignment {assignment_id} is not a task of this labeling session")
    if assignment.trajectory_id != trajectory_id:
        # (The assignment's own trajectory exists: its foreign key says so.)
        if session.get(Trajectory, trajectory_id) is None:
            raise NotFound(f"trajectory {trajectory_id!r} does not exist")
        raise Conflict(
            f"assignment {assignment_id} is not for trajectory {trajectory_id!r}; "
            "send the trajectory_id that came with the task"
        )
    assert row is not None
    return _Task(assignment, row.fps, row.n_frames, row.is_gold, int(row[4]))


def video_of(session: Session, trajectory_id: str) -> Video:
    video = session.scalars(select(Video).where(Video.trajectory_id == trajectory_id)).one_or_none()
    if video is None:
        raise Conflict(f"trajectory {trajectory_id!r} has no video yet, so it cannot be labelled")
    return video


def frame_grid(
    session: Session, trajectory_id: str, fallback_fps: float | None = None
) -> tuple[float, int]:
    """(fps, n_frames) of its video, or of the video it would get at ``fallback_fps``."""
    video = session.scalars(select(Video).where(Video.trajectory_id == trajectory_id)).one_or_none()
    if video is not None:
        return video.fps, video.n_frames
    if fallback_fps is None:
        raise Conflict(f"trajectory {trajectory_id!r} has no video yet, so it cannot be labelled")
    from planit.render.video import frame_count  # opencv; only needed here

    trajectory = session.get_one(Trajectory, trajectory_id)
    return fallback_fps, frame_count(trajectory.duration_s, fallback_fps)


def checked_segments(
    segments: Sequence[Segment], fps: float, n_frames: int, max_segments: int
) -> list[Segment]:
    """``segments`` validated against a video of ``n_frames`` at ``fps``, snapped to frames."""
    try:
        return validate_segments(segments, fps=fps, n_frames=n_frames, max_segments=max_segments)
    except SegmentError as exc:
        raise Invalid(str(exc), field=exc.field) from None


def _gold_score(
    session: Session, trajectory_id: str, segments: Sequence[Segment], fps: float
) -> float | None:
    """Agreement of ``segments`` with the trajectory's gold segments (None: it has none)."""
    reference = [
        Segment(start_s, end_s, label.value)
        for start_s, end_s, label in session.execute(
            select(GoldSegment.start_s, GoldSegment.end_s, GoldSegment.label).where(
                GoldSegment.trajectory_id == trajectory_id
            )
        )
    ]
    return agreement(segments, reference, fps=fps)


def _add_gold_score(session: Session, annotator_id: int, score: float) -> None:
    # One statement, so two gold submissions of one annotator cannot lose an update.
    session.execute(_gold_score_statement(), {"annotator_id": annotator_id, "score": score})


@functools.cache
def _gold_score_statement() -> Update:
    annotators = table_of(Annotator)  # plain Core (core_dml)
    score = bindparam("score", type_=Float)
    return (
        update(annotators)
        .where(annotators.c.id == bindparam("annotator_id", type_=Integer))
        .values(
            reliability=(
                (func.coalesce(annotators.c.reliability, 0.0) * annotators.c.n_gold_scored + score)
                / (annotators.c.n_gold_scored + 1)
            ),
            n_gold_scored=annotators.c.n_gold_scored + 1,
        )
    )


@functools.cache
def _store_statement(dialect: str) -> ReturningInsert[int]:
    """Insert a submission unless either unique index already holds one like it."""
    insert = postgresql_insert if dialect == "postgresql" else sqlite_insert
    table = table_of(LabelSubmission)  # plain Core, not the ORM's bulk insert (core_dml)
    columns = table.c
    names = (
        "client_submission_id",
        "assignment_id",
        "annotator_id",
        "trajectory_id",
        "source",
        "gold_agreement",
        "created_at",
    )
    return (
        insert(table)
        .values({name: bindparam(name, type_=columns[name].type) for name in names})
        .values(excluded=False)
        # Either unique index: a concurrent copy of this request, or another submission
        # of this assignment, committed first. What it stored decides the answer.
        .on_conflict_do_nothing()
        .returning(columns.id)
    )


@functools.cache
def _segments_statement() -> Insert:
    # The table, not the entity: a plain Core executemany, no ORM bulk machinery.
    return sql_insert(cast(Table, LabelSegment.__table__))


def submit_labels(
    session: Session,
    labeling: LabelingSession,
    *,
    client_submission_id: str,
    assignment_id: int,
    trajectory_id: str,
    segments: Sequence[Segment],
    max_segments: int,
    now: dt.datetime,
    source: LabelSource = LabelSource.crowd,
    fallback_fps: float | None = None,
) -> SubmitOutcome:
    """Store the segments of one task, or return the submission already stored under this id.

    The assignment must be held by ``labeling`` itself (not merely by its annotator),
    and a completed session takes no more labels. Raises NotFound, Conflict or Invalid
    (with the offending field) before anything is written; no message names another
    session's task or trajectory. Times are checked against the trajectory's
    video; a simulated annotator, who watches no video, may instead give
    ``fallback_fps`` for the frames a video would have.
    """
    annotator_id = labeling.annotator_id
    stored = stored_submission(session, client_submission_id)
    if stored is not None:
        # Before the completion check: the retry of the submission that completed the
        # session still gets its first answer.
        return _replay(session, stored, labeling, assignment_id)
    if labeling.status is SessionStatus.completed:
        raise Conflict(
            "this labeling session is complete (its completion code was shown) and takes "
            "no more labels; start a new session to label more"
        )
    task = _check_assignment(session, labeling, assignment_id, trajectory_id)
    assignment = task.assignment
    if assignment.status is AssignmentStatus.submitted:
        # Perhaps by a copy of this very request, committed since we looked above.
        stored = stored_submission(session, client_submission_id)
        if stored is not None:
            return _replay(session, stored, labeling, assignment_id)
        raise Conflict(f"assignment {assignment_id} was already submitted")
    if task.fps is not None and task.n_frames is not None:
        fps, n_frames = task.fps, task.n_frames
    else:
        fps, n_frames = frame_grid(session, trajectory_id, fallback_fps)
    snapped = checked_segments(segments, fps, n_frames, max_segments)

    # Scored whenever the trajectory is gold now, also on a task handed out before an
    # admin made it gold (assignment.is_gold then says False): rescoring scores those too.
    # The load row mirrors the gold segments (migration 0007), so most tasks skip the look-up.
    score = None if task.is_gold is False else _gold_score(session, trajectory_id, snapped, fps)
    submission_id: int | None = session.scalar(
        _store_statement(session.get_bind().dialect.name),
        {
            "client_submission_id": client_submission_id,
            "assignment_id": assignment.id,
            "annotator_id": annotator_id,
            "trajectory_id": trajectory_id,
            "source": source,
            "gold_agreement": score,
            "created_at": now,
        },
    )
    if submission_id is None:
        stored = stored_submission(session, client_submission_id)
        if stored is not None:
            return _replay(session, stored, labeling, assignment_id)
        raise Conflict(f"assignment {assignment_id} was already submitted")
    session.execute(
        _segments_statement(),
        [
            {
                "submission_id": submission_id,
                "start_s": s.start_s,
                "end_s": s.end_s,
                "label": SegmentLabel(s.label),
            }
            for s in snapped
        ],
    )
    session.execute(
        update_by_id(Assignment, ("status", "submitted_at")),
        {"row_id": assignment.id, "status": AssignmentStatus.submitted, "submitted_at": now},
    )
    session.expire(assignment, ["status", "submitted_at"])
    if score is not None:
        _add_gold_score(session, annotator_id, score)
    if task.n_submitted + 1 >= labeling.n_tasks:
        complete_session(session, labeling, now)
    stored_now = StoredSubmission(
        id=submission_id,
        client_submission_id=client_submission_id,
        assignment_id=assignment.id,
        trajectory_id=trajectory_id,
        created_at=now,
        segments=tuple(snapped),
    )
    return SubmitOutcome(stored_now, replayed=False)
