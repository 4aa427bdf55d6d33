"""The CLI's mistakes, each answered in one line, never a traceback: a bad setting
(naming the variable, its value and the rule), an unmigrated database (naming
``planit db upgrade``), a database that cannot be reached (named, its password
hidden), and the user's own mistakes (a path that cannot be written, a file that is
not UTF-8, a number out of range, an unknown revision). Every command is checked
in-process over the click tree (so a new command is covered the day it is added),
and ``serve``, ``worker`` and a few others as real processes."""

from __future__ import annotations

import os
import socket
from collections.abc import Iterator
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from app.cli import cli
from app.settings import UNSHOWN_URL, Settings, get_settings
from tests.helpers import free_port, run_planit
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
    (fresh_settings / "empty.db").touch()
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
    (fresh_settings / "empty.db").touch()
    result = CliRunner().invoke(cli, ["db", "current"])
    assert result.exit_code == 0, result.output
    assert UPGRADE in result.output


@pytest.mark.parametrize("command", sorted({*DATABASE_COMMANDS, "db current", "db downgrade"}))
def test_a_mistyped_sqlite_path_is_named_and_not_created(
    command: str, fresh_settings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Opening a SQLite file creates it (and ``build_engine`` its folder): every command
    but ``db upgrade`` and ``demo`` refuses a file that is not there and leaves nothing."""
    typo = fresh_settings / "typo" / "planit.db"
    monkeypatch.setenv("PLANIT_DATABASE_URL", f"sqlite:///{typo}")
    get_settings.cache_clear()
    words = _words(command, fresh_settings) + (["base"] if command == "db downgrade" else [])
    result = CliRunner().invoke(cli, words, input="pw\n")
    assert "Traceback" not in result.output
    assert f"there is no database at {typo}" in result.output, result.output
    assert UPGRADE in result.output.strip().splitlines()[-1], result.output
    assert result.exit_code == (0 if command == "db current" else 1), result.output
    assert not typo.parent.exists()


# --- a database that cannot be reached ------------------------------------------------------

#: Nothing listens on port 1: the driver's connection is refused at once.
UNREACHABLE = "postgresql+psycopg://nobody:secretpw@127.0.0.1:1/x"
UNREACHABLE_LINE = (
    "Error: cannot use the database postgresql+psycopg://nobody:***@127.0.0.1:1/x: "
    "connection failed: "
)


def _single_error_line(output: str) -> str:
    """The one ``Error:`` line of ``output``, after checking there is no other (a dataset's
    problems follow it, one a line) and no traceback."""
    assert "Traceback" not in output, output
    errors = [line for line in output.splitlines() if line.startswith("Error:")]
    assert len(errors) == 1, output
    return errors[0]


@pytest.mark.parametrize("command", sorted(set(leaf_commands())))
def test_an_unreachable_database_is_one_line_for_every_command(
    command: str, fresh_settings: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PLANIT_DATABASE_URL", UNREACHABLE)
    words = _words(command, fresh_settings)
    if command == "db downgrade":
        words.append("base")
    if command == "demo":
        words += ["--port", str(free_port())]  # it checks the port before the database
    result = CliRunner().invoke(cli, words, input="pw\n")
    assert result.exit_code == 1, result.output
    assert _single_error_line(result.output).startswith(UNREACHABLE_LINE), result.output
    assert "secretpw" not in result.output


# --- the user's own mistakes ---------------------------------------------------------------


@pytest.fixture
def migrated(fresh_settings: Path) -> Path:
    """``fresh_settings`` at the code's revision, with files for the mistakes below."""
    result = CliRunner().invoke(cli, ["db", "upgrade"])
    assert result.exit_code == 0, result.output
    (fresh_settings / "binary.json").write_bytes(b"\xff\xfe\x80 not UTF-8 \xc3")
    (fresh_settings / "binary").mkdir()
    (fresh_settings / "binary" / "environments.jsonl").write_bytes(b'{"id": "\xff\x80"}\n')
    (fresh_settings / "dirfile" / "environments.jsonl").mkdir(parents=True)
    return fresh_settings


#: A path whose parent is a file: it cannot be written, by root either.
UNDER_A_FILE = "{tmp}/segments.json/out"
LONG_INTEGER = "9" * 5000

#: A mistake, and what its one ``Error:`` line holds.
USER_MISTAKES: dict[str, tuple[list[str], str]] = {
    # F8: output paths that cannot be written
    "draw to an unwritable file": (
        ["envs", "draw", "bedroom-s0-000", "--out", UNDER_A_FILE + ".png"],
        "cannot write {tmp}/segments.json/out.png: ",
    ),
    "export to an unwritable directory": (
        ["data", "export", UNDER_A_FILE],
        "cannot write {tmp}/segments.json/out: ",
    ),
    "report to an unwritable directory": (
        ["evaluate", "--report", UNDER_A_FILE],
        "cannot write {tmp}/segments.json/out: ",
    ),
    "video to an unwritable file": (
        ["plan", "r", "--start", "1,1", "--goal", "2,2", "--video", UNDER_A_FILE + ".webm"],
        "cannot write {tmp}/segments.json/out.webm: ",
    ),
    "video not .webm": (
        ["plan", "r", "--start", "1,1", "--goal", "2,2", "--video", "{tmp}/plan.txt"],
        "does not end in .webm",
    ),
    "campaign curve to an unwritable file": (
        ["crowd", "campaign", "--out", UNDER_A_FILE + ".json"],
        "cannot write {tmp}/segments.json/out.json: ",
    ),
    # F9: files that are not UTF-8 or not regular files
    "segments not UTF-8": (
        ["gold", "add", "t-1", "--segments", "{tmp}/binary.json"],
        "{tmp}/binary.json: not UTF-8 text",
    ),
    "dataset not UTF-8": (["data", "import", "{tmp}/binary"], "environments.jsonl: not UTF-8"),
    "dataset file a directory": (["data", "import", "{tmp}/dirfile"], "environments.jsonl: Is a"),
    "password not UTF-8": (["admins", "create", "carl", "--password-stdin"], "not UTF-8 text"),
    # F10: numbers that cannot be stored
    "rate limit past int32": (["keys", "create", "k", "--rate-limit", "3000000000"], "1000000"),
    "rate limit past int64": (["keys", "create", "k", "--rate-limit", "9" * 20], "1000000"),
    "payload NaN": (["jobs", "enqueue", "ping", "--payload", '{"a": NaN}'], "NaN is not"),
    "payload Infinity": (["jobs", "enqueue", "ping", "--payload", "[-Infinity]"], "Infinity"),
    "payload long integer": (
        ["jobs", "enqueue", "ping", "--payload", f'{{"a": {LONG_INTEGER}}}'],
        "Exceeds the limit",
    ),
    "payload out of bounds": (
        ["jobs", "enqueue", "generate_rooms", "--payload", '{"bedrooms": 1000000000}'],
        "generate_rooms payload: bedrooms: Input should be less than or equal to 100",
    ),
    "payload with an unknown key": (
        ["jobs", "enqueue", "learn", "--payload", '{"rooms": 1}'],
        "learn payload: rooms: unknown key",
    ),
    "jobs list of no jobs": (["jobs", "list", "--limit", "-1"], "1<=x<=1000"),
    # F11: an unknown revision
    "upgrade to an unknown revision": (["db", "upgrade", "zzz"], "'zzz'"),
    "downgrade to an unknown revision": (["db", "downgrade", "zzz"], "'zzz'"),
    # F12, F19: ports and processes
    "serve on port -1": (["serve", "--port", "-1"], "1<=x<=65535"),
    "serve on port 70000": (["serve", "--port", "70000"], "1<=x<=65535"),
    "serve with no process": (["serve", "--workers", "0"], "x>=1"),
    "demo on port 0": (["demo", "--port", "0"], "1<=x<=65535"),
    # F6, F15, F16 and the room generator's bounds
    "a hundred million annotators": (
        ["crowd", "simulate", "--annotators", "100000000"],
        "1<=x<=10000",
    ),
    "a campaign of a hundred million annotators": (
        ["crowd", "campaign", "--annotators", "100000000"],
        "1<=x<=10000",
    ),
    "a billion bedrooms": (["envs", "generate", "--bedrooms", "1000000000"], "0<=x<=10000"),
    "a billion living rooms": (["envs", "generate", "--living-rooms", "10001"], "0<=x<=10000"),
    "no jobs at all": (["worker", "--max-jobs", "-1"], "x>=1"),
    "remove an unknown gold": (["gold", "remove", "nope"], "trajectory 'nope' does not exist"),
}


@pytest.mark.parametrize("mistake", sorted(USER_MISTAKES))
def test_a_user_mistake_is_one_line(mistake: str, migrated: Path) -> None:
    words, expected = USER_MISTAKES[mistake]
    if "bedroom-s0-000" in words:
        made = CliRunner().invoke(cli, ["envs", "generate", "--bedrooms", "1"])
        assert made.exit_code == 0, made.output
    args = [w.replace("{tmp}", str(migrated)) for w in words]
    stdin = b"\xff\xfepassword-long-enough\n"
    result = CliRunner().invoke(cli, args, input=stdin)
    assert result.exit_code in (1, 2), result.output
    _single_error_line(result.output)
    assert expected.replace("{tmp}", str(migrated)) in result.output, result.output
    assert not isinstance(result.exception, Exception) or isinstance(
        result.exception, SystemExit
    ), repr(result.exception)


def test_the_video_is_checked_before_the_room_is_read(migrated: Path) -> None:
    """A mistyped --video costs nothing: it is refused before planning (and before the
    room is even looked up)."""
    result = CliRunner().invoke(
        cli, ["plan", "nope", "--start", "1,1", "--goal", "2,2", "--video", "p.txt"]
    )
    assert result.exit_code == 2, result.output
    assert "no environment" not in result.output


def test_more_labels_than_annotators_is_a_warning(migrated: Path) -> None:
    result = CliRunner().invoke(
        cli, ["crowd", "simulate", "--annotators", "2", "--labels-per-trajectory", "5"]
    )
    warning = result.stderr.strip().splitlines()[0]
    assert warning.startswith("warning: --labels-per-trajectory 5 is more than --annotators 2")
    assert "at most 2 per trajectory" in warning


@pytest.mark.parametrize(
    ("words", "said"),
    [
        (["envs", "list"], "no environments yet: run `planit envs generate`"),
        (["render", "--all"], "no trajectories yet: run `planit trajectories sample`"),
    ],
)
def test_an_empty_database_says_there_is_nothing(
    words: list[str], said: str, migrated: Path
) -> None:
    result = CliRunner().invoke(cli, words)
    assert result.exit_code == 0, result.output
    assert said in result.output


def test_demo_on_a_port_in_use_stops_before_anything_starts(migrated: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = CliRunner().invoke(cli, ["demo", "--port", str(port)])
    assert result.exit_code == 1, result.output
    assert _single_error_line(result.output).startswith(f"Error: cannot listen on 127.0.0.1:{port}")
    assert "PlanIt demo" not in result.output
    assert "first start" not in result.output  # no rooms generated either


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


@pytest.mark.slow
@pytest.mark.parametrize("command", [["envs", "list"], ["db", "current"], ["serve"]])
def test_a_real_process_on_an_unreachable_database_is_one_line(
    command: list[str], tmp_path: Path
) -> None:
    extra = {"PLANIT_DATABASE_URL": UNREACHABLE}
    done = run_planit(_process_settings(tmp_path), *command, timeout_s=120, extra_env=extra)
    assert done.returncode == 1, done.stderr
    assert done.stdout == ""
    assert done.stderr.strip().startswith(UNREACHABLE_LINE), done.stderr
    assert len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert "secretpw" not in done.stderr
