"""Small helpers shared by the CLI's command modules.

Every command that opens the database goes through :func:`session_factory` (or
:func:`one_transaction`), which first checks that the database is at the code's
revision: on an unmigrated one the command stops with one line naming
``planit db upgrade``, never a traceback from a missing table.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import click
from pydantic import ValidationError
from pydantic_settings import SettingsError
from sqlalchemy.orm import Session

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.main import DatabaseNotReady, check_database
from app.settings import Settings, describe_invalid, get_settings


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
