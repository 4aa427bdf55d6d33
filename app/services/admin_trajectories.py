"""What the admin's trajectories pages list and show (docs/admin-pages.md); read-only queries.

A trajectory's *ground-truth score* is the evaluation's (planit.evaluation.scores):
each annotator's score is the minimum over their segments (bad 1, neutral 3,
good 5), and the trajectory's is the median of those over its submissions that
an admin has not excluded, as ``planit evaluate`` reads them.
"""

from __future__ import annotations

import datetime as dt
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Literal

from sqlalchemy import ColumnElement, exists, func, select
from sqlalchemy.orm import Session, selectinload

from app.models import (
    Annotator,
    Environment,
    GoldSegment,
    LabelSegment,
    LabelSubmission,
    Trajectory,
    Video,
)
from app.services.errors import NotFound
from app.services.gold import gold_of
from app.services.labels import frame_grid
from app.services.paging import Page
from planit.evaluation.scores import Aggregate, aggregate_scores, annotator_score
from planit.segments import Segment

#: How the ground truth aggregates annotators' scores (the evaluation's default).
GROUND_TRUTH: Aggregate = "median"

#: A yes/no filter of the list; None means either.
YesNo = Literal["yes", "no"]


def ground_truth(answers: Iterable[Sequence[Segment]]) -> float | None:
    """The aggregate of the annotators' scores (``GROUND_TRUTH``); None without any.

    An answer without segments has no score and is left out.
    """
    scores = [annotator_score(a) for a in answers if a]
    return aggregate_scores(scores, GROUND_TRUTH) if scores else None


@dataclass(frozen=True)
class TrajectoryRow:
    """One line of the trajectories list."""

    id: str
    environment_id: str
    duration_s: float
    rendered: bool
    n_labels: int
    gold: bool
    score: float | None


def _yes_no(condition: ColumnElement[bool], value: YesNo | None) -> list[ColumnElement[bool]]:
    if value is None:
        return []
    return [condition if value == "yes" else ~condition]


def list_trajectories(
    session: Session,
    *,
    environment_id: str | None = None,
    labelled: YesNo | None = None,
    gold: YesNo | None = None,
    rendered: YesNo | None = None,
    page: int = 1,
    per_page: int = 50,
) -> Page[TrajectoryRow]:
    """Trajectories matching the filters (``None``: any), page ``page`` (1-based), by id.

    *Rendered* is "has a ``videos`` row", as on the overview (files are not re-hashed).
    """
    n_labels = (
        select(LabelSubmission.trajectory_id, func.count().label("n"))
        .group_by(LabelSubmission.trajectory_id)
        .subquery()
    )
    is_gold = exists().where(GoldSegment.trajectory_id == Trajectory.id)
    has_video = exists().where(Video.trajectory_id == Trajectory.id)
    where: list[ColumnElement[bool]] = []
    if environment_id is not None:
        where.append(Trajectory.environment_id == environment_id)
    where += _yes_no(n_labels.c.n.is_not(None), labelled)
    where += _yes_no(is_gold, gold)
    where += _yes_no(has_video, rendered)
    base = select(Trajectory.id).outerjoin(n_labels, n_labels.c.trajectory_id == Trajectory.id)
    total = int(
        session.scalar(select(func.count()).select_from(base.where(*where).subquery())) or 0
    )
    rows = session.execute(
        select(
            Trajectory.id,
            Trajectory.environment_id,
            Trajectory.duration_s,
            has_video,
            func.coalesce(n_labels.c.n, 0),
            is_gold,
        )
        .outerjoin(n_labels, n_labels.c.trajectory_id == Trajectory.id)
        .where(*where)
        .order_by(Trajectory.id)
        .offset((page - 1) * per_page)
        .limit(per_page)
    ).all()
    scores = _scores(session, [r[0] for r in rows])
    return Page(
        rows=[
            TrajectoryRow(tid, env, duration, bool(video), int(n), bool(g), scores.get(tid))
            for tid, env, duration, video, n, g in rows
        ],
        total=total,
        page=page,
        per_page=per_page,
    )


def _scores(session: Session, trajectory_ids: Sequence[str]) -> dict[str, float | None]:
    answers: dict[str, dict[int, list[Segment]]] = defaultdict(lambda: defaultdict(list))
    if not trajectory_ids:
        return {}
    for tid, submission_id, start, end, label in session.execute(
        select(
            LabelSubmission.trajectory_id,
            LabelSegment.submission_id,
            LabelSegment.start_s,
            LabelSegment.end_s,
            LabelSegment.label,
        )
        .join(LabelSubmission, LabelSubmission.id == LabelSegment.submission_id)
        .where(
            LabelSubmission.trajectory_id.in_(trajectory_ids),
            LabelSubmission.excluded.is_(False),
        )
    ):
        answers[tid][submission_id].append(Segment(start, end, label.value))
    return {tid: ground_truth(by_sub.values()) for tid, by_sub in answers.items()}


def environment_ids(session: Session) -> list[str]:
    """Every room's id, sorted (the list's environment filter)."""
    return list(session.scalars(select(Environment.id).order_by(Environment.id)))


@dataclass(frozen=True)
class SubmissionRow:
    """One annotator's answer on the stacked timeline."""

    id: int
    annotator_id: int
    annotator_source: str
    annotator_external_id: str
    annotator_reliability: float | None
    source: str
    excluded: bool
    created_at: dt.datetime
    gold_agreement: float | None
    segments: Sequence[Segment]
    score: int | None


@dataclass(frozen=True)
class TrajectoryDetail:
    """Everything the trajectory page shows."""

    trajectory: Trajectory
    environment_name: str
    video: Video | None
    fps: float
    n_frames: int
    submissions: Sequence[SubmissionRow]
    gold: Sequence[GoldSegment]
    score: float | None
    gold_score: int | None

    @property
    def duration_s(self) -> float:
        """The timeline's length: the video's (``n_frames / fps``), or the one it will have."""
        return self.n_frames / self.fps

    @property
    def gold_segments(self) -> list[Segment]:
        """The gold as segments (empty: not gold)."""
        return [Segment(g.start_s, g.end_s, g.label.value) for g in self.gold]

    @property
    def gold_by(self) -> str | None:
        """The admin who labelled the gold (None: the CLI, an import, or not gold)."""
        return next((g.created_by for g in self.gold if g.created_by), None)


def trajectory_detail(
    session: Session, trajectory_id: str, *, fallback_fps: float
) -> TrajectoryDetail:
    """The trajectory, its video, every submission with its segments, its gold and scores.

    Without a video the timeline uses the frames a video at ``fallback_fps`` would
    have (what ``set_gold`` checks against). NotFound if there is no such trajectory.
    """
    trajectory = session.get(Trajectory, trajectory_id)
    if trajectory is None:
        raise NotFound(f"trajectory {trajectory_id!r} does not exist")
    environment = session.get_one(Environment, trajectory.environment_id)
    video = session.scalars(select(Video).where(Video.trajectory_id == trajectory_id)).one_or_none()
    fps, n_frames = frame_grid(session, trajectory_id, fallback_fps)
    rows = session.execute(
        select(LabelSubmission, Annotator)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .where(LabelSubmission.trajectory_id == trajectory_id)
        .options(selectinload(LabelSubmission.segments))
        .order_by(LabelSubmission.id)
    ).all()
    submissions = []
    for sub, annotator in rows:
        segments = [Segment(s.start_s, s.end_s, s.label.value) for s in sub.segments]
        submissions.append(
            SubmissionRow(
                id=sub.id,
                annotator_id=annotator.id,
                annotator_source=annotator.source.value,
                annotator_external_id=annotator.external_id,
                annotator_reliability=annotator.reliability,
                source=sub.source.value,
                excluded=sub.excluded,
                created_at=sub.created_at,
                gold_agreement=sub.gold_agreement,
                segments=segments,
                score=annotator_score(segments) if segments else None,
            )
        )
    gold = gold_of(session, trajectory_id)
    gold_segments = [Segment(g.start_s, g.end_s, g.label.value) for g in gold]
    return TrajectoryDetail(
        trajectory=trajectory,
        environment_name=environment.name,
        video=video,
        fps=fps,
        n_frames=n_frames,
        submissions=submissions,
        gold=gold,
        score=ground_truth(s.segments for s in submissions if not s.excluded),
        gold_score=annotator_score(gold_segments) if gold_segments else None,
    )
