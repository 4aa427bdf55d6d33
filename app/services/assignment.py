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
- Under ``active`` (``PLANIT_CROWD_ASSIGNMENT=active``, :attr:`AssignmentPolicy.active`)
  the regular pool goes by least ``load + band`` instead, ties by the same rank.
  ``band`` (``trajectory_loads.band``, 0 the most informative, 0..B-1) is set by
  the learn job from the current model's informativeness scores; it is 0 for
  every trajectory until a model has scored them, and then the order is the
  balanced one exactly (cold start). The guarantees, relaxed (tested in
  ``tests/test_active_assignment.py``):

  - a trajectory of band b and load l is handed out before any of
    ``load + band > l + b``, except to an annotator who was already given it;
  - relaxed balance: no trajectory of band b' gets its (n+1)th label while
    another of band b that the annotator may take has fewer than n + b' - b
    (so fewer than n - (B - 1); B = 1 is the balanced statement);
  - exploration floor: while a trajectory of band b waits for its first label,
    no trajectory is handed out at a load above b, so it is handed out within
    ``min(b + 1, K) * (N - 1) + 1`` regular hand-outs that do not expire
    (N regular trajectories; at most B * N);
  - no repeats, the K ceiling, the gold pool and rate, reservations and their
    expiry, the address cap, bans and the concurrency below: unchanged (only
    the regular pool's ORDER BY differs).
- Gold trajectories (those with expert segments) form a pool of their own, not
  capped by K; a session's tasks are gold at ``gold_rate`` exactly, on positions
  spread by a per-session offset so annotators cannot count their way to them.
- A banned annotator (``Annotator.banned_at``) gets no new task:
  :func:`next_assignment` raises :class:`AnnotatorBanned`. Banning expired their
  live reservations (``annotator_stats.ban``, holding the annotator's row lock).
- A reservation lasts ``reservation_s``; an expired one returns its trajectory
  to the pool. Its annotator may still submit it late (the label is kept).
- Sessions started from one client address hold at most
  ``max_reservations_per_address`` live reservations together (0: no cap);
  beyond it :func:`next_assignment` raises :class:`ReservationCapReached` (a 429)
  rather than reserve, so one address cannot take the pool.

The loads live in ``trajectory_loads`` (one row per trajectory, kept exact by
database triggers in the writer's transaction, migration 0007), so a hand-out
is one LIMIT-ed scan of the index ``(has_video, is_gold, load, rank)`` that
skips the few trajectories this annotator has seen: its cost does not grow with
the number of trajectories. Under ``active`` it scans ``(has_video, is_gold,
load + band, rank)`` (``ix_trajectory_loads_active``) the same way; the K cap is
then a filter on the scan, which also passes over trajectories at K whose
``load + band`` is below the one it hands out (few until most have K labels).

Concurrency: SQLite's ``BEGIN IMMEDIATE`` makes every transaction a writer, so
hand-outs are serial there. On PostgreSQL nothing global is locked: a hand-out
locks its annotator's row (so one annotator's sessions, a double request and a
ban are serialised), and takes the chosen trajectory's load row with
``FOR UPDATE SKIP LOCKED``; two annotators asking at once take different rows,
so none is taken past K. Expiry skips rows that others hold, too.
"""

from __future__ import annotations

import datetime as dt
import functools
import hashlib
import math
import time
from dataclasses import dataclass

from sqlalchemy import (
    BindParameter,
    ColumnElement,
    Integer,
    Select,
    and_,
    bindparam,
    exists,
    func,
    select,
    text,
    true,
    update,
)
from sqlalchemy.orm import Session
from sqlalchemy.sql.dml import Update

from app.models import (
    Annotator,
    Assignment,
    AssignmentStatus,
    LabelingSession,
    LabelSubmission,
    TrajectoryLoad,
)
from app.services.core_dml import insert_persistent, table_of
from app.services.errors import Forbidden, RateLimited
from app.settings import Settings


class AnnotatorBanned(Forbidden):
    """The annotator was banned by an admin: they get no new task."""


#: Most expired reservations one call of :func:`expire_reservations` takes on PostgreSQL.
EXPIRY_BATCH = 500
#: On PostgreSQL, how often a hand-out looks again when every candidate is locked ...
LOCKED_RETRIES = 20
#: ... after pauses of this many seconds times the attempt (2.1 s in all).
LOCKED_PAUSE_S = 0.01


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
    #: The active order for the regular pool (``PLANIT_CROWD_ASSIGNMENT=active``): least
    #: ``load + band`` first rather than least ``load``.
    active: bool = False


def policy_of(settings: Settings) -> AssignmentPolicy:
    """The hand-out policy the settings describe (the address cap only with rate limits on)."""
    return AssignmentPolicy(
        target=settings.crowd_labels_per_trajectory,
        gold_rate=settings.crowd_gold_rate,
        reservation_s=settings.crowd_reservation_s,
        active=settings.crowd_assignment == "active",
        max_reservations_per_address=settings.crowd_max_reservations_per_address
        if settings.rate_limits
        else 0,
    )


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


@functools.cache
def _expire_statement() -> Update:
    """Expire every reservation due at ``:now`` (SQLite: the transaction is the writer).

    On the table, not the entity: plain Core (app.services.core_dml)."""
    assignments = table_of(Assignment)
    return (
        update(assignments)
        .where(
            assignments.c.status == AssignmentStatus.reserved,
            assignments.c.expires_at <= bindparam("now", type_=assignments.c.expires_at.type),
        )
        .values(status=AssignmentStatus.expired)
    )


def expire_reservations(session: Session, now: dt.datetime) -> int:
    """Mark reservations past their expiry as expired; returns how many.

    On PostgreSQL it takes only reservations and load rows no other transaction
    holds (``SKIP LOCKED``), and never waits: a reservation held elsewhere is
    left for a later call (until then it still counts as load).
    """
    if not _is_postgresql(session):
        result = session.execute(_expire_statement(), {"now": now})
        return result.rowcount or 0  # type: ignore[attr-defined]
    due = and_(Assignment.status == AssignmentStatus.reserved, Assignment.expires_at <= now)
    rows = session.execute(
        select(Assignment.id, Assignment.trajectory_id)
        .where(due)
        .limit(EXPIRY_BATCH)
        .with_for_update(skip_locked=True)
    ).all()
    if not rows:
        return 0
    held = set(
        session.scalars(
            select(TrajectoryLoad.trajectory_id)
            .where(TrajectoryLoad.trajectory_id.in_({r.trajectory_id for r in rows}))
            .with_for_update(skip_locked=True)
        )
    )
    ids = [r.id for r in rows if r.trajectory_id in held]
    if not ids:
        return 0
    result = session.execute(
        update(Assignment)
        .where(Assignment.id.in_(ids))
        .values(status=AssignmentStatus.expired)
        .execution_options(synchronize_session=False)
    )
    return result.rowcount or 0  # type: ignore[attr-defined]


def current_assignment(session: Session, labeling: LabelingSession) -> Assignment | None:
    """The session's live reservation, if it holds one (a reload shows the same video)."""
    return session_tasks(session, labeling)[0]


@functools.cache
def _session_tasks_query() -> Select[Assignment, int]:
    return (
        select(Assignment, func.count().over())
        .where(
            Assignment.session_id == bindparam("session_id", type_=Integer),
            Assignment.status.in_([AssignmentStatus.reserved, AssignmentStatus.submitted]),
        )
        .order_by(Assignment.status != AssignmentStatus.reserved, Assignment.id)
        .limit(1)
    )


def session_tasks(session: Session, labeling: LabelingSession) -> tuple[Assignment | None, int]:
    """The session's live reservation (if any) and how many of its tasks are submitted.

    One statement for both: the hand-out needs both on every call.
    """
    rows = session.execute(_session_tasks_query(), {"session_id": labeling.id}).first()
    if rows is None:
        return None, 0
    first, n_total = rows
    if first.status is AssignmentStatus.reserved:
        return first, int(n_total) - 1  # a session holds at most one reservation
    return None, int(n_total)


def _unseen(annotator_id: int | BindParameter[int]) -> ColumnElement[bool]:
    """The load row's trajectory was never given to nor labelled by ``annotator_id``."""
    given = exists().where(
        Assignment.annotator_id == annotator_id,
        Assignment.trajectory_id == TrajectoryLoad.trajectory_id,
    )
    labelled = exists().where(
        LabelSubmission.annotator_id == annotator_id,
        LabelSubmission.trajectory_id == TrajectoryLoad.trajectory_id,
    )
    return and_(~given, ~labelled)


def candidates(session: Session, annotator_id: int) -> list[Candidate]:
    """Every trajectory with a video that ``annotator_id`` has never been given nor labelled."""
    rows = session.execute(
        select(TrajectoryLoad.trajectory_id, TrajectoryLoad.load, TrajectoryLoad.is_gold)
        .where(TrajectoryLoad.has_video == true(), _unseen(annotator_id))
        .order_by(TrajectoryLoad.load, TrajectoryLoad.rank)
    )
    return [Candidate(tid, int(load), bool(gold)) for tid, load, gold in rows]


def active_key() -> ColumnElement[int]:
    """``load + band``: the active order's key, the very expression of the index
    ``ix_trajectory_loads_active`` (SQLite uses an expression index only for the
    same expression)."""
    return TrajectoryLoad.load + TrajectoryLoad.band


@functools.cache
def hand_out_query(
    *, gold: bool, capped: bool, lock: bool = False, active: bool = False
) -> Select[str, int]:
    """The least-loaded trajectory of the gold or the regular pool that an annotator may take.

    Parameters ``annotator_id`` and, when ``capped``, ``below``: only trajectories
    with a video and a load under ``below`` count; ties go by ``rank``. One
    LIMIT-ed scan of ``ix_trajectory_loads_handout`` in index order that skips
    the trajectories the annotator has seen. With ``active`` the regular pool
    goes by least ``load + band`` instead, a scan of ``ix_trajectory_loads_active``
    (the gold pool is not scored: it keeps the balanced order). With ``lock``
    (PostgreSQL) the row is locked ``FOR UPDATE SKIP LOCKED``, so one another
    transaction holds is passed over. Built once per combination (building is
    most of its cost).
    """
    stmt = select(TrajectoryLoad.trajectory_id, TrajectoryLoad.load).where(
        TrajectoryLoad.has_video == true(),
        TrajectoryLoad.is_gold == gold,
        _unseen(bindparam("annotator_id", type_=Integer)),
    )
    by_key = active and not gold
    if capped:
        below = bindparam("below", type_=Integer)
        # In the active order the cap is a filter on the scan: written ``load + 0`` it
        # cannot be a range on ix_trajectory_loads_handout, which SQLite would rather
        # take and then sort every row under the cap.
        capped_load = TrajectoryLoad.load + 0 if by_key else TrajectoryLoad.load
        stmt = stmt.where(capped_load < below)
    first = active_key() if by_key else TrajectoryLoad.load
    stmt = stmt.order_by(first, TrajectoryLoad.rank).limit(1)
    if lock:
        stmt = stmt.with_for_update(of=TrajectoryLoad, skip_locked=True)
    return stmt


def least_loaded(
    session: Session,
    annotator_id: int,
    *,
    gold: bool,
    below: int | None,
    lock: bool = False,
    active: bool = False,
) -> Candidate | None:
    """Run :func:`hand_out_query` for ``annotator_id`` under the cap ``below`` (None: none)."""
    stmt = hand_out_query(gold=gold, capped=below is not None, lock=lock, active=active)
    params = {"annotator_id": annotator_id, "below": below}
    row = session.execute(stmt, params).first()
    return None if row is None else Candidate(row.trajectory_id, int(row.load), gold)


def _take(
    session: Session, annotator_id: int, *, want_gold: bool, target: int, active: bool
) -> Candidate | None:
    """The trajectory to hand out, its load row locked on PostgreSQL.

    A gold slot with no gold left takes a regular trajectory; a regular slot with
    none left gets nothing (every trajectory has its K labels: the crowd is done).
    When every candidate is locked by hand-outs in flight, it looks again after
    a short pause (they commit within milliseconds) rather than wait on a lock.
    """
    lock = _is_postgresql(session)
    pools: list[tuple[bool, int | None]] = [(False, target)]
    if want_gold:
        pools.insert(0, (True, None))
    for attempt in range(LOCKED_RETRIES + 1):
        for gold, below in pools:
            chosen = least_loaded(
                session, annotator_id, gold=gold, below=below, lock=lock, active=active
            )
            if chosen is not None:
                return chosen
        if not lock or not any(
            least_loaded(session, annotator_id, gold=gold, below=below, active=active)
            for gold, below in pools
        ):
            return None  # nothing left, locked or not
        time.sleep(LOCKED_PAUSE_S * (attempt + 1))
    return None


def lock_annotator(session: Session, annotator_id: int) -> dt.datetime | None:
    """Lock the annotator's row until the transaction ends (PostgreSQL; SQLite
    transactions are writers already) and return its ``banned_at``.

    Hand-outs take it, so one annotator's concurrent requests and sessions never
    both take a task, and :func:`app.services.annotator_stats.ban` takes it, so
    no task is handed to them while the ban is written.
    """
    return session.scalar(
        _banned_at_query(lock=_is_postgresql(session)), {"annotator_id": annotator_id}
    )


@functools.cache
def _banned_at_query(*, lock: bool) -> Select[dt.datetime | None]:
    stmt = select(Annotator.banned_at).where(
        Annotator.id == bindparam("annotator_id", type_=Integer)
    )
    return stmt.with_for_update() if lock else stmt


def _is_postgresql(session: Session) -> bool:
    return session.get_bind().dialect.name == "postgresql"


def next_assignment(
    session: Session, labeling: LabelingSession, policy: AssignmentPolicy, now: dt.datetime
) -> Assignment | None:
    """The session's current task, reserving a new one if it holds none.

    None when the session has all its tasks or no trajectory is available now;
    :class:`AnnotatorBanned` (a 403) when an admin banned its annotator.
    """
    return hand_out(session, labeling, policy, now)[0]


def hand_out(
    session: Session, labeling: LabelingSession, policy: AssignmentPolicy, now: dt.datetime
) -> tuple[Assignment | None, int]:
    """:func:`next_assignment`, with the number of the session's tasks submitted."""
    if lock_annotator(session, labeling.annotator_id) is not None:
        raise AnnotatorBanned(
            "an administrator has stopped handing tasks to this annotator: "
            "there are no more tasks for you"
        )
    expire_reservations(session, now)
    held, position = session_tasks(session, labeling)
    if held is not None:
        return held, position
    if position >= labeling.n_tasks:
        return None, position
    check_address_cap(session, labeling, policy.max_reservations_per_address, now)
    want_gold = is_gold_slot(labeling.id, position, policy.gold_rate)
    chosen = _take(
        session,
        labeling.annotator_id,
        want_gold=want_gold,
        target=policy.target,
        active=policy.active,
    )
    if chosen is None:
        return None, position
    # One Core INSERT ... RETURNING gives the persistent row, without the ORM's flush
    # or bulk-insert machinery (app.services.core_dml).
    assignment = insert_persistent(
        session,
        Assignment,
        {
            "session_id": labeling.id,
            "annotator_id": labeling.annotator_id,
            "trajectory_id": chosen.trajectory_id,
            "position": position,
            "is_gold": chosen.is_gold,
            "status": AssignmentStatus.reserved,
            "reserved_at": now,
            "expires_at": now + dt.timedelta(seconds=policy.reservation_s),
        },
    )
    return assignment, position


def check_address_cap(
    session: Session, labeling: LabelingSession, cap: int, now: dt.datetime
) -> None:
    """Raise :class:`ReservationCapReached` if sessions from ``labeling``'s address hold
    ``cap`` live reservations already (no cap when 0 or the address is unknown).

    On PostgreSQL it takes a transaction-scoped advisory lock keyed on the
    address hash first, so concurrent hand-outs from one address (different
    annotators hold different row locks) count one after another and cannot all
    pass it; other addresses are not held up. SQLite transactions are writers
    already. ``Retry-After`` is when the first of those reservations expires.
    """
    if cap <= 0 or labeling.address_hash is None:
        return
    if _is_postgresql(session):
        # 63 bits of the (already keyed, hex) address hash: a bigint lock id of its own.
        key = int(labeling.address_hash[:16], 16) >> 1
        session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": key})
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
