"""The migrations build exactly the schema the models describe, both ways, on both databases."""

from __future__ import annotations

import warnings

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import Column, Engine, Index, Integer, MetaData, inspect, text

from app import migrate
from app.migrate import SchemaState, render_item
from app.models import Base

#: Indexes on expressions, which autogenerate cannot compare (SQLite does not reflect
#: them): :func:`test_expression_indexes_exist` checks them instead.
EXPRESSION_INDEXES = {"ix_trajectory_loads_active": "load + band"}


def _comparable(obj: object, name: str | None, kind: str, reflected: bool, _to: object) -> bool:
    return not (kind == "index" and name in EXPRESSION_INDEXES)


def _schema_diff(engine: Engine) -> list[object]:
    with engine.connect() as conn:
        context = MigrationContext.configure(
            conn,
            opts={
                "compare_type": True,
                "render_item": render_item,
                "include_object": _comparable,
            },
        )
        with warnings.catch_warnings():
            # SQLite's reflection skips expression indexes with a warning; they are
            # excluded from the comparison above and checked below.
            warnings.filterwarnings("ignore", "Skipped unsupported reflection of expression")
            warnings.filterwarnings("ignore", "autogenerate skipping metadata-specified expr")
            return list(compare_metadata(context, Base.metadata))


def test_models_match_migrations(engine: Engine) -> None:
    assert _schema_diff(engine) == []


def test_expression_indexes_exist(engine: Engine) -> None:
    for name, expression in EXPRESSION_INDEXES.items():
        if engine.dialect.name == "sqlite":
            query = "SELECT sql FROM sqlite_master WHERE type = 'index' AND name = :name"
        else:
            query = (
                "SELECT indexdef FROM pg_indexes "
                "WHERE indexname = :name AND schemaname = current_schema()"
            )
        with engine.connect() as conn:
            definition = conn.execute(text(query), {"name": name}).scalar_one()
        assert expression in definition.replace("(", "").replace(")", "")


def test_every_table_is_created(engine: Engine) -> None:
    tables = set(inspect(engine).get_table_names())
    assert set(Base.metadata.tables) <= tables


def test_upgrade_downgrade_upgrade(bare_engine: Engine) -> None:
    migrate.upgrade(bare_engine)
    assert migrate.current_revision(bare_engine) == migrate.head_revision()
    migrate.downgrade(bare_engine, "base")
    assert migrate.current_revision(bare_engine) is None
    assert set(inspect(bare_engine).get_table_names()) <= {"alembic_version"}
    migrate.upgrade(bare_engine)
    assert migrate.current_revision(bare_engine) == migrate.head_revision()
    assert _schema_diff(bare_engine) == []


def test_schema_status_names_the_fix(bare_engine: Engine) -> None:
    empty = migrate.schema_status(bare_engine)
    assert empty.state is SchemaState.behind
    assert "planit db upgrade" in empty.message

    migrate.upgrade(bare_engine)
    assert migrate.schema_status(bare_engine).state is SchemaState.current

    with bare_engine.begin() as conn:
        conn.execute(text("UPDATE alembic_version SET version_num = 'f00dfeed'"))
    ahead = migrate.schema_status(bare_engine)
    assert ahead.state is SchemaState.ahead
    assert "newer than this code" in ahead.message


@pytest.mark.parametrize("revision", ["head"])
def test_upgrade_is_idempotent(engine: Engine, revision: str) -> None:
    migrate.upgrade(engine, revision)
    assert migrate.current_revision(engine) == migrate.head_revision()


def test_schema_comparison_would_notice_a_drift(engine: Engine) -> None:
    """Guard against a comparison that cannot fail: a model change must show up."""
    drifted = MetaData(naming_convention=Base.metadata.naming_convention)
    for table in Base.metadata.tables.values():
        table.to_metadata(drifted)
    drifted.tables["jobs"].append_column(Column("unmigrated", Integer, nullable=True))
    drifted.tables["videos"].append_constraint(Index("ix_videos_fps_only", "fps"))
    with engine.connect() as conn, warnings.catch_warnings():
        context = MigrationContext.configure(conn, opts={"compare_type": True})
        warnings.filterwarnings("ignore", "Skipped unsupported reflection of expression")
        warnings.filterwarnings("ignore", "autogenerate skipping metadata-specified expr")
        diff = compare_metadata(context, drifted)
    kinds = {entry[0] for entry in diff if isinstance(entry, tuple)}
    assert {"add_column", "add_index"} <= kinds
