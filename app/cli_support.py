"""Small helpers shared by the CLI's command modules."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy.orm import Session

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.settings import get_settings


@contextmanager
def session_factory(name: str = "planit-cli") -> Iterator[SessionFactory]:
    """A session factory on the configured database, disposed of afterwards."""
    engine = build_engine(get_settings(), name=name)
    try:
        yield build_session_factory(engine)
    finally:
        engine.dispose()


@contextmanager
def one_transaction(name: str = "planit-cli") -> Iterator[Session]:
    """One transaction on the configured database, committed if the block succeeds."""
    with session_factory(name) as factory, transaction(factory) as session:
        yield session
