"""Real ``planit worker`` processes sharing one database: no job lost, none run twice."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import Job, JobStatus
from app.services import jobs
from app.settings import Settings
from tests.helpers import REPO_ROOT, planit_command, settings_env

pytestmark = pytest.mark.slow

Spawn = Callable[..., subprocess.Popen[bytes]]


@pytest.fixture
def spawn(settings: Settings, tmp_path: Path) -> Iterator[Spawn]:
    """Start ``planit`` child processes with the test's settings; kill leftovers at the end."""
    children: list[subprocess.Popen[bytes]] = []

    def start(*args: str, name: str) -> subprocess.Popen[bytes]:
        with (tmp_path / f"{name}.log").open("wb") as log:
            child = subprocess.Popen(
                planit_command(*args),
                env=settings_env(settings),
                cwd=REPO_ROOT,
                stdout=log,
                stderr=subprocess.STDOUT,
            )
        children.append(child)
        return child

    yield start
    for child in children:
        if child.poll() is None:
            child.kill()
        child.wait()


def _wait(predicate: Callable[[], bool], *, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s}s waiting for {what}")
        time.sleep(0.05)


def _enqueue_many(factory: SessionFactory, n: int, **payload: object) -> list[int]:
    with transaction(factory) as session:
        ids = [jobs.enqueue(session, "ping", payload) for _ in range(n)]
    return [i for i in ids if i is not None]


def _job(factory: SessionFactory, job_id: int) -> Job:
    with factory() as session:
        return session.get_one(Job, job_id)


def _runs(path: Path) -> list[tuple[int, str, int]]:
    if not path.exists():
        return []
    rows = [line.split() for line in path.read_text().splitlines()]
    return [(int(job), worker, int(attempt)) for job, worker, attempt in rows]


def test_four_workers_run_every_job_exactly_once(
    session_factory: SessionFactory, spawn: Spawn, tmp_path: Path
) -> None:
    runs = tmp_path / "runs.txt"
    ids = _enqueue_many(session_factory, 200, sleep_s=0.03, append_to=str(runs))
    workers = [spawn("worker", "--id", f"w{i}", "--exit-when-idle", name=f"w{i}") for i in range(4)]
    for worker in workers:
        assert worker.wait(timeout=180) == 0

    with session_factory() as session:
        statuses = Counter(session.scalars(select(Job.status)).all())
        attempts = set(session.scalars(select(Job.attempts)).all())
    assert statuses == {JobStatus.done: 200}
    assert attempts == {1}
    executions = Counter(job for job, _, _ in _runs(runs))
    assert sorted(executions) == sorted(ids)
    assert set(executions.values()) == {1}
    by_worker = Counter(worker for _, worker, _ in _runs(runs))
    assert len(by_worker) >= 2, f"the work was not shared: {by_worker}"


def test_a_killed_workers_job_is_finished_by_another(
    session_factory: SessionFactory, spawn: Spawn, tmp_path: Path
) -> None:
    runs = tmp_path / "runs.txt"
    (job_id,) = _enqueue_many(session_factory, 1, sleep_s=3.0, append_to=str(runs))
    doomed = spawn("worker", "--id", "doomed", name="doomed")
    _wait(
        lambda: _job(session_factory, job_id).lease_owner == "doomed",
        timeout_s=30,
        what="the first worker to claim the job",
    )
    survivor = spawn("worker", "--id", "survivor", name="survivor")
    doomed.send_signal(signal.SIGKILL)
    doomed.wait()

    _wait(
        lambda: _job(session_factory, job_id).status is JobStatus.done,
        timeout_s=60,
        what="the survivor to finish the job after the lease expired",
    )
    row = _job(session_factory, job_id)
    assert row.attempts == 2
    assert row.result is not None
    assert row.result["worker"] == "survivor"
    assert _runs(runs) == [(job_id, "survivor", 2)]

    survivor.send_signal(signal.SIGTERM)
    assert survivor.wait(timeout=30) == 0


def test_sigterm_finishes_the_current_job(session_factory: SessionFactory, spawn: Spawn) -> None:
    (job_id,) = _enqueue_many(session_factory, 1, sleep_s=2.0)
    worker = spawn("worker", "--id", "polite", name="polite")
    _wait(
        lambda: _job(session_factory, job_id).status is JobStatus.running,
        timeout_s=30,
        what="the job to start",
    )
    worker.send_signal(signal.SIGTERM)
    assert worker.wait(timeout=30) == 0
    row = _job(session_factory, job_id)
    assert (row.status, row.attempts) == (JobStatus.done, 1)


def test_second_signal_releases_the_current_job(
    session_factory: SessionFactory, spawn: Spawn
) -> None:
    (job_id,) = _enqueue_many(session_factory, 1, sleep_s=30.0)
    worker = spawn("worker", "--id", "hasty", name="hasty")
    _wait(
        lambda: _job(session_factory, job_id).status is JobStatus.running,
        timeout_s=30,
        what="the job to start",
    )
    worker.send_signal(signal.SIGTERM)
    time.sleep(0.3)
    worker.send_signal(signal.SIGTERM)
    assert worker.wait(timeout=30) == 0
    row = _job(session_factory, job_id)
    assert (row.status, row.attempts, row.lease_owner) == (JobStatus.queued, 0, None)


def _has_started(log: Path) -> Callable[[], bool]:
    return lambda: log.exists() and "started for kinds" in log.read_text()


ENQUEUE_LOOP = """
import sys, time
from app.db import build_engine, build_session_factory, transaction
from app.services import jobs
from app.settings import Settings
factory = build_session_factory(build_engine(Settings(), name="enqueuer"))
queued = 0
for _ in range(int(sys.argv[1])):
    with transaction(factory) as session:
        queued += jobs.enqueue(session, "ping", {"exclusive": "learn", "sleep_s": 0.05}) is not None
    time.sleep(0.01)
print(queued)
"""


def test_singleton_never_has_two_active(
    session_factory: SessionFactory, spawn: Spawn, settings: Settings, tmp_path: Path
) -> None:
    workers = [spawn("worker", "--id", f"w{i}", name=f"w{i}") for i in range(2)]
    for i in range(2):
        _wait(_has_started(tmp_path / f"w{i}.log"), timeout_s=60, what="the workers to start")
    most_active = 0
    sampling = threading.Event()

    def sample() -> None:
        nonlocal most_active
        while not sampling.is_set():
            with session_factory() as session:
                active = session.scalar(
                    select(func.count())
                    .select_from(Job)
                    .where(
                        Job.lock_key == "ping:learn",
                        Job.status.in_([JobStatus.queued, JobStatus.running]),
                    )
                )
            most_active = max(most_active, active or 0)
            time.sleep(0.005)

    sampler = threading.Thread(target=sample)
    sampler.start()
    enqueuers = [
        subprocess.Popen(
            [sys.executable, "-c", ENQUEUE_LOOP, "60"],
            env=settings_env(settings),
            cwd=REPO_ROOT,
            stdout=subprocess.PIPE,
            text=True,
        )
        for _ in range(3)
    ]
    queued = 0
    for enqueuer in enqueuers:
        out, _ = enqueuer.communicate(timeout=120)
        assert enqueuer.returncode == 0
        queued += int(out.strip())

    def drained() -> bool:
        with session_factory() as session:
            return jobs.count_by_status(session)[JobStatus.queued] == 0

    _wait(
        drained,
        timeout_s=60,
        what="the queue to drain",
    )
    sampling.set()
    sampler.join()
    for worker in workers:
        worker.send_signal(signal.SIGTERM)
        assert worker.wait(timeout=30) == 0

    assert most_active == 1
    with session_factory() as session:
        done = session.scalar(select(func.count()).select_from(Job).where(Job.status == "done"))
    assert done == queued
    assert 2 <= queued < 180, "the enqueuers should both succeed and be refused"
