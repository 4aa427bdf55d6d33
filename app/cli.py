"""The ``planit`` command line: database, server, demo and job commands.

The ``worker`` and ``render`` commands are added by :mod:`worker.cli`, which is the console
script's entry point: the CLI sits at the top of the import graph, and ``app``
never imports ``worker``.
"""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

import click
from alembic.util import CommandError
from sqlalchemy import select

from app import migrate, supervision
from app.cli_admins import admins_group
from app.cli_crowd import crowd_group, evaluate_command, gold_group, learn_command
from app.cli_data import data, envs, seed_demo_rooms, trajectories_group
from app.cli_keys import keys_group
from app.cli_manipulation import manipulation_group
from app.cli_plan import plan_command
from app.cli_support import (
    PlanitGroup,
    cli_settings,
    one_transaction,
    require_existing,
    require_migrated,
)
from app.db import build_engine, missing_sqlite_file
from app.logs import configure_logging
from app.models import Job, JobStatus
from app.services import jobs
from app.services.job_payloads import InvalidPayload
from app.settings import get_settings, shown_database_url

#: How long ``planit demo`` waits for its children after Ctrl-C before killing them.
DEMO_STOP_GRACE_S = 15.0


#: What ``--port`` accepts (0, "any free port", would leave the printed URLs wrong).
PORT = click.IntRange(1, 65535)


@click.group(cls=PlanitGroup)
@click.version_option(package_name="planit")
def cli() -> None:
    """PlanIt: learn how robots should move around people from crowd feedback."""
    # A bad setting stops every command here, in one line (app.cli_support.cli_settings).
    configure_logging(cli_settings().log_level)


@cli.group()
def db() -> None:
    """Create, migrate and inspect the database (PLANIT_DATABASE_URL)."""


@db.command("upgrade")
@click.argument("revision", default="head")
def db_upgrade(revision: str) -> None:
    """Migrate the database up to REVISION (default: the newest)."""
    engine = build_engine(get_settings(), name="planit-migrate")
    try:
        with known_revision():
            migrate.upgrade(engine, revision)
        click.echo(f"database at revision {migrate.current_revision(engine)}")
    finally:
        engine.dispose()


@db.command("downgrade")
@click.argument("revision")
def db_downgrade(revision: str) -> None:
    """Migrate the database down to REVISION ("base" drops every table)."""
    settings = get_settings()
    require_existing(settings)
    engine = build_engine(settings, name="planit-migrate")
    try:
        with known_revision():
            migrate.downgrade(engine, revision)
        click.echo(f"database at revision {migrate.current_revision(engine) or 'base'}")
    finally:
        engine.dispose()


@contextmanager
def known_revision() -> Iterator[None]:
    """Turn alembic's refusal of a revision (unknown, or the wrong way) into one line."""
    try:
        yield
    except CommandError as exc:
        raise click.BadParameter(
            f"{exc} (this code's newest is {migrate.head_revision()}; "
            "`planit db current` shows the database's)",
            param_hint="REVISION",
        ) from None


@db.command("current")
def db_current() -> None:
    """Print the database's revision and whether the code agrees."""
    settings = get_settings()
    missing = missing_sqlite_file(settings.database_url)
    if missing is not None:  # reported, not created
        click.echo(f"none (there is no database at {missing})")
        click.echo(f"this code needs revision {migrate.head_revision()}: run `planit db upgrade`")
        return
    engine = build_engine(settings, name="planit-migrate")
    try:
        status = migrate.schema_status(engine)
    finally:
        engine.dispose()
    click.echo(status.database_revision or "base (empty database)")
    click.echo(status.message)


#: How long ``planit serve --workers N`` gives each server process to start.
WORKER_STARTUP_S = 120


@cli.command()
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=PORT)
@click.option(
    "--workers", default=1, show_default=True, type=click.IntRange(min=1), help="Server processes."
)
def serve(host: str, port: int, workers: int) -> None:
    """Run the web service with uvicorn."""
    import uvicorn

    settings = get_settings()
    require_migrated(settings)
    if workers > 1:
        supervision.install()  # a process that dies mid-health-check is replaced at once
    uvicorn.run(
        "app.main:create_app",
        factory=True,
        host=host,
        port=port,
        workers=workers,
        log_level=settings.log_level.lower(),
        proxy_headers=True,
        # On SQLite the crowd's transactions run on the event loop's thread when the
        # write lock is free (app.api.deps.in_transaction), so the loop is often busy;
        # uvloop then accepts new connections slowly enough to starve newcomers for
        # seconds, asyncio's loop does not (docs/load.md, "fourth pass").
        loop="asyncio" if settings.is_sqlite else "auto",
        # uvicorn kills a worker that has not answered its supervisor within this
        # many seconds of starting (5 by default): on a busy machine importing the
        # app takes longer, and the workers were restarted forever.
        timeout_worker_healthcheck=WORKER_STARTUP_S,
    )


@cli.command()
@click.option("--host", default="127.0.0.1", show_default=True)
@click.option("--port", default=8000, show_default=True, type=PORT)
def demo(host: str, port: int) -> None:
    """Migrate the embedded database, then run the server and one worker until Ctrl-C."""
    check_can_listen(host, port)  # before the worker takes jobs and the banner says "open"
    settings = get_settings()
    revision = migrate.upgrade_database(settings)
    click.echo(f"database {shown_database_url(settings.database_url)} at revision {revision}")
    seed_demo_rooms()
    me = [sys.executable, "-m", "worker.cli"]
    # Own process groups: Ctrl-C reaches only us, and each child gets exactly one SIGTERM.
    children = [
        subprocess.Popen(
            [*me, "serve", "--host", host, "--port", str(port)], start_new_session=True
        ),
        subprocess.Popen([*me, "worker"], start_new_session=True),
    ]
    click.echo(
        f"PlanIt demo: label videos at http://{host}:{port}/crowd  (Ctrl-C stops it)\n"
        "videos appear there as the worker renders them; the learned heatmaps are at "
        f"http://{host}:{port}/models"
    )
    sys.exit(_supervise(children))


def check_can_listen(host: str, port: int) -> None:
    """Stop in one line unless ``host:port`` can be bound now (it is free, the host is ours)."""
    try:
        family, kind, proto, _name, address = socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM
        )[0]
        with socket.socket(family, kind, proto) as probe:
            # As uvicorn binds: a port left in TIME_WAIT by the last run is free.
            probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            probe.bind(address)
    except OSError as exc:
        raise click.ClickException(
            f"cannot listen on {host}:{port}: {exc.strerror or exc}"
        ) from None


def _supervise(children: list[subprocess.Popen[bytes]]) -> int:
    """Wait until Ctrl-C, SIGTERM or a child's exit; then stop every child."""

    def forward_sigterm(_signum: int, _frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, forward_sigterm)
    # A shell without job control starts background commands with SIGINT ignored;
    # Ctrl-C must still stop the demo.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    code = 0
    try:
        while all(child.poll() is None for child in children):
            time.sleep(0.2)
        code = next(child.returncode for child in children if child.returncode is not None)
        click.echo(f"a demo process exited with status {code}; stopping the others", err=True)
    except KeyboardInterrupt:
        click.echo("stopping…", err=True)
    for child in children:
        if child.poll() is None:
            child.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + DEMO_STOP_GRACE_S
    for child in children:
        try:
            child.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
    return code


cli.add_command(envs)
cli.add_command(trajectories_group)
cli.add_command(data)
cli.add_command(gold_group)
cli.add_command(crowd_group)
cli.add_command(learn_command)
cli.add_command(evaluate_command)
cli.add_command(keys_group)
cli.add_command(plan_command)
cli.add_command(admins_group)
cli.add_command(manipulation_group)


@cli.group("jobs")
def jobs_group() -> None:
    """Inspect and enqueue background jobs."""


@jobs_group.command("enqueue")
@click.argument("kind")
@click.option("--payload", default="{}", help="JSON object handed to the handler.")
def jobs_enqueue(kind: str, payload: str) -> None:
    """Queue a job of KIND (for example: planit jobs enqueue ping)."""
    try:
        body: Any = json.loads(payload, parse_constant=_refuse_constant)
    except ValueError as exc:  # not JSON, NaN or Infinity, an integer of too many digits
        raise click.BadParameter(f"not JSON: {exc}", param_hint="--payload") from None
    if not isinstance(body, dict):
        raise click.BadParameter("must be a JSON object", param_hint="--payload")
    try:
        with one_transaction() as session:
            job_id = jobs.enqueue(session, kind, body)
    except jobs.UnknownJobKind as exc:
        raise click.BadParameter(str(exc), param_hint="KIND") from None
    except InvalidPayload as exc:
        raise click.BadParameter(str(exc), param_hint="--payload") from None
    click.echo(f"queued job {job_id}" if job_id else "not queued: one is already pending")


def _refuse_constant(name: str) -> Any:
    # Python's json reads NaN and Infinity, which JSON (and PostgreSQL's json) has not.
    raise ValueError(f"{name} is not a JSON number")


@jobs_group.command("list")
@click.option("--status", type=click.Choice([s.value for s in JobStatus]), default=None)
@click.option("--limit", default=20, show_default=True, type=click.IntRange(1, 1000))
def jobs_list(status: str | None, limit: int) -> None:
    """Show the newest jobs."""
    with one_transaction() as session:
        query = select(Job).order_by(Job.id.desc()).limit(limit)
        if status:
            query = query.where(Job.status == JobStatus(status))
        rows = session.scalars(query).all()
        counts = jobs.count_by_status(session)
    click.echo("  ".join(f"{s.value}={n}" for s, n in counts.items()))
    for job in rows:
        error = (job.last_error or "").strip().splitlines()[-1:] or [""]
        click.echo(
            f"{job.id:>6}  {job.kind:<14} {job.status.value:<8} "
            f"attempt {job.attempts}/{job.max_attempts}  {error[0][:60]}"
        )
