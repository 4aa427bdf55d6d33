"""Job payloads are checked against their kind's model: at enqueue, and again in the handler.

And a worker asked to stop gives a long data job back at its next progress report
instead of running it to the end (docs/architecture.md, "Shutdown").
"""

from __future__ import annotations

import threading
from typing import Any

import pytest
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import Environment, Job, JobStatus, utcnow
from app.services import admin_data, jobs
from app.services.errors import Invalid
from app.services.job_payloads import MAX_ROOMS
from app.settings import Settings
from worker.handlers import HANDLERS
from worker.runner import Handler, JobCancelled, JobContext, Worker

#: Every payload the code's enqueue call sites send (and the tests' pings), with its kind.
VALID: list[tuple[str, dict[str, Any]]] = [
    ("ping", {}),
    ("ping", {"note": "hello"}),
    ("ping", {"exclusive": "learn", "sleep_s": 0.05}),
    ("ping", {"sleep_s": 3.0, "append_to": "/tmp/runs.txt", "fail_attempts": 1}),
    ("learn", {}),
    ("render_video", {"trajectory_id": "bedroom-s0-000-t00"}),
    ("evaluate_model", {"model_version_id": 7}),
    ("generate_rooms", {"bedrooms": MAX_ROOMS, "living_rooms": 0, "seed": 3}),
    ("generate_rooms", {"bedrooms": 1}),
    ("sample_trajectories", {"per_env": 20, "seed": 0}),
    ("import_dataset", {"path": "exported"}),
    ("export_dataset", {"path": "exported/2024"}),
]

#: (kind, payload, what the message must say).
INVALID: list[tuple[str, dict[str, Any], str]] = [
    (
        "generate_rooms",
        {"bedrooms": 1_000_000_000, "living_rooms": 0, "seed": 9},
        "generate_rooms payload: bedrooms: Input should be less than or equal to 100",
    ),
    ("generate_rooms", {"living_rooms": -1}, "generate_rooms payload: living_rooms: "),
    ("generate_rooms", {"bedroms": 1}, "generate_rooms payload: bedroms: unknown key"),
    ("generate_rooms", {"bedrooms": "many"}, "generate_rooms payload: bedrooms: "),
    ("sample_trajectories", {"seed": 1}, "sample_trajectories payload: per_env: required"),
    ("sample_trajectories", {"per_env": 10_000}, "sample_trajectories payload: per_env: "),
    ("render_video", {"trajectory_id": "../etc"}, "render_video payload: trajectory_id: "),
    ("evaluate_model", {"model_version_id": 0}, "evaluate_model payload: model_version_id: "),
    ("import_dataset", {"path": ""}, "import_dataset payload: path: "),
    ("learn", {"now": True}, "learn payload: now: unknown key"),
    ("ping", {"sleep_s": 1e9}, "ping payload: sleep_s: "),
]


def _count_jobs(factory: SessionFactory) -> int:
    with factory() as session:
        return int(session.scalar(select(func.count()).select_from(Job)) or 0)


@pytest.mark.parametrize(("kind", "payload"), VALID)
def test_valid_payloads_are_queued_as_given(
    session_factory: SessionFactory, kind: str, payload: dict[str, Any]
) -> None:
    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, kind, payload)
    assert job_id is not None
    with session_factory() as session:
        assert session.get_one(Job, job_id).payload == payload


@pytest.mark.parametrize(("kind", "payload", "message"), INVALID)
def test_invalid_payloads_are_refused_at_enqueue(
    session_factory: SessionFactory, kind: str, payload: dict[str, Any], message: str
) -> None:
    with transaction(session_factory) as session, pytest.raises(Invalid) as raised:
        jobs.enqueue(session, kind, payload)
    assert str(raised.value).startswith(message)
    assert raised.value.field == message.split(": ")[1]
    assert _count_jobs(session_factory) == 0


def test_the_admin_form_and_the_job_share_their_bound(session_factory: SessionFactory) -> None:
    with transaction(session_factory) as session:
        assert admin_data.start_generate(session, MAX_ROOMS, 0, 5) is not None
    with transaction(session_factory) as session, pytest.raises(Invalid, match="bedrooms"):
        admin_data.start_generate(session, MAX_ROOMS + 1, 0, 6)


def _queue_unchecked(factory: SessionFactory, kind: str, payload: dict[str, Any]) -> int:
    """A job row as one queued before payloads were checked (or written by hand)."""
    now = utcnow()
    spec = jobs.JOB_SPECS[kind]
    with transaction(factory) as session:
        job = Job(
            kind=kind,
            payload=payload,
            max_attempts=spec.max_attempts,
            run_after=now,
            created_at=now,
            updated_at=now,
        )
        session.add(job)
        session.flush()
        return job.id


def _run(settings: Settings, factory: SessionFactory, handlers: dict[str, Handler]) -> None:
    Worker(settings=settings, session_factory=factory, handlers=handlers, worker_id="t").run(
        exit_when_idle=True
    )


@pytest.mark.parametrize(("kind", "payload", "message"), INVALID)
def test_a_queued_invalid_payload_fails_for_good_before_any_work(
    settings: Settings,
    session_factory: SessionFactory,
    kind: str,
    payload: dict[str, Any],
    message: str,
) -> None:
    job_id = _queue_unchecked(session_factory, kind, payload)
    _run(settings, session_factory, HANDLERS)
    with session_factory() as session:
        job = session.get_one(Job, job_id)
        assert (job.status, job.attempts) == (JobStatus.failed, 1)
        assert job.last_error is not None
        assert job.last_error.startswith(message)
        assert "Traceback" not in job.last_error
        stored = session.scalar(select(func.count()).select_from(Environment))
    assert stored == 0


def test_a_stopping_worker_gives_a_long_job_back_at_its_next_progress_report(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with transaction(session_factory) as session:
        job_id = jobs.enqueue(session, "generate_rooms", {"bedrooms": 3, "seed": 1})

    def stopped_while_running(ctx: JobContext) -> Any:
        worker.request_stop()  # what the first SIGTERM does
        return HANDLERS["generate_rooms"](ctx)

    worker = Worker(
        settings=settings,
        session_factory=session_factory,
        handlers={"generate_rooms": stopped_while_running},
        worker_id="t",
    )
    assert worker.run(exit_when_idle=True) == 1
    with session_factory() as session:
        job = session.get_one(Job, job_id)
        assert (job.status, job.attempts, job.lease_owner) == (JobStatus.queued, 0, None)
        assert session.scalar(select(func.count()).select_from(Environment)) == 0


def test_the_last_progress_report_never_cancels(
    settings: Settings, session_factory: SessionFactory
) -> None:
    with transaction(session_factory) as session:
        jobs.enqueue(session, "ping", {})
    with transaction(session_factory) as session:
        claimed = jobs.claim_next(session, owner="me", lease_s=60)
    assert claimed is not None
    stop = threading.Event()
    stop.set()
    ctx = JobContext(claimed, settings, session_factory, "me", threading.Event(), stop)
    assert ctx.progress(1, 1) is True
    with pytest.raises(JobCancelled, match="cancelled: the worker is stopping"):
        ctx.progress(0, 1)
