"""Small helpers shared by the CLI's command modules.

Every command that opens the database goes through :func:`session_factory` (or
:func:`one_transaction`), which first checks that the database is at the code's
revision: on an unmigrated one the command stops with one line naming
``planit db upgrade``, never a traceback from a missing table. The root group
(:class:`PlanitGroup`) turns a database that cannot be reached into one line too,
and :func:`writing` and :func:`read_text` do the same for files.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import click
from pydantic import ValidationError
from pydantic_settings import SettingsError
from sqlalchemy.engine import make_url
from sqlalchemy.exc import ArgumentError, InterfaceError, OperationalError
from sqlalchemy.orm import Session

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.main import DatabaseNotReady, check_database, refuse_missing_database
from app.settings import Settings, describe_invalid, get_settings, shown_database_url


def cli_settings() -> Settings:
    """This process's settings; a bad one stops the command with one line naming it."""
    try:
        return get_settings()
    except ValidationError as exc:
        raise click.ClickException(describe_invalid(exc)) from None
    except SettingsError as exc:  # a value the environment source could not even parse
        raise click.ClickException(f"invalid setting: {exc}") from None


def require_migrated(settings: Settings) -> None:
    """Stop the command (one line, exit status 1) unless the database is at the code's
    revision; the line says what to run (``planit db upgrade``)."""
    try:
        check_database(settings)
    except DatabaseNotReady as exc:
        raise click.ClickException(str(exc)) from None


def require_existing(settings: Settings) -> None:
    """Stop the command (one line) if the database is a SQLite file that is not there,
    instead of creating it."""
    try:
        refuse_missing_database(settings)
    except DatabaseNotReady as exc:
        raise click.ClickException(str(exc)) from None


@contextmanager
def session_factory(name: str = "planit-cli") -> Iterator[SessionFactory]:
    """A session factory on the configured (migrated) database, disposed of afterwards."""
    settings = cli_settings()
    require_migrated(settings)
    engine = build_engine(settings, name=name)
    try:
        yield build_session_factory(engine)
    finally:
        engine.dispose()


@contextmanager
def one_transaction(name: str = "planit-cli") -> Iterator[Session]:
    """One transaction on the configured database, committed if the block succeeds."""
    with session_factory(name) as factory, transaction(factory) as session:
        yield session


class PlanitGroup(click.Group):
    """The root group: a database that cannot be reached (down, refused, bad password,
    unreadable file) stops any command with one line, never the driver's traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        """Run the command, turning the driver's connection errors into one line."""
        try:
            return super().invoke(ctx)
        except (OperationalError, InterfaceError) as exc:
            raise click.ClickException(unreachable_database(exc)) from None


def unreachable_database(exc: OperationalError | InterfaceError) -> str:
    """One line: the database (its password hidden) and the driver's reason."""
    url = get_settings().database_url
    reason = " ".join(str(exc.orig if exc.orig is not None else exc).split())
    try:
        password = make_url(url).password
    except (ArgumentError, ValueError):
        password = None
    if password:  # drivers do not echo it, but a reason is no place to find out otherwise
        reason = reason.replace(str(password), "***")
    return f"cannot use the database {shown_database_url(url)}: {reason}"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


@contextmanager
def writing(path: Path) -> Iterator[None]:
    """Turn an :class:`OSError` of the block into one line ``cannot write PATH: reason``."""
    try:
        yield
    except OSError as exc:
        raise click.ClickException(f"cannot write {path}: {_reason(exc)}") from None


def check_writable_directory(directory: Path, *, shown: Path | None = None) -> None:
    """Create ``directory`` (and its parents) and write a scratch file in it, so that a
    path that cannot be written fails before the work, not after it; the line names
    ``shown`` (the file to be written there) if given."""
    with writing(shown or directory):
        directory.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=directory):
            pass


def read_text(path: Path) -> str:
    """The UTF-8 text of ``path``; one line (not UTF-8, or why it cannot be read) if not."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise click.ClickException(f"{path}: not UTF-8 text") from None
    except OSError as exc:
        raise click.ClickException(f"cannot read {path}: {_reason(exc)}") from None
