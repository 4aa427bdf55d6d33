"""Alembic glue: upgrade, downgrade and "is this database at the code's revision?"."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal

from alembic import command
from alembic.autogenerate.api import AutogenContext
from alembic.config import Config
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import Engine

import migrations
from app.db import build_engine
from app.models.base import UTCDateTime
from app.settings import Settings

MIGRATIONS_DIR = Path(migrations.__file__).parent


def render_item(type_: str, obj: Any, autogen_context: AutogenContext) -> str | Literal[False]:
    """Autogenerate hook: write our column types as plain SQLAlchemy ones.

    Migrations then never import application code, so an old migration keeps
    working however the models change.
    """
    if type_ == "type" and isinstance(obj, UTCDateTime):
        return "sa.DateTime(timezone=True)"
    return False


def alembic_config() -> Config:
    """Alembic configured in code: scripts from the ``migrations`` package."""
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS_DIR))
    return config


def head_revision() -> str:
    """The newest revision this code knows."""
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None, "the migrations folder has no revision"
    return head


def current_revision(engine: Engine) -> str | None:
    """The revision stamped in the database, or ``None`` if it was never migrated."""
    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Migrate the database up to ``revision`` in one transaction."""
    _run(engine, "upgrade", revision)


def downgrade(engine: Engine, revision: str) -> None:
    """Migrate the database down to ``revision`` (``"base"`` drops every table)."""
    _run(engine, "downgrade", revision)


def _run(engine: Engine, direction: str, revision: str) -> None:
    config = alembic_config()
    with engine.begin() as conn:
        config.attributes["connection"] = conn
        getattr(command, direction)(config, revision)


class SchemaState(StrEnum):
    current = "current"
    behind = "behind"
    ahead = "ahead"


@dataclass(frozen=True)
class SchemaStatus:
    state: SchemaState
    database_revision: str | None
    code_revision: str

    @property
    def message(self) -> str:
        """What is wrong, and the command that fixes it."""
        if self.state is SchemaState.current:
            return f"database is at revision {self.code_revision}"
        if self.state is SchemaState.behind:
            have = self.database_revision or "an empty schema"
            return (
                f"database is at {have} but this code needs revision {self.code_revision}: "
                "run `planit db upgrade`"
            )
        return (
            f"database is at revision {self.database_revision}, newer than this code "
            f"({self.code_revision}): upgrade PlanIt, or point PLANIT_DATABASE_URL elsewhere"
        )


def schema_status(engine: Engine, *, head: str | None = None) -> SchemaStatus:
    """Compare the database's revision with the code's head (looked up unless given)."""
    head = head or head_revision()
    have = current_revision(engine)
    if have == head:
        state = SchemaState.current
    elif have is None or _is_known(have):
        state = SchemaState.behind
    else:
        state = SchemaState.ahead
    return SchemaStatus(state=state, database_revision=have, code_revision=head)


def _is_known(revision: str) -> bool:
    script = ScriptDirectory.from_config(alembic_config())
    return any(rev.revision == revision for rev in script.walk_revisions())


def upgrade_database(settings: Settings) -> str:
    """Open the configured database, migrate it to head, return the revision."""
    engine = build_engine(settings, name="planit-migrate")
    try:
        upgrade(engine)
        return head_revision()
    finally:
        engine.dispose()
