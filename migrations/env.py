"""Alembic environment: the URL comes from PlanIt's settings, the schema from ``app.models``."""

from __future__ import annotations

from alembic import context
from sqlalchemy import Connection

from app.db import build_engine
from app.migrate import render_item
from app.models import Base
from app.settings import Settings

target_metadata = Base.metadata


def configure(connection: Connection) -> None:
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=connection.dialect.name == "sqlite",
        render_item=render_item,
        compare_type=True,
    )


def run_migrations_online() -> None:
    connection = context.config.attributes.get("connection")
    if connection is not None:
        configure(connection)
        with context.begin_transaction():
            context.run_migrations()
        return
    url = context.config.get_main_option("sqlalchemy.url")
    settings = Settings(database_url=url) if url else Settings()
    engine = build_engine(settings, name="planit-migrate")
    try:
        with engine.connect() as conn:
            configure(conn)
            with context.begin_transaction():
                context.run_migrations()
    finally:
        engine.dispose()


if context.is_offline_mode():
    raise SystemExit("offline (--sql) migrations are not supported; run `planit db upgrade`")
run_migrations_online()
