"""Which trajectory an annotator labels next.

The policy (see docs/crowd.md):

- A trajectory's *load* is its crowd labels so far (submissions not excluded;
  simulated and imported labels do not count toward K) plus the reservations
  in flight (handed out, not submitted, not expired). Only
  trajectories with a rendered video are handed out, and none with a load of
  ``target`` (K labels) or more.
- The annotator gets the trajectory of least load among those they were never
  given (whatever became of it) and never labelled; ties go to a fixed pseudo-random
  order of trajectory ids, so sessions mix rooms and every annotator fills the
  same gaps first. This keeps loads within one of each other: no trajectory gets
  its (n+1)th label while another still has fewer than n, unless the annotator
  asking has already labelled every trajectory of least load (then they get the
  least loaded of the rest rather than nothing).
- Gold trajectories (those with expert segments) form a pool of their own, not
  capped by K; a session's tasks are gold at ``gold_rate`` exactly, on positions
  spread by a per-session offset so annotators cannot count their way to them.
- A banned annotator (``Annotator.banned_at``) gets no new task:
  :func:`next_assignment` raises :class:`AnnotatorBanned`. Banning expired their
  live reservations (``annotator_stats.ban``, under the same lock).
- A reservation lasts ``reservation_s``; an expired one returns its trajectory
  to the pool. Its annotator may still submit it late (the label is kept).
- Sessions started from one client address hold at most
  ``max_reservations_per_address`` live reservations together (0: no cap);
  beyond it :func:`next_assignment` raises :class:`ReservationCapReached` (a 429)
  rather than reserve, so one address cannot take the pool.

Choosing is serialised: SQLite's ``BEGIN IMMEDIATE`` already makes every
transaction a writer, and on PostgreSQL a transaction-scoped advisory lock does
the same for this one decision, so two annotators asking at once never both
take the last free slot.
"""

from __future__ import annotations

import datetime as dt
import hashlib
import math
from collections.abc import Sequence
from dataclasses import dataclass

from sqlalchemy import exists, func, select, text, update
from sqlalchemy.orm import Session

from app.models import (
    Annotator,
    Assignment,
    AssignmentStatus,
    GoldSegment,
    LabelingSession,
    LabelSource,
    LabelSubmission,
    Trajectory,
    Video,
)
from app.services.annotators import tasks_done
from app.services.errors import Forbidden, RateLimited


class AnnotatorBanned(Forbidden):
    """The annotator was banned by an admin: they get no new task."""


#: pg_advisory_xact_lock key of the assignment decision ("PLAN" in ASCII).
ASSIGNMENT_LOCK_KEY = 0x504C414E


@dataclass(frozen=True)
class Candidate:
    """A trajectory the annotator could be given, with its load."""

    trajectory_id: str
    load: int
    is_gold: bool


class ReservationCapReached(RateLimited):
    """Sessions from this client address already hold the most live reservations allowed."""


@dataclass(frozen=True)
class AssignmentPolicy:
    target: int
    gold_rate: float
    reservation_s: float
    #: Live reservations of sessions from one client address at most; 0: no cap.
    max_reservations_per_address: int = 0


def unit_hash(key: str) -> float:
    """A stable pseudo-random number in [0, 1) for ``key``."""
    digest = hashlib.sha256(key.encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2**64


def is_gold_slot(session_id: int, position: int, rate: float) -> bool:
    """Whether task ``position`` (0-based) of a session is a gold task.

    Over any ``n`` consecutive positions, ``floor(n * rate)`` or ``ceil(n * rate)``
    of them are gold; where they fall depends on the session.
    """
    offset = unit_hash(f"gold-offset:{session_id}")
    return math.floor((position + 1) * rate + offset) > math.floor(position * rate + offset)


def choose(candidates: Sequence[Candidate], *, want_gold: bool, target: int) -> Candidate | None:
    """The candidate of least load in the wanted pool.

    A gold slot with no gold left takes a regular trajectory; a regular slot with
    none left gets nothing (every trajectory has its K labels: the crowd is done).
    """

    def least_loaded(pool: list[Candidate]) -> Candidate | None:
        return min(pool, key=lambda c: (c.load, unit_hash(c.trajectory_id)), default=None)

    regular = least_loaded([c for c in candidates if not c.is_gold and c.load < target])
    if not want_gold:
        return regular
    return least_loaded([c for c in candidates if c.is_gold]) or regular


def expire_reservations(session: Session, now: dt.datetime) -> int:
    """Mark reservations past their expiry as expired; returns how many."""
    result = session.execute(
        update(Assignment)
        .where(Assignment.status == AssignmentStatus.reserved, Assignment.expires_at <= now)
        .values(status=AssignmentStatus.expired)
        .execution_options(synchronize_session=False)
    )
    return result.rowcount or 0  # type: ignore[attr-defined]


def current_assignment(session: Session, labeling: LabelingSession) -> Assignment | None:
    """The session's live reservation, if it holds one (a reload shows the same video)."""
    return session.scalars(
        select(Assignment).where(
            Assignment.session_id == labeling.id,
            Assignment.status == AssignmentStatus.reserved,
        )
    ).first()


def candidates(session: Session, annotator_id: int) -> list[Candidate]:
    """Every trajectory with a video that ``annotator_id`` has never been given nor labelled."""
    labels = (
        select(LabelSubmission.trajectory_id, func.count().label("n"))
        .where(
            LabelSubmission.excluded.is_(False),
            LabelSubmission.source == LabelSource.crowd,
        )
        .group_by(LabelSubmission.trajectory_id)
        .subquery()
    )
    live = (
        select(Assignment.trajectory_id, func.count().label("n"))
        .where(Assignment.status == AssignmentStatus.reserved)
        .group_by(Assignment.trajectory_id)
        .subquery()
    )
    seen = (
        select(LabelSubmission.trajectory_id)
        .where(LabelSubmission.annotator_id == annotator_id)
        .union(select(Assignment.trajectory_id).where(Assignment.annotator_id == annotator_id))
    )
    is_gold = exists().where(GoldSegment.trajectory_id == Trajectory.id)
    rows = session.execute(
        select(
            Trajectory.id,
            func.coalesce(labels.c.n, 0) + func.coalesce(live.c.n, 0),
            is_gold,
        )
        .join(Video, Video.trajectory_id == Trajectory.id)
        .outerjoin(labels, labels.c.trajectory_id == Trajectory.id)
        .outerjoin(live, live.c.trajectory_id == Trajectory.id)
        .where(Trajectory.id.not_in(seen))
    )
    return [Candidate(tid, int(load), bool(gold)) for tid, load, gold in rows]


def serialise(session: Session) -> None:
    """Hold the assignment decision's lock until the transaction ends (PostgreSQL; SQLite
    transactions are writers already), so no task is handed out meanwhile."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": ASSIGNMENT_LOCK_KEY})


def next_assignment(
    session: Session, labeling: LabelingSession, policy: AssignmentPolicy, now: dt.datetime
) -> Assignment | None:
    """The session's current task, reserving a new one if it holds none.

    None when the session has all its tasks or no trajectory is available now;
    :class:`AnnotatorBanned` (a 403) when an admin banned its annotator.
    """
    serialise(session)
    banned_at = session.scalar(
        select(Annotator.banned_at).where(Annotator.id == labeling.annotator_id)
    )
    if banned_at is not None:
        raise AnnotatorBanned(
            "an administrator has stopped handing tasks to this annotator: "
            "there are no more tasks for you"
        )
    expire_reservations(session, now)
    held = current_assignment(session, labeling)
    if held is not None:
        return held
    position = tasks_done(session, labeling)
    if position >= labeling.n_tasks:
        return None
    check_address_cap(session, labeling, policy.max_reservations_per_address, now)
    want_gold = is_gold_slot(labeling.id, position, policy.gold_rate)
    chosen = choose(
        candidates(session, labeling.annotator_id), want_gold=want_gold, target=policy.target
    )
    if chosen is None:
        return None
    assignment = Assignment(
        session_id=labeling.id,
        annotator_id=labeling.annotator_id,
        trajectory_id=chosen.trajectory_id,
        position=position,
        is_gold=chosen.is_gold,
        status=AssignmentStatus.reserved,
        reserved_at=now,
        expires_at=now + dt.timedelta(seconds=policy.reservation_s),
    )
    session.add(assignment)
    session.flush()
    return assignment


def check_address_cap(
    session: Session, labeling: LabelingSession, cap: int, now: dt.datetime
) -> None:
    """Raise :class:`ReservationCapReached` if sessions from ``labeling``'s address hold
    ``cap`` live reservations already (no cap when 0 or the address is unknown).

    Called under the assignment lock (:func:`serialise`), so concurrent hand-outs
    from one address cannot all pass it. ``Retry-After`` is when the first of
    those reservations expires.
    """
    if cap <= 0 or labeling.address_hash is None:
        return
    live = (
        select(func.count(), func.min(Assignment.expires_at))
        .select_from(Assignment)
        .join(LabelingSession, LabelingSession.id == Assignment.session_id)
        .where(
            LabelingSession.address_hash == labeling.address_hash,
            Assignment.status == AssignmentStatus.reserved,
            Assignment.expires_at > now,
        )
    )
    n_live, first_expiry = session.execute(live).one()
    if n_live < cap:
        return
    wait = 60.0 if first_expiry is None else (_aware(first_expiry) - now).total_seconds()
    raise ReservationCapReached(
        f"sessions from your network address already hold {n_live} unfinished tasks, "
        f"the most allowed at once; label or let them expire, then retry",
        retry_after_s=math.ceil(wait),
    )


def _aware(moment: dt.datetime) -> dt.datetime:
    # SQLite hands back naive datetimes; they are UTC.
    return moment if moment.tzinfo is not None else moment.replace(tzinfo=dt.UTC)
