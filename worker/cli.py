"""Entry point of the ``planit`` console script: the app's commands plus ``planit worker``
and ``planit render`` (which runs render jobs in the foreground, so it needs the worker)."""

from __future__ import annotations

import click
from sqlalchemy import select

from app.cli import cli
from app.cli_support import require_migrated, session_factory
from app.db import build_engine, build_session_factory, transaction
from app.models import Job, JobStatus, Trajectory
from app.services import jobs, videos
from app.settings import get_settings
from worker.handlers import FOLLOW_UPS, HANDLERS
from worker.runner import Worker, default_worker_id


@cli.command("worker")
@click.option("--id", "worker_id", default=None, help="Lease owner name [host:pid].")
@click.option(
    "--kinds", default=None, help=f"Comma-separated job kinds [all: {','.join(sorted(HANDLERS))}]."
)
@click.option(
    "--max-jobs", type=click.IntRange(min=1), default=None, help="Exit after this many jobs."
)
@click.option("--exit-when-idle", is_flag=True, help="Exit when no job is ready.")
def worker_command(
    worker_id: str | None, kinds: str | None, max_jobs: int | None, exit_when_idle: bool
) -> None:
    """Run background jobs from the database until SIGTERM or Ctrl-C."""
    settings = get_settings()
    require_migrated(settings)
    engine = build_engine(settings, name="planit-worker")
    try:
        worker = Worker(
            settings=settings,
            session_factory=build_session_factory(engine),
            handlers=HANDLERS,
            follow_ups=FOLLOW_UPS,
            worker_id=worker_id,
            kinds=kinds.split(",") if kinds else None,
        )
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--kinds") from None
    worker.install_signal_handlers()
    try:
        worker.run(max_jobs=max_jobs, exit_when_idle=exit_when_idle)
    finally:
        engine.dispose()


@cli.command("render")
@click.option("--all", "render_all", is_flag=True, help="Every trajectory without a video.")
@click.option("--trajectory", "trajectory_ids", multiple=True, help="This trajectory (repeatable).")
@click.option("--enqueue", is_flag=True, help="Queue render_video jobs for the workers and exit.")
def render(render_all: bool, trajectory_ids: tuple[str, ...], enqueue: bool) -> None:
    """Render trajectories to WebM videos and posters under the media root.

    Each render is a ``render_video`` job, queued here and run in this process
    under the job's lease, as a worker runs it: one render per trajectory at a
    time (a job already queued or running for a trajectory is waited for, and a
    worker may take some of them), and the video row is written with the job.
    """
    if render_all == bool(trajectory_ids):
        raise click.UsageError("pass either --all or --trajectory ID")
    settings = get_settings()
    with session_factory() as factory:
        with transaction(factory) as session:
            if trajectory_ids:
                known = set(
                    session.scalars(select(Trajectory.id).where(Trajectory.id.in_(trajectory_ids)))
                )
                unknown = [i for i in trajectory_ids if i not in known]
                if unknown:
                    raise click.BadParameter(
                        f"no trajectory {', '.join(map(repr, unknown))}", param_hint="--trajectory"
                    )
            ids = list(dict.fromkeys(trajectory_ids)) or videos.trajectories_without_video(session)
            job_ids: list[int] = []
            queued = 0
            for trajectory_id in ids:
                payload = {"trajectory_id": trajectory_id}
                job_id = jobs.enqueue(session, "render_video", payload)
                queued += job_id is not None
                job_id = job_id or jobs.active_job_id(session, "render_video", payload)
                if job_id is not None:
                    job_ids.append(job_id)
        if enqueue:
            click.echo(f"queued {queued} render_video jobs ({len(ids) - queued} already pending)")
            return
        if not ids:
            with factory() as session:
                any_trajectory = session.scalar(select(Trajectory.id).limit(1)) is not None
            click.echo(
                "every trajectory already has a video"
                if any_trajectory
                else "no trajectories yet: run `planit trajectories sample`"
            )
            return
        worker = Worker(
            settings=settings,
            session_factory=factory,
            handlers={"render_video": HANDLERS["render_video"]},
            worker_id=f"{default_worker_id()}:render",
        )
        with click.progressbar(length=len(job_ids), label="rendering videos") as bar:
            statuses = worker.run_jobs(job_ids, on_finished=lambda _id, _status: bar.update(1))
        with factory() as session:
            finished = session.execute(
                select(Job.id, Job.result, Job.last_error).where(Job.id.in_(job_ids))
            ).all()
    rendered = sum(bool((row.result or {}).get("rendered")) for row in finished)
    failed = [row for row in finished if statuses.get(row.id) is JobStatus.failed]
    click.echo(
        f"rendered {rendered} videos ({len(ids) - rendered - len(failed)} were already up to "
        f"date) into {settings.media_root / videos.VIDEO_DIR}"
    )
    if failed:
        lines = [f"job {row.id}: {_last_line(row.last_error)}" for row in failed]
        raise click.ClickException(f"{len(failed)} renders failed:\n" + "\n".join(lines))


def _last_line(error: str | None) -> str:
    lines = (error or "").strip().splitlines()
    return lines[-1] if lines else "no error recorded"


def main() -> None:
    cli()


if __name__ == "__main__":
    main()
