"""trajectory_loads: exact under every writer, read in index order, no global lock on PostgreSQL."""

from __future__ import annotations

import datetime as dt
import threading
from collections import Counter
from concurrent.futures import ThreadPoolExecutor

import pytest
from sqlalchemy import Engine, delete, func, select, text, update

from app.db import SessionFactory, trajectory_rank, transaction
from app.models import (
    Assignment,
    AssignmentStatus,
    GoldSegment,
    LabelSource,
    LabelSubmission,
    SegmentLabel,
    TrajectoryLoad,
    Video,
)
from app.services import annotator_stats, assignment
from app.services.assignment import AssignmentPolicy
from tests.crowd_fixtures import (
    add_annotator,
    add_submission,
    load_session,
    next_task,
    open_session,
    seed_trajectories,
    submit_task,
)

T0 = dt.datetime(2026, 12, 1, 12, 0, tzinfo=dt.UTC)
POLICY = AssignmentPolicy(target=3, gold_rate=0.0, reservation_s=60.0)


def _stored(factory: SessionFactory) -> dict[str, tuple[int, bool, bool]]:
    """What trajectory_loads holds: load, is_gold, has_video per trajectory."""
    with factory() as session:
        rows = session.execute(
            select(
                TrajectoryLoad.trajectory_id,
                TrajectoryLoad.load,
                TrajectoryLoad.is_gold,
                TrajectoryLoad.has_video,
            )
        )
        return {tid: (load, gold, video) for tid, load, gold, video in rows}


def _recounted(factory: SessionFactory, ids: list[str]) -> dict[str, tuple[int, bool, bool]]:
    """The same, counted from the tables it summarises."""
    with factory() as session:
        labelled = Counter(
            session.scalars(
                select(LabelSubmission.trajectory_id).where(
                    LabelSubmission.excluded.is_(False),
                    LabelSubmission.source == LabelSource.crowd,
                )
            )
        )
        live = Counter(
            session.scalars(
                select(Assignment.trajectory_id).where(
                    Assignment.status == AssignmentStatus.reserved
                )
            )
        )
        gold = set(session.scalars(select(GoldSegment.trajectory_id)))
        video = set(session.scalars(select(Video.trajectory_id)))
    return {t: (labelled[t] + live[t], t in gold, t in video) for t in ids}


def _next(factory: SessionFactory, session_id: int, now: dt.datetime = T0) -> Assignment | None:
    return next_task(factory, session_id, POLICY, now)


def _submit(
    factory: SessionFactory, session_id: int, task: Assignment, now: dt.datetime = T0
) -> None:
    submit_task(factory, session_id, task, now)


def test_every_trigger_exists_at_head(engine: Engine) -> None:
    """A later migration that recreates a table on SQLite drops its triggers: this notices."""
    with engine.connect() as conn:
        if engine.dialect.name == "sqlite":
            names = conn.scalars(
                text("SELECT name FROM sqlite_master WHERE type = 'trigger'")
            ).all()
            assert len([n for n in names if n.startswith("trajectory_loads_")]) == 13
        else:
            tables = conn.scalars(
                text(
                    "SELECT c.relname FROM pg_trigger t JOIN pg_class c ON c.oid = t.tgrelid "
                    "WHERE t.tgname LIKE 'trajectory_loads_on_%' AND c.relnamespace = "
                    "current_schema()::regnamespace"
                )
            ).all()
            assert sorted(tables) == sorted(
                ["trajectories", "assignments", "label_submissions", "videos", "gold_segments"]
            )


def test_rank_is_the_same_in_sql_and_python(session_factory: SessionFactory) -> None:
    ids = seed_trajectories(session_factory, 5)
    with session_factory() as session:
        rows = session.execute(select(TrajectoryLoad.trajectory_id, TrajectoryLoad.rank)).all()
        ranks = dict(rows)
    assert ranks == {t: trajectory_rank(t) for t in ids}
    assert all(0 <= r < 2**60 for r in ranks.values())


def test_the_load_stays_exact_under_every_writer(session_factory: SessionFactory) -> None:
    """Hand-out, expiry, late and on-time submission, exclusion, imports, gold, video, ban."""
    ids = seed_trajectories(session_factory, 6, n_gold=1, with_video=False)

    def check() -> None:
        assert _stored(session_factory) == _recounted(session_factory, ids)

    check()
    with transaction(session_factory) as session:  # videos for all but the last
        session.add_all(
            Video(
                trajectory_id=tid,
                path=f"v/{tid}.webm",
                fps=10.0,
                duration_s=2.1,
                n_frames=21,
                width=160,
                height=120,
                codec="vp8",
                size_bytes=1,
                sha256="0" * 64,
            )
            for tid in ids[:-1]
        )
    check()
    sessions = [open_session(session_factory, f"w{i}", n_tasks=3)[0] for i in range(4)]
    tasks = [_next(session_factory, sid) for sid in sessions]
    assert all(t is not None for t in tasks)
    check()
    first = tasks[0]
    assert first is not None
    _submit(session_factory, sessions[0], first)  # on time: a reservation becomes a label
    check()
    # Two minutes later the other three have expired; the next hand-out marks them.
    later = T0 + dt.timedelta(seconds=120)
    again = _next(session_factory, sessions[0], later)
    assert again is not None
    check()
    late = tasks[1]
    assert late is not None
    _submit(session_factory, sessions[1], late, later)  # a late answer to an expired task
    check()
    annotator = add_annotator(session_factory, "importer")
    imported = add_submission(
        session_factory, annotator, ids[2], [(0.0, 1.0, "bad")], source=LabelSource.imported
    )
    crowd = add_submission(session_factory, annotator, ids[3], [(0.0, 1.0, "bad")])
    check()
    with transaction(session_factory) as session:
        session.execute(
            update(LabelSubmission).where(LabelSubmission.id == crowd).values(excluded=True)
        )
    check()
    with transaction(session_factory) as session:
        session.execute(
            update(LabelSubmission)
            .where(LabelSubmission.id == imported)
            .values(source=LabelSource.crowd, trajectory_id=ids[4])
        )
    check()
    with transaction(session_factory) as session:
        session.execute(delete(LabelSubmission).where(LabelSubmission.id == imported))
        session.add(
            GoldSegment(trajectory_id=ids[0], start_s=0.0, end_s=1.0, label=SegmentLabel.bad)
        )
    check()
    with transaction(session_factory) as session:
        session.execute(delete(GoldSegment).where(GoldSegment.trajectory_id == ids[-1]))
        session.execute(delete(Video).where(Video.trajectory_id == ids[0]))
    check()
    banned = load_session(session_factory, sessions[0]).annotator_id
    with transaction(session_factory) as session:
        annotator_stats.ban(session, banned, by="admin", now=later)
    check()
    with transaction(session_factory) as session:  # deleting a session cascades its tasks
        session.execute(delete(Assignment).where(Assignment.session_id == sessions[2]))
    check()


def test_the_hand_out_reads_the_index_in_order(session_factory: SessionFactory) -> None:
    seed_trajectories(session_factory, 3)
    with session_factory() as session:
        dialect = session.get_bind().dialect
        if dialect.name != "sqlite":
            pytest.skip("the plan is checked on SQLite; PostgreSQL plans by its statistics")
        for gold, below in ((False, 3), (True, None)):
            query = assignment.hand_out_query(gold=gold, capped=below is not None)
            query = query.params(annotator_id=1, below=below)
            sql = str(query.compile(dialect=dialect, compile_kwargs={"literal_binds": True}))
            rows = session.execute(text(f"EXPLAIN QUERY PLAN {sql}")).all()
            plan = " | ".join(str(r[-1]) for r in rows)
            assert "ix_trajectory_loads_handout" in plan, plan
            assert "TEMP B-TREE" not in plan, plan  # no sort: the index gives the order


def _postgresql_only(factory: SessionFactory) -> None:
    with factory() as session:
        if session.get_bind().dialect.name != "postgresql":
            pytest.skip("row locks and SKIP LOCKED are PostgreSQL's; SQLite hands out serially")


def test_concurrent_hand_outs_keep_the_load_exact(session_factory: SessionFactory) -> None:
    """40 annotators at once over 10 trajectories, K = 3; then all submit or expire at once."""
    _postgresql_only(session_factory)
    ids = seed_trajectories(session_factory, 10)
    sessions = [open_session(session_factory, f"c{i:02d}", n_tasks=2)[0] for i in range(40)]
    start = threading.Barrier(len(sessions))

    def take(sid: int) -> Assignment | None:
        start.wait()
        return _next(session_factory, sid)

    with ThreadPoolExecutor(len(sessions)) as pool:
        tasks = list(pool.map(take, sessions))
    given = [t for t in tasks if t is not None]
    assert len(given) == 30  # 10 x K = 3 slots, and nothing past K
    loads = Counter(t.trajectory_id for t in given)
    assert loads == dict.fromkeys(ids, 3)
    assert _stored(session_factory) == _recounted(session_factory, ids)

    # Half submit on time while the other half's reservations expire, all at once.
    later = T0 + dt.timedelta(seconds=120)
    pairs = [(sid, t) for sid, t in zip(sessions, tasks, strict=True) if t is not None]
    go = threading.Barrier(len(pairs))

    def finish(job: tuple[int, tuple[int, Assignment]]) -> None:
        i, (sid, task) = job
        go.wait()
        if i % 2:
            _submit(session_factory, sid, task)
        else:
            _next(session_factory, sid, later)

    with ThreadPoolExecutor(len(pairs)) as pool:
        list(pool.map(finish, enumerate(pairs)))
    with transaction(session_factory) as session:
        assignment.expire_reservations(session, later)
    # (late answers to tasks expired meanwhile may take a trajectory past K: they are kept)
    assert _stored(session_factory) == _recounted(session_factory, ids)


def test_a_hand_out_does_not_wait_for_another_in_flight(session_factory: SessionFactory) -> None:
    """The old code took one advisory lock: a second annotator waited for the first's commit."""
    _postgresql_only(session_factory)
    seed_trajectories(session_factory, 4)
    first, _ = open_session(session_factory, "first")
    second, _ = open_session(session_factory, "second")
    pool = ThreadPoolExecutor(1)
    try:
        with transaction(session_factory) as held:  # stays open while the other asks
            labeling = held.merge(load_session(session_factory, first))
            task = assignment.next_assignment(held, labeling, POLICY, T0)
            assert task is not None
            other = pool.submit(_next, session_factory, second).result(timeout=10)
            assert other is not None
            assert other.trajectory_id != task.trajectory_id
    finally:
        pool.shutdown()  # after the first transaction ended, so a waiting thread is let go


def test_one_annotator_asking_twice_at_once_gets_one_task(session_factory: SessionFactory) -> None:
    _postgresql_only(session_factory)
    seed_trajectories(session_factory, 4)
    sid, _ = open_session(session_factory, "double")
    both = threading.Barrier(8)

    def take(_: int) -> int | None:
        both.wait()
        task = _next(session_factory, sid)
        return None if task is None else task.id

    with ThreadPoolExecutor(8) as pool:
        got = set(pool.map(take, range(8)))
    assert len(got) == 1
    with session_factory() as session:
        n = session.scalar(select(func.count()).select_from(Assignment))
    assert n == 1
