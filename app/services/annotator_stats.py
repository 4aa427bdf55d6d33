"""What the admin sees of each annotator, and banning (docs/admin-pages.md, "Annotators").

Per annotator: labels (submissions, by source), gold agreement
(``Annotator.reliability`` over ``n_gold_scored`` gold tasks), agreement with
the others on shared trajectories (:func:`planit.reliability.agreement_with_others`
on each submission's score, the minimum of its segments' scores), the median
seconds per video (a submitted assignment's ``reserved_at`` to ``submitted_at``),
platform ids (distinct study, platform session and assignment ids of their
labeling sessions), first seen (``created_at``), last seen (the later of
``last_seen_at`` and their newest submission), and the ban.

A page of annotators is a handful of aggregate queries whatever its length:
the annotators with their label counts, then labels by source, sessions, task
times and the scores of every submission on the trajectories they labelled,
each for the whole page at once.

Banning sets ``banned_at``/``banned_by`` and expires the annotator's live
reservations, so they get no new task (:mod:`app.services.assignment`) and
learning leaves their labels out (``learning.learnable_submissions``); nothing
is deleted. Services flush; the caller's transaction commits.
"""

from __future__ import annotations

import datetime as dt
import statistics
from collections.abc import Collection, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any

from sqlalchemy import ColumnElement, Select, case, func, select, update
from sqlalchemy.orm import Session

from app.models import (
    Annotator,
    AnnotatorSource,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    LabelSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    utcnow,
)
from app.services import assignment
from app.services.errors import Conflict, NotFound
from app.services.paging import Page
from planit import reliability
from planit.segments import LABEL_SCORE

#: Platform ids of one kind shown per annotator (the count says how many there are).
MAX_PLATFORM_IDS = 20


class BanFilter(StrEnum):
    """Which annotators a list shows."""

    all = "all"
    banned = "banned"
    active = "active"


class SortKey(StrEnum):
    """How a list is ordered: most labels first, or best gold agreement first."""

    labels = "labels"
    gold = "gold"


@dataclass(frozen=True)
class PlatformIds:
    """Distinct ids a crowd platform sent with an annotator's sessions (at most
    :data:`MAX_PLATFORM_IDS` each, sorted), and how many of each there are."""

    study_ids: list[str] = field(default_factory=list)
    session_ids: list[str] = field(default_factory=list)
    assignment_ids: list[str] = field(default_factory=list)
    n_study_ids: int = 0
    n_session_ids: int = 0
    n_assignment_ids: int = 0


@dataclass(frozen=True)
class AnnotatorStats:
    """One annotator as the admin pages show them."""

    id: int
    source: AnnotatorSource
    external_id: str
    n_labels: int
    labels_by_source: dict[LabelSource, int]
    #: Agreement with gold tasks, 0..1 (None: no gold task scored yet).
    gold_agreement: float | None
    n_gold_scored: int
    #: Agreement with the others on shared trajectories, 0..1 (None: never labelled alongside).
    agreement_with_others: float | None
    #: Trajectories they labelled that someone else labelled too.
    n_shared: int
    median_seconds_per_video: float | None
    n_sessions: int
    platform: PlatformIds
    first_seen: dt.datetime
    last_seen: dt.datetime | None
    banned_at: dt.datetime | None
    banned_by: str | None

    @property
    def banned(self) -> bool:
        return self.banned_at is not None


@dataclass(frozen=True)
class RecentSubmission:
    """One of an annotator's submissions, for their page."""

    id: int
    trajectory_id: str
    source: LabelSource
    created_at: dt.datetime
    excluded: bool
    gold_agreement: float | None
    n_segments: int
    #: Their score of the trajectory (1, 3, 5; None without segments).
    score: int | None


def _score_of_segments() -> ColumnElement[int]:
    """A submission's score: the minimum of its segments' scores (an aggregate)."""
    return func.min(
        case(
            *(
                (LabelSegment.label == SegmentLabel(label), score)
                for label, score in LABEL_SCORE.items()
            ),
        )
    )


def submission_scores(
    session: Session,
    where: Sequence[ColumnElement[bool]] = (),
    *,
    trajectories_of: Collection[int] | None = None,
) -> list[tuple[int, str, int]]:
    """``(annotator_id, trajectory_id, score)`` of every submission with segments matching
    ``where`` (on ``LabelSubmission`` joined to ``Annotator``), in id order; with
    ``trajectories_of``, only on trajectories those annotators labelled. One query."""
    query = (
        select(LabelSubmission.annotator_id, LabelSubmission.trajectory_id, _score_of_segments())
        .join(LabelSegment, LabelSegment.submission_id == LabelSubmission.id)
        .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
        .where(*where)
        .group_by(LabelSubmission.id, LabelSubmission.annotator_id, LabelSubmission.trajectory_id)
        .order_by(LabelSubmission.id)
    )
    if trajectories_of is not None:
        query = query.where(
            LabelSubmission.trajectory_id.in_(
                select(LabelSubmission.trajectory_id).where(
                    LabelSubmission.annotator_id.in_(trajectories_of)
                )
            )
        )
    return [(int(a), str(t), int(s)) for a, t, s in session.execute(query)]


def _by_trajectory(scores: Sequence[tuple[int, str, int]]) -> dict[str, list[tuple[int, float]]]:
    grouped: dict[str, list[tuple[int, float]]] = {}
    for annotator_id, trajectory_id, score in scores:
        grouped.setdefault(trajectory_id, []).append((annotator_id, float(score)))
    return grouped


def agreement(
    session: Session,
    where: Sequence[ColumnElement[bool]] = (),
    *,
    annotator_ids: Collection[int] | None = None,
) -> dict[int, float]:
    """Each annotator's agreement with the others over the submissions matching ``where``
    (:func:`planit.reliability.agreement_with_others`, the others' median); with
    ``annotator_ids``, only theirs. Absent: never labelled alongside anyone."""
    scores = submission_scores(session, where, trajectories_of=annotator_ids)
    values = reliability.agreement_with_others(_by_trajectory(scores).values())
    if annotator_ids is None:
        return values
    return {a: v for a, v in values.items() if a in annotator_ids}


def learning_weights(session: Session, where: Sequence[ColumnElement[bool]]) -> dict[int, float]:
    """The weight of each annotator with a submission matching ``where``
    (:func:`planit.reliability.learning_weights`): gold agreement where they have gold
    scores, agreement with the others over those submissions otherwise, else the default."""
    gold = {
        int(a): (float(r) if n and r is not None else None)
        for a, r, n in session.execute(
            select(Annotator.id, Annotator.reliability, Annotator.n_gold_scored).where(
                Annotator.id.in_(
                    select(LabelSubmission.annotator_id)
                    .join(Annotator, Annotator.id == LabelSubmission.annotator_id)
                    .where(*where)
                )
            )
        )
    }
    return reliability.learning_weights(gold, agreement(session, where))


def _filter(ban: BanFilter) -> list[ColumnElement[bool]]:
    if ban is BanFilter.banned:
        return [Annotator.banned_at.is_not(None)]
    if ban is BanFilter.active:
        return [Annotator.banned_at.is_(None)]
    return []


def _page_query(ban: BanFilter, sort: SortKey) -> Select[Annotator, int]:
    counts = (
        select(LabelSubmission.annotator_id, func.count().label("n"))
        .group_by(LabelSubmission.annotator_id)
        .subquery()
    )
    n_labels: ColumnElement[int] = func.coalesce(counts.c.n, 0)
    query: Select[Annotator, int] = (
        select(Annotator, n_labels)
        .outerjoin(counts, counts.c.annotator_id == Annotator.id)
        .where(*_filter(ban))
    )
    if sort is SortKey.gold:
        # Those without gold last (portable: no NULLS LAST).
        order: list[ColumnElement[Any]] = [
            Annotator.reliability.is_(None),
            Annotator.reliability.desc(),
            n_labels.desc(),
        ]
    else:
        order = [n_labels.desc(), Annotator.reliability.is_(None), Annotator.reliability.desc()]
    return query.order_by(*order, Annotator.id)


def list_annotators(
    session: Session,
    *,
    ban: BanFilter = BanFilter.all,
    sort: SortKey = SortKey.labels,
    page: int = 1,
    per_page: int = 50,
) -> Page[AnnotatorStats]:
    """One page (1-based) of annotators with their stats, filtered and sorted."""
    total = session.scalar(select(func.count()).select_from(Annotator).where(*_filter(ban))) or 0
    rows = session.execute(
        _page_query(ban, sort).offset((page - 1) * per_page).limit(per_page)
    ).all()
    return Page(_stats(session, [(a, int(n)) for a, n in rows]), total, page, per_page)


def annotator_stats(session: Session, annotator_id: int) -> AnnotatorStats:
    """One annotator's stats; NotFound if there is none."""
    annotator = session.get(Annotator, annotator_id)
    if annotator is None:
        raise NotFound(f"no annotator {annotator_id}")
    n = session.scalar(
        select(func.count())
        .select_from(LabelSubmission)
        .where(LabelSubmission.annotator_id == annotator_id)
    )
    return _stats(session, [(annotator, int(n or 0))])[0]


def _stats(session: Session, rows: Sequence[tuple[Annotator, int]]) -> list[AnnotatorStats]:
    ids = [a.id for a, _ in rows]
    if not ids:
        return []
    by_source: dict[int, dict[LabelSource, int]] = {}
    newest: dict[int, dt.datetime] = {}
    for annotator_id, source, n, last in session.execute(
        select(
            LabelSubmission.annotator_id,
            LabelSubmission.source,
            func.count(),
            func.max(LabelSubmission.created_at),
        )
        .where(LabelSubmission.annotator_id.in_(ids))
        .group_by(LabelSubmission.annotator_id, LabelSubmission.source)
    ):
        by_source.setdefault(annotator_id, {})[source] = int(n)
        if annotator_id not in newest or last > newest[annotator_id]:
            newest[annotator_id] = last
    sessions: dict[int, list[tuple[str | None, str | None, str | None]]] = {}
    for annotator_id, study, platform_session, platform_assignment in session.execute(
        select(
            LabelingSession.annotator_id,
            LabelingSession.study_id,
            LabelingSession.platform_session_id,
            LabelingSession.platform_assignment_id,
        ).where(LabelingSession.annotator_id.in_(ids))
    ):
        sessions.setdefault(annotator_id, []).append((study, platform_session, platform_assignment))
    seconds: dict[int, list[float]] = {}
    for annotator_id, reserved, submitted in session.execute(
        select(Assignment.annotator_id, Assignment.reserved_at, Assignment.submitted_at).where(
            Assignment.annotator_id.in_(ids),
            Assignment.status == AssignmentStatus.submitted,
            Assignment.submitted_at.is_not(None),
        )
    ):
        if submitted is not None:
            seconds.setdefault(annotator_id, []).append((submitted - reserved).total_seconds())
    scores = submission_scores(session, [LabelSubmission.excluded.is_(False)], trajectories_of=ids)
    grouped = _by_trajectory(scores)
    agreed = reliability.agreement_with_others(grouped.values())
    shared: dict[int, int] = {}
    for labels in grouped.values():
        if len(labels) > 1:
            for annotator_id in {a for a, _ in labels}:
                shared[annotator_id] = shared.get(annotator_id, 0) + 1
    out = []
    for annotator, n_labels in rows:
        last_seen = max(
            (t for t in (annotator.last_seen_at, newest.get(annotator.id)) if t is not None),
            default=None,
        )
        times = seconds.get(annotator.id)
        out.append(
            AnnotatorStats(
                id=annotator.id,
                source=annotator.source,
                external_id=annotator.external_id,
                n_labels=n_labels,
                labels_by_source=by_source.get(annotator.id, {}),
                gold_agreement=annotator.reliability if annotator.n_gold_scored else None,
                n_gold_scored=annotator.n_gold_scored,
                agreement_with_others=agreed.get(annotator.id),
                n_shared=shared.get(annotator.id, 0),
                median_seconds_per_video=statistics.median(times) if times else None,
                n_sessions=len(sessions.get(annotator.id, [])),
                platform=_platform_ids(sessions.get(annotator.id, [])),
                first_seen=annotator.created_at,
                last_seen=last_seen,
                banned_at=annotator.banned_at,
                banned_by=annotator.banned_by,
            )
        )
    return out


def _platform_ids(rows: Sequence[tuple[str | None, str | None, str | None]]) -> PlatformIds:
    studies, sessions, assignments = (
        sorted({value for value in (row[i] for row in rows) if value}) for i in range(3)
    )
    return PlatformIds(
        studies[:MAX_PLATFORM_IDS],
        sessions[:MAX_PLATFORM_IDS],
        assignments[:MAX_PLATFORM_IDS],
        len(studies),
        len(sessions),
        len(assignments),
    )


def recent_submissions(
    session: Session, annotator_id: int, *, limit: int = 50
) -> list[RecentSubmission]:
    """The annotator's newest ``limit`` submissions, newest first, with their scores."""
    n_segments = func.count(LabelSegment.id)
    rows = session.execute(
        select(
            LabelSubmission.id,
            LabelSubmission.trajectory_id,
            LabelSubmission.source,
            LabelSubmission.created_at,
            LabelSubmission.excluded,
            LabelSubmission.gold_agreement,
            n_segments,
            _score_of_segments(),
        )
        .outerjoin(LabelSegment, LabelSegment.submission_id == LabelSubmission.id)
        .where(LabelSubmission.annotator_id == annotator_id)
        .group_by(LabelSubmission.id)
        .order_by(LabelSubmission.id.desc())
        .limit(limit)
    ).all()
    return [
        RecentSubmission(
            id=r[0],
            trajectory_id=r[1],
            source=r[2],
            created_at=r[3],
            excluded=r[4],
            gold_agreement=r[5],
            n_segments=int(r[6]),
            score=None if r[7] is None else int(r[7]),
        )
        for r in rows
    ]


def ban(
    session: Session, annotator_id: int, *, by: str, now: dt.datetime | None = None
) -> Annotator:
    """Ban an annotator: no new tasks, their live reservations expired, their labels left
    out of the next learning run (kept, never deleted). NotFound, or Conflict if banned."""
    annotator = _get(session, annotator_id)
    if annotator.banned_at is not None:
        raise Conflict(
            f"annotator {annotator_id} is already banned (by {annotator.banned_by or '?'})"
        )
    assignment.lock_annotator(session, annotator_id)  # no task for them while this is written
    now = now or utcnow()
    annotator.banned_at = now
    annotator.banned_by = by[:100]
    session.execute(
        update(Assignment)
        .where(
            Assignment.annotator_id == annotator_id,
            Assignment.status == AssignmentStatus.reserved,
        )
        .values(status=AssignmentStatus.expired)
        .execution_options(synchronize_session=False)
    )
    session.flush()
    return annotator


def unban(session: Session, annotator_id: int) -> Annotator:
    """Lift a ban: new tasks again, and their labels count from the next learning run on.
    NotFound, or Conflict if the annotator is not banned."""
    annotator = _get(session, annotator_id)
    if annotator.banned_at is None:
        raise Conflict(f"annotator {annotator_id} is not banned")
    annotator.banned_at = None
    annotator.banned_by = None
    session.flush()
    return annotator


def _get(session: Session, annotator_id: int) -> Annotator:
    annotator = session.get(Annotator, annotator_id)
    if annotator is None:
        raise NotFound(f"no annotator {annotator_id}")
    return annotator
