"""What the admin dashboard counts and lists (docs/admin-pages.md); read-only queries.

Every number is one aggregate query on the tables; nothing is cached, so the
overview is exactly the database at the moment it was asked.
"""

from __future__ import annotations

import datetime as dt

from sqlalchemy import Select, distinct, func, select
from sqlalchemy.orm import Session

from app.models import (
    Annotator,
    Environment,
    EnvironmentCategory,
    Job,
    JobStatus,
    LabelSource,
    LabelSubmission,
    ModelVersion,
    Trajectory,
    Video,
    utcnow,
)
from app.schemas.admin import HourOfLabels, OverviewOut, RenderProgress
from app.services import jobs
from app.services.paging import Page
from app.services.world import is_navigation

#: Hours the labels-per-hour chart covers, the current one included.
LABEL_HOURS = 48
RENDER_KIND = "render_video"


def overview(session: Session, *, now: dt.datetime | None = None) -> OverviewOut:
    """Counts of rooms, manipulation scenes, trajectories (held-object paths included),
    videos, labels, annotators, jobs, workers, models."""
    now = now or utcnow()
    job_counts = jobs.count_by_status(session)
    label_counts = dict.fromkeys((s.value for s in LabelSource), 0)
    for source, n in session.execute(
        select(LabelSubmission.source, func.count()).group_by(LabelSubmission.source)
    ).all():
        label_counts[source.value] = n
    annotator_counts = {
        source.value: n
        for source, n in session.execute(
            select(Annotator.source, func.count())
            .group_by(Annotator.source)
            .order_by(Annotator.source)
        ).all()
    }
    n_trajectories = _count(session, select(func.count()).select_from(Trajectory))
    current = session.scalar(select(ModelVersion.id).where(ModelVersion.is_current))
    return OverviewOut(
        generated_at=now,
        rooms=_count(session, select(func.count()).select_from(Environment).where(is_navigation())),
        scenes=_count(
            session,
            select(func.count())
            .select_from(Environment)
            .where(Environment.category == EnvironmentCategory.manipulation),
        ),
        trajectories=n_trajectories,
        labels=label_counts,
        annotators=annotator_counts,
        jobs={status.value: n for status, n in job_counts.items()},
        workers_alive=workers_alive(session, now=now),
        model_versions=_count(session, select(func.count()).select_from(ModelVersion)),
        current_model_id=current,
        active=job_counts[JobStatus.queued] + job_counts[JobStatus.running] > 0,
        render=render_progress(session, n_trajectories),
        labels_per_hour=labels_per_hour(session, now=now),
    )


def render_progress(session: Session, n_trajectories: int | None = None) -> RenderProgress:
    """Videos rendered against trajectories, and the ``render_video`` jobs by status."""
    render_counts = dict(
        session.execute(
            select(Job.status, func.count()).where(Job.kind == RENDER_KIND).group_by(Job.status)
        ).all()
    )
    if n_trajectories is None:
        n_trajectories = _count(session, select(func.count()).select_from(Trajectory))
    return RenderProgress(
        trajectories=n_trajectories,
        rendered=_count(session, select(func.count()).select_from(Video)),
        queued=render_counts.get(JobStatus.queued, 0),
        running=render_counts.get(JobStatus.running, 0),
        failed=renders_failed(session),
    )


def renders_failed(session: Session) -> int:
    """Trajectories without a video whose ``render_video`` job failed (or was cancelled).

    A failure that a later render made good does not count: only trajectories
    still lacking their ``videos`` row do.
    """
    trajectory_id = Job.payload["trajectory_id"].as_string()
    return _count(
        session,
        select(func.count(distinct(trajectory_id))).where(
            Job.kind == RENDER_KIND,
            Job.status == JobStatus.failed,
            trajectory_id.not_in(select(Video.trajectory_id)),
        ),
    )


def workers_alive(session: Session, *, now: dt.datetime | None = None) -> int:
    """Distinct lease owners of running jobs whose lease has not expired.

    Workers keep no heartbeat row of their own, so an idle worker is not seen:
    this counts the workers busy right now, which is what the jobs table knows.
    """
    now = now or utcnow()
    return _count(
        session,
        select(func.count(distinct(Job.lease_owner))).where(
            Job.status == JobStatus.running, Job.lease_expires_at > now
        ),
    )


def labels_per_hour(session: Session, *, now: dt.datetime | None = None) -> list[HourOfLabels]:
    """Label submissions per hour and source over the last :data:`LABEL_HOURS` hours.

    The timestamps are bucketed here rather than in SQL: hour truncation is
    spelled differently on SQLite and PostgreSQL, and 48 hours of labels are
    few enough rows to read (two small columns each).
    """
    now = now or utcnow()
    current_hour = now.replace(minute=0, second=0, microsecond=0)
    start = current_hour - dt.timedelta(hours=LABEL_HOURS - 1)
    buckets = [
        HourOfLabels(hour=start + dt.timedelta(hours=i), crowd=0, simulated=0, imported=0)
        for i in range(LABEL_HOURS)
    ]
    rows = session.execute(
        select(LabelSubmission.created_at, LabelSubmission.source).where(
            LabelSubmission.created_at >= start
        )
    ).all()
    for created_at, source in rows:
        index = int((created_at - start) // dt.timedelta(hours=1))
        if 0 <= index < LABEL_HOURS:
            bucket = buckets[index]
            setattr(bucket, source.value, getattr(bucket, source.value) + 1)
    return buckets


def list_jobs(
    session: Session,
    *,
    status: JobStatus | None = None,
    kind: str | None = None,
    page: int = 1,
    per_page: int = 50,
) -> Page[Job]:
    """Jobs matching ``status`` and ``kind`` (``None``: any), page ``page`` (1-based),
    newest first."""
    where = []
    if status is not None:
        where.append(Job.status == status)
    if kind is not None:
        where.append(Job.kind == kind)
    total = _count(session, select(func.count()).select_from(Job).where(*where))
    rows = session.scalars(
        select(Job)
        .where(*where)
        .order_by(Job.id.desc())
        .offset((page - 1) * per_page)
        .limit(per_page)
    ).all()
    return Page(rows=rows, total=total, page=page, per_page=per_page)


def job_kinds(session: Session) -> list[str]:
    """Every kind the queue knows, and any other kind found in the table, sorted."""
    stored = set(session.scalars(select(Job.kind).distinct()))
    return sorted(stored | set(jobs.JOB_SPECS))


def _count(session: Session, stmt: Select[int]) -> int:
    return int(session.scalar(stmt) or 0)
