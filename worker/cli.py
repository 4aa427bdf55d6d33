"""Entry point of the ``planit`` console script: the app's commands plus ``planit worker``."""

from __future__ import annotations

import click

from app.cli import cli
from app.cli_support import require_migrated
from app.db import build_engine, build_session_factory
from app.settings import get_settings
from worker.handlers import FOLLOW_UPS, HANDLERS
from worker.runner import Worker


@cli.command("worker")
@click.option("--id", "worker_id", default=None, help="Lease owner name [host:pid].")
@click.option(
    "--kinds", default=None, help=f"Comma-separated job kinds [all: {','.join(sorted(HANDLERS))}]."
)
@click.option("--max-jobs", type=int, default=None, help="Exit after this many jobs.")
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


def main() -> None:
    cli()


if __name__ == "__main__":
    main()
