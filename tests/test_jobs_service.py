"""The queue's statements on a real database: enqueue, claim, leases, retries, singletons."""

from __future__ import annotations

import datetime as dt
import threading

import pytest
from sqlalchemy import select, update
from sqlalchemy.exc import IntegrityError

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus, utcnow
from app.services import jobs


def _enqueue(factory: SessionFactory, kind: str = "ping", **payload: object) -> int | None:
    with transaction(factory) as session:
        return jobs.enqueue(session, kind, payload)


def _enqueue_one(factory: SessionFactory, **payload: object) -> int:
    job_id = _enqueue(factory, "ping", **payload)
    assert job_id is not None
    return job_id


def _claim(factory: SessionFactory, owner: str = "w1", lease_s: float = 30.0) -> jobs.ClaimedJob:
    with transaction(factory) as session:
        job = jobs.claim_next(session, owner=owner, lease_s=lease_s)
    assert job is not None
    return job


def _job(factory: SessionFactory, job_id: int) -> Job:
    with factory() as session:
        return session.get_one(Job, job_id)


def test_enqueue_claim_complete(session_factory: SessionFactory) -> None:
    job_id = _enqueue(session_factory, note="hello")
    claimed = _claim(session_factory)
    assert (claimed.id, claimed.kind, claimed.payload, claimed.attempts) == (
        job_id,
        "ping",
        {"note": "hello"},
        1,
    )
    with transaction(session_factory) as session:
        assert jobs.claim_next(session, owner="w2", lease_s=30) is None
        assert jobs.complete(session, claimed, {"pong": True})
    row = _job(session_factory, claimed.id)
    assert row.status is JobStatus.done
    assert row.result == {"pong": True}
    assert row.lease_owner is None
    assert row.finished_at is not None


def test_enqueue_rolls_back_with_its_transaction(session_factory: SessionFactory) -> None:
    class Boom(Exception):
        pass

    def enqueue_then_fail() -> None:
        with transaction(session_factory) as session:
            jobs.enqueue(session, "ping")
            raise Boom

    with pytest.raises(Boom):
        enqueue_then_fail()
    with session_factory() as session:
        assert session.scalars(select(Job)).all() == []


def test_unknown_kind_is_refused(session_factory: SessionFactory) -> None:
    with (
        pytest.raises(jobs.UnknownJobKind, match="known: " + ", ".join(sorted(jobs.JOB_SPECS))),
        session_factory() as session,
    ):
        jobs.enqueue(session, "no-such-kind")


def test_priority_then_age(session_factory: SessionFactory) -> None:
    first = _enqueue(session_factory)
    second = _enqueue(session_factory)
    with transaction(session_factory) as session:
        session.execute(update(Job).where(Job.id == second).values(priority=5))
    assert _claim(session_factory).id == second
    assert _claim(session_factory).id == first


def test_run_after_delays_a_job(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        jobs.enqueue(session, "ping", run_after=utcnow() + dt.timedelta(hours=1))
    with transaction(session_factory) as session:
        assert jobs.claim_next(session, owner="w1", lease_s=30) is None


def test_failure_retries_with_backoff_then_fails(session_factory: SessionFactory) -> None:
    job_id = _enqueue_one(session_factory)
    with transaction(session_factory) as session:
        session.execute(update(Job).where(Job.id == job_id).values(max_attempts=2))
    first = _claim(session_factory)
    with transaction(session_factory) as session:
        assert jobs.fail(session, first, "boom 1", retry_delay_s=3600) is JobStatus.queued
    row = _job(session_factory, first.id)
    assert row.status is JobStatus.queued
    assert row.last_error == "boom 1"
    assert row.run_after > utcnow() + dt.timedelta(minutes=59)
    with transaction(session_factory) as session:
        assert jobs.claim_next(session, owner="w1", lease_s=30) is None  # backing off
        session.execute(update(Job).where(Job.id == job_id).values(run_after=utcnow()))
    second = _claim(session_factory)
    assert second.attempts == 2
    assert second.is_last_attempt
    with transaction(session_factory) as session:
        assert jobs.fail(session, second, "boom 2", retry_delay_s=0) is JobStatus.failed
    row = _job(session_factory, job_id)
    assert (row.status, row.attempts, row.last_error) == (JobStatus.failed, 2, "boom 2")


def test_retry_delay_doubles_and_caps() -> None:
    delays = [jobs.retry_delay_s(n, base_s=2, max_s=20) for n in range(1, 6)]
    assert delays == [2, 4, 8, 16, 20]


def test_expired_lease_is_reclaimed(session_factory: SessionFactory) -> None:
    _enqueue(session_factory)
    lost = _claim(session_factory, owner="dead", lease_s=30)
    with transaction(session_factory) as session:
        assert jobs.claim_next(session, owner="w2", lease_s=30) is None
        # The dead worker's lease runs out.
        session.execute(update(Job).values(lease_expires_at=utcnow() - dt.timedelta(seconds=1)))
    taken = _claim(session_factory, owner="w2")
    assert (taken.id, taken.attempts) == (lost.id, 2)
    with transaction(session_factory) as session:
        assert not jobs.renew_lease(session, lost, 30)
        assert not jobs.complete(session, lost)
        assert jobs.complete(session, taken)
    assert _job(session_factory, lost.id).status is JobStatus.done


def test_expired_last_attempt_fails_instead_of_running(session_factory: SessionFactory) -> None:
    job_id = _enqueue_one(session_factory)
    with transaction(session_factory) as session:
        session.execute(update(Job).where(Job.id == job_id).values(max_attempts=1))
    _claim(session_factory, owner="dead")
    with transaction(session_factory) as session:
        session.execute(update(Job).values(lease_expires_at=utcnow() - dt.timedelta(seconds=1)))
        assert jobs.claim_next(session, owner="w2", lease_s=30) is None
    row = _job(session_factory, job_id)
    assert row.status is JobStatus.failed
    assert row.last_error is not None
    assert "worker running it stopped" in row.last_error


def test_renew_extends_the_lease(session_factory: SessionFactory) -> None:
    _enqueue(session_factory)
    claimed = _claim(session_factory, lease_s=1)
    before = _job(session_factory, claimed.id).lease_expires_at
    with transaction(session_factory) as session:
        assert jobs.renew_lease(session, claimed, 600)
    after = _job(session_factory, claimed.id).lease_expires_at
    assert before is not None
    assert after is not None
    assert after - before > dt.timedelta(minutes=9)


def test_release_does_not_count_the_attempt(session_factory: SessionFactory) -> None:
    _enqueue(session_factory)
    claimed = _claim(session_factory)
    with transaction(session_factory) as session:
        assert jobs.release(session, claimed)
    row = _job(session_factory, claimed.id)
    assert (row.status, row.attempts, row.lease_owner) == (JobStatus.queued, 0, None)
    assert _claim(session_factory).attempts == 1


def test_singleton_lock_key(session_factory: SessionFactory) -> None:
    first = _enqueue(session_factory, exclusive="learn")
    assert first is not None
    assert _enqueue(session_factory, exclusive="learn") is None
    assert _enqueue(session_factory, exclusive="other") is not None
    claimed = _claim(session_factory)
    assert claimed.id == first
    assert _enqueue(session_factory, exclusive="learn") is None  # running counts too
    with transaction(session_factory) as session:
        jobs.complete(session, claimed)
    assert _enqueue(session_factory, exclusive="learn") is not None  # done frees the key


def test_singleton_is_enforced_by_the_database(session_factory: SessionFactory) -> None:
    _enqueue(session_factory, exclusive="learn")
    now = utcnow()
    with pytest.raises(IntegrityError), transaction(session_factory) as session:
        session.add(
            Job(kind="ping", payload={}, max_attempts=1, lock_key="ping:learn", run_after=now)
        )


def test_concurrent_singleton_enqueues(session_factory: SessionFactory) -> None:
    barrier = threading.Barrier(8)
    results: list[int | None] = []
    lock = threading.Lock()

    def enqueue_once() -> None:
        barrier.wait()
        job_id = _enqueue(session_factory, exclusive="learn")
        with lock:
            results.append(job_id)

    threads = [threading.Thread(target=enqueue_once) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert sum(r is not None for r in results) == 1
    with session_factory() as session:
        active = session.scalars(
            select(Job).where(Job.status.in_([JobStatus.queued, JobStatus.running]))
        ).all()
    assert len(active) == 1


def test_count_by_status(session_factory: SessionFactory) -> None:
    _enqueue(session_factory)
    _enqueue(session_factory)
    done = _claim(session_factory)
    with transaction(session_factory) as session:
        jobs.complete(session, done)
        counts = jobs.count_by_status(session)
    assert counts == {
        JobStatus.queued: 1,
        JobStatus.running: 0,
        JobStatus.done: 1,
        JobStatus.failed: 0,
    }
