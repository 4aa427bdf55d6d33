"""The admin's data page: what it counts, and the jobs its forms queue (docs/admin-pages.md).

Each ``start_*`` function checks what it can cheaply check before queuing (rooms
of that seed already stored, nothing to sample, a folder outside the datasets
folder) and raises :class:`Conflict` or :class:`Invalid` with the reason, so
the admin is told at once rather than by a failed job. Like every service,
these flush but never commit.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.models import Environment, Job, JobStatus, Trajectory, utcnow
from app.schemas.admin_data import DataJobOut, DataProgressOut
from app.services import admin_overview, data_jobs, jobs, videos, world
from app.services.errors import Conflict
from app.settings import Settings
from planit.dataset import environment_ids

#: The job kinds the data page starts and lists (render_video is shown as render progress).
DATA_KINDS = ("generate_rooms", "sample_trajectories", "import_dataset", "export_dataset", "learn")
ACTIVE = (JobStatus.queued, JobStatus.running)
RECENT_JOBS = 10


def _enqueue(session: Session, kind: str, payload: Mapping[str, Any]) -> int:
    job_id = jobs.enqueue(session, kind, payload)
    if job_id is None:
        holder = session.scalar(
            select(Job.id).where(Job.kind == kind, Job.status.in_(ACTIVE)).order_by(Job.id)
        )
        raise Conflict(
            f"a {kind} job is already queued or running (job {holder}): wait for it to finish"
        )
    return job_id


def start_generate(session: Session, bedrooms: int, living_rooms: int, seed: int) -> int:
    """Queue ``generate_rooms``; :class:`Conflict` if rooms of these ids are already stored."""
    if bedrooms + living_rooms == 0:
        raise Conflict("nothing to generate: ask for at least one bedroom or living room")
    clash = world.existing_environment_ids(session, environment_ids(bedrooms, living_rooms, seed))
    if clash:
        sample = ", ".join(sorted(clash)[:3])
        raise Conflict(
            f"{len(clash)} of these rooms are already stored ({sample}…): use another seed"
        )
    payload = {"bedrooms": bedrooms, "living_rooms": living_rooms, "seed": seed}
    return _enqueue(session, "generate_rooms", payload)


def start_sample(session: Session, per_env: int, seed: int) -> int:
    """Queue ``sample_trajectories``; :class:`Conflict` if every room has trajectories."""
    if not rooms_without_trajectories(session):
        raise Conflict("every room already has trajectories: generate new rooms first")
    return _enqueue(session, "sample_trajectories", {"per_env": per_env, "seed": seed})


def start_renders(session: Session) -> tuple[int, int]:
    """Queue a ``render_video`` job per trajectory without a video (``planit render --all
    --enqueue``); (queued now, lacking a video in all)."""
    missing = len(videos.trajectories_without_video(session))
    return videos.enqueue_missing(session), missing


def start_learn(session: Session) -> int:
    """Queue a ``learn`` now; :class:`Conflict` if one is already queued or running."""
    return _enqueue(session, "learn", {})


def start_import(session: Session, settings: Settings, typed: str) -> tuple[int, str]:
    """Queue ``import_dataset`` of a folder under the datasets folder (which must exist)."""
    relative, _ = data_jobs.dataset_folder(settings, typed, must_exist=True)
    return _enqueue(session, "import_dataset", {"path": relative}), relative


def start_export(session: Session, settings: Settings, typed: str) -> tuple[int, str]:
    """Queue ``export_dataset`` into a folder under the datasets folder (made if missing)."""
    relative, _ = data_jobs.dataset_folder(settings, typed, must_exist=False)
    return _enqueue(session, "export_dataset", {"path": relative}), relative


def dataset_folders(settings: Settings, *, limit: int = 50) -> list[str]:
    """The folders directly under the datasets folder (that hold no symbolic link), sorted."""
    root = settings.datasets_dir
    if not root.is_dir():
        return []
    found = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.is_symlink())
    return found[:limit]


def rooms_without_trajectories(session: Session) -> int:
    """How many rooms have no trajectory (what a sampling job would sample)."""
    has = select(Trajectory.environment_id).distinct()
    stmt = select(func.count()).select_from(Environment).where(Environment.id.not_in(has))
    return int(session.scalar(stmt) or 0)


def _job_out(job: Job) -> DataJobOut:
    last_line = (job.last_error or "").strip().splitlines()
    return DataJobOut(
        id=job.id,
        kind=job.kind,
        status=job.status.value,
        payload=job.payload,
        progress_done=job.progress_done,
        progress_total=job.progress_total,
        created_at=job.created_at,
        finished_at=job.finished_at,
        result=job.result,
        last_error=last_line[-1][:500] if last_line else None,
    )


def progress(session: Session) -> DataProgressOut:
    """The data page's numbers: rooms, trajectories, render progress, the recent data jobs."""
    recent = session.scalars(
        select(Job).where(Job.kind.in_(DATA_KINDS)).order_by(Job.id.desc()).limit(RECENT_JOBS)
    ).all()
    n_trajectories = int(session.scalar(select(func.count()).select_from(Trajectory)) or 0)
    render = admin_overview.render_progress(session, n_trajectories)
    data_active = bool(
        session.scalar(select(func.count()).where(Job.kind.in_(DATA_KINDS), Job.status.in_(ACTIVE)))
    )
    return DataProgressOut(
        generated_at=utcnow(),
        rooms=int(session.scalar(select(func.count()).select_from(Environment)) or 0),
        rooms_without_trajectories=rooms_without_trajectories(session),
        trajectories=n_trajectories,
        without_video=n_trajectories - render.rendered,
        render=render,
        jobs=[_job_out(j) for j in recent],
        active=data_active or render.queued + render.running > 0,
    )
