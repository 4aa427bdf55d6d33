"""Core INSERT and UPDATE statements on a mapped class's table, for the crowd's hot path.

An INSERT or UPDATE written against the mapped class (``insert(Assignment)``)
runs through the ORM's bulk-persistence layer, and setting attributes then
flushing through the unit of work; the same statement against the ``Table`` is
plain Core. ``benchmarks/bench_crowd_dml.py`` times both in alternating rounds
(SQLite, a 2,000-trajectory database, 2026-12-23): reserving a task 512 against
340 µs (Core / ORM 0.67), expiring reservations 185 against 95 µs (0.51),
completing a session 254 against 89 µs (0.35). Each hand-out, submission and
session start makes one or two of these writes, so the crowd routes use Core.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from typing import Any, TypeVar, cast

from sqlalchemy import Table, bindparam, insert, update
from sqlalchemy.orm import Session, make_transient_to_detached
from sqlalchemy.sql.dml import ReturningInsert, Update

from app.models.base import Base

M = TypeVar("M", bound=Base)


def table_of(entity: type[Base]) -> Table:
    """The table ``entity`` is mapped to."""
    return cast(Table, entity.__table__)


@functools.cache
def _insert_returning(entity: type[Base], keys: tuple[str, ...]) -> ReturningInsert[Any]:
    table = table_of(entity)
    return (
        insert(table)
        .values({key: bindparam(key, type_=table.c[key].type) for key in keys})
        .returning(*table.c)
    )


def insert_persistent(session: Session, entity: type[M], values: Mapping[str, Any]) -> M:
    """Insert one ``entity`` row with ``values`` and return it as a persistent object.

    One Core ``INSERT ... RETURNING`` of every column (so defaults and the primary
    key come back); the object is built from the returned row and attached to
    ``session`` as if a query had loaded it: nothing is flushed for it later. The
    mapped attributes must be named as their columns (true of every model here).
    """
    row = session.execute(_insert_returning(entity, tuple(values)), dict(values)).one()
    obj = entity(**row._asdict())
    make_transient_to_detached(obj)
    session.add(obj)
    return obj


@functools.cache
def update_by_id(entity: type[Base], keys: tuple[str, ...]) -> Update:
    """``UPDATE`` the row whose ``id`` is ``:row_id``, setting each of ``keys`` to the
    parameter of that name. Built once per entity and set of columns."""
    table = table_of(entity)
    return (
        update(table)
        .where(table.c.id == bindparam("row_id", type_=table.c.id.type))
        .values({key: bindparam(key, type_=table.c[key].type) for key in keys})
    )
