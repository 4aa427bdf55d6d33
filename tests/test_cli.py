"""The ``planit`` command line, run as a real process."""

from __future__ import annotations

import subprocess

import pytest

from app import migrate
from app.settings import Settings
from tests.helpers import run_planit


def _planit(settings: Settings, *args: str) -> subprocess.CompletedProcess[str]:
    return run_planit(settings, *args, timeout_s=60)


def test_help_lists_the_commands(settings: Settings) -> None:
    out = _planit(settings, "--help").stdout
    for command in ("db", "serve", "worker", "demo", "jobs"):
        assert f"  {command} " in out


def test_db_commands(settings: Settings) -> None:
    head = migrate.head_revision()
    missing = _planit(settings, "db", "current")
    assert missing.returncode == 0
    # A SQLite file is not created by asking; a PostgreSQL database is there, empty.
    first = "none (there is no database at" if settings.is_sqlite else "base (empty database)"
    assert first in missing.stdout
    assert "run `planit db upgrade`" in missing.stdout

    assert f"database at revision {head}" in _planit(settings, "db", "upgrade").stdout
    current = _planit(settings, "db", "current").stdout
    assert current.splitlines()[0] == head

    assert "database at revision base" in _planit(settings, "db", "downgrade", "base").stdout
    empty = _planit(settings, "db", "current")
    assert empty.returncode == 0
    assert "base (empty database)" in empty.stdout
    assert "run `planit db upgrade`" in empty.stdout


def test_worker_refuses_an_unmigrated_database(settings: Settings) -> None:
    result = _planit(settings, "worker", "--exit-when-idle")
    assert result.returncode != 0
    assert "run `planit db upgrade`" in result.stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["jobs", "enqueue", "ping", "--payload", "{nope"], "not JSON"),
        (["jobs", "enqueue", "ping", "--payload", "[1]"], "must be a JSON object"),
        (["jobs", "enqueue", "teleport"], "unknown job kind 'teleport'"),
        (["worker", "--kinds", "teleport"], "no handler for job kinds: teleport"),
    ],
)
def test_bad_input_says_what_to_change(
    settings: Settings, engine: object, args: list[str], message: str
) -> None:
    result = _planit(settings, *args)
    assert result.returncode == 2
    assert message in result.stderr


def test_enqueue_and_run_one(settings: Settings, engine: object) -> None:
    assert "queued job 1" in _planit(settings, "jobs", "enqueue", "ping").stdout
    ran = _planit(settings, "worker", "--exit-when-idle")
    assert ran.returncode == 0
    assert "job 1 (ping) done" in ran.stderr
    assert "done=1" in _planit(settings, "jobs", "list").stdout
