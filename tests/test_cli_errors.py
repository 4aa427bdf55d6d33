"""The CLI's two first-run mistakes, each answered in one line, never a traceback:
a bad setting (naming the variable, its value and the rule) and an unmigrated
database (naming ``planit db upgrade``). Every command is checked in-process over
the click tree (so a new command is covered the day it is added), and ``serve``,
``worker`` and a few others as real processes."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from app.cli import cli
from app.settings import UNSHOWN_URL, Settings, get_settings
from tests.helpers import run_planit
from worker.cli import worker_command

BAD = {"PLANIT_CROWD_LABELS_PER_TRAJECTORY": "1000000"}
BAD_LINE = (
    "Error: invalid setting: PLANIT_CROWD_LABELS_PER_TRAJECTORY=1000000: "
    "input should be less than or equal to 100"
)
UPGRADE = "planit db upgrade"

#: Arguments that take each database command as far as its first query.
DATABASE_COMMANDS: dict[str, list[str]] = {
    "serve": [],
    "worker": ["--exit-when-idle"],
    "envs generate": ["--bedrooms", "1"],
    "envs list": [],
    "envs draw": ["room", "--out", "{tmp}/room.png"],
    "render": ["--all"],
    "trajectories sample": [],
    "data export": ["{tmp}/export"],
    "data import": ["{tmp}"],
    "gold add": ["t-1", "--segments", "{tmp}/segments.json"],
    "gold remove": ["t-1"],
    "gold list": [],
    "crowd simulate": [],
    "crowd campaign": [],
    "learn": [],
    "evaluate": ["--report", "{tmp}/report"],
    "keys create": ["k"],
    "keys list": [],
    "keys revoke": ["k"],
    "plan": ["room", "--start", "1,1", "--goal", "2,2", "--video", "{tmp}/plan.webm"],
    "admins create": ["ann", "--password-stdin"],
    "admins list": [],
    "admins remove": ["ann"],
    "jobs enqueue": ["ping"],
    "jobs list": [],
    "manipulation generate": [],
    "manipulation simulate": [],
}
#: Commands that need no migrated database, and why.
NO_CHECK = {
    "db upgrade": "it migrates",
    "db downgrade": "it migrates",
    "db current": "it reports the revision, an empty database included",
    "demo": "it migrates first",
}


def leaf_commands(group: click.Group = cli, prefix: str = "") -> Iterator[str]:
    """Every runnable command of the CLI, as its words after ``planit``."""
    for name, command in sorted(group.commands.items()):
        path = f"{prefix}{name}"
        if isinstance(command, click.Group):
            yield from leaf_commands(command, path + " ")
        else:
            yield path


def test_the_tables_cover_every_command() -> None:
    assert cli.commands["worker"] is worker_command  # the console script's whole CLI
    assert set(leaf_commands()) == set(DATABASE_COMMANDS) | set(NO_CHECK)


@pytest.fixture
def fresh_settings(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Iterator[Path]:
    """The CLI's settings from a clean environment on a fresh empty SQLite file."""
    for name in [k for k in os.environ if k.startswith("PLANIT_")]:
        monkeypatch.delenv(name)
    monkeypatch.setenv("PLANIT_DATABASE_URL", f"sqlite:///{tmp_path / 'empty.db'}")
    monkeypatch.setenv("PLANIT_VAR_DIR", str(tmp_path / "var"))
    monkeypatch.setenv("PLANIT_MEDIA_ROOT", str(tmp_path / "media"))
    monkeypatch.chdir(tmp_path)  # no .env file
    (tmp_path / "segments.json").write_text('[{"start_s": 0, "end_s": 1, "label": "bad"}]')
    get_settings.cache_clear()
    yield tmp_path
    get_settings.cache_clear()


def _words(command: str, tmp: Path) -> list[str]:
    args = [a.replace("{tmp}", str(tmp)) for a in DATABASE_COMMANDS.get(command, [])]
    return [*command.split(), *args]


@pytest.mark.parametrize("command", sorted(set(leaf_commands())))
def test_a_bad_setting_is_one_line_for_every_command(
    command: str, fresh_settings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    for name, value in BAD.items():
        monkeypatch.setenv(name, value)
    result = CliRunner().invoke(cli, _words(command, fresh_settings), input="pw\n")
    assert result.exit_code == 1, result.output
    assert result.output.strip() == BAD_LINE
    assert not (fresh_settings / "empty.db").exists()


#: Bad values that once passed the settings and failed later with a traceback (from
#: logging, from uvicorn in ``serve`` alone, or from SQLAlchemy), and their one line.
LATE_FAILURES = {
    ("PLANIT_LOG_LEVEL", "LOUD"): "must be one of CRITICAL, ERROR, WARNING, INFO, DEBUG "
    "(any case; WARN is WARNING)",
    ("PLANIT_LOG_LEVEL", "trace"): "must be one of CRITICAL, ERROR, WARNING, INFO, DEBUG "
    "(any case; WARN is WARNING)",
    ("PLANIT_DATABASE_URL", "nonsense"): "not a SQLAlchemy URL "
    "(sqlite:///FILE or postgresql+psycopg://USER@HOST/DB)",
}


@pytest.mark.parametrize("command", ["db current", "db upgrade", "serve", "worker", "keys list"])
@pytest.mark.parametrize(("name", "value"), sorted(LATE_FAILURES))
def test_a_bad_log_level_or_database_url_is_one_line(
    command: str, name: str, value: str, fresh_settings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(name, value)
    result = CliRunner().invoke(cli, _words(command, fresh_settings))
    assert result.exit_code == 1, result.output
    rule = LATE_FAILURES[name, value]
    shown = UNSHOWN_URL if name == "PLANIT_DATABASE_URL" else value  # it may hold a password
    assert result.output.strip() == f"Error: invalid setting: {name}={shown}: {rule}"
    assert not (fresh_settings / "empty.db").exists()


@pytest.mark.parametrize(
    ("url", "shown"),
    [
        # A port that is not a number: SQLAlchemy's ValueError, once a traceback.
        ("postgresql+psycopg://planit:hunter2@db:54x2/planit", UNSHOWN_URL),
        # Not a URL at all, or libpq's key=value form: not shown.
        ("postgresql+psycopg//planit:hunter2@db/planit", UNSHOWN_URL),
        ("host=db user=planit password=hunter2 dbname=planit", UNSHOWN_URL),
        # A URL of another backend: shown, the password masked, in the authority or query.
        ("mysql://planit:hunter2@db/planit", "mysql://planit:***@db/planit"),
        ("mysql://planit:hun%2Fter2@db/planit", "mysql://planit:***@db/planit"),
        ("mysql://db/planit?user=planit&password=hunter2", "?password=%2A%2A%2A&user=planit"),
    ],
)
def test_a_bad_database_url_never_shows_its_password(
    url: str, shown: str, fresh_settings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PLANIT_DATABASE_URL", url)
    result = CliRunner().invoke(cli, ["keys", "list"])
    assert result.exit_code == 1, result.output
    assert result.output.startswith("Error: invalid setting: PLANIT_DATABASE_URL="), result.output
    assert shown in result.output
    assert "hunter2" not in result.output
    assert "Traceback" not in result.output


@pytest.mark.parametrize("command", sorted(DATABASE_COMMANDS))
def test_every_database_command_on_an_unmigrated_database_names_the_upgrade(
    command: str, fresh_settings: Path
) -> None:
    result = CliRunner().invoke(cli, _words(command, fresh_settings), input="pw\n")
    assert result.exit_code == 1, result.output
    lines = result.output.strip().splitlines()
    assert UPGRADE in lines[-1], result.output
    assert lines[-1].startswith("Error: "), result.output
    assert "Traceback" not in result.output
    assert not isinstance(result.exception, Exception) or isinstance(
        result.exception, SystemExit
    ), repr(result.exception)


def test_an_empty_database_still_reports_its_revision(fresh_settings: Path) -> None:
    result = CliRunner().invoke(cli, ["db", "current"])
    assert result.exit_code == 0, result.output
    assert UPGRADE in result.output


# --- real processes ------------------------------------------------------------------------


def _process_settings(tmp_path: Path) -> Settings:
    return Settings(
        _env_file=None,
        database_url=f"sqlite:///{tmp_path / 'empty.db'}",
        var_dir=tmp_path / "var",
        media_root=tmp_path / "media",
    )


@pytest.mark.slow
@pytest.mark.parametrize("command", [["serve"], ["worker"], ["keys", "list"], ["db", "upgrade"]])
def test_a_bad_setting_stops_a_real_process_in_one_line(command: list[str], tmp_path: Path) -> None:
    done = run_planit(_process_settings(tmp_path), *command, timeout_s=120, extra_env=BAD)
    assert done.returncode == 1
    assert done.stdout == ""
    assert done.stderr.strip() == BAD_LINE
    assert not (tmp_path / "empty.db").exists()


@pytest.mark.slow
def test_a_bad_log_level_stops_a_real_serve_in_one_line(tmp_path: Path) -> None:
    """A level name logging or uvicorn does not know never reaches them."""
    bad = {"PLANIT_LOG_LEVEL": "LOUD"}
    done = run_planit(_process_settings(tmp_path), "serve", timeout_s=120, extra_env=bad)
    assert done.returncode == 1
    rule = LATE_FAILURES["PLANIT_LOG_LEVEL", "LOUD"]
    assert done.stderr.strip() == f"Error: invalid setting: PLANIT_LOG_LEVEL=LOUD: {rule}"
    assert not (tmp_path / "empty.db").exists()


@pytest.mark.slow
@pytest.mark.parametrize("command", [["envs", "list"], ["jobs", "list"], ["learn"]])
def test_a_real_process_on_an_unmigrated_database_names_the_upgrade(
    command: list[str], tmp_path: Path
) -> None:
    done = run_planit(_process_settings(tmp_path), *command, timeout_s=120)
    assert done.returncode == 1, done.stderr
    assert done.stderr.strip().splitlines()[-1].startswith("Error: ")
    assert UPGRADE in done.stderr
    assert "Traceback" not in done.stderr
