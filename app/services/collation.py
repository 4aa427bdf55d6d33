"""Ordering text columns the way Python does, on every database."""

from __future__ import annotations

from sqlalchemy import ColumnElement
from sqlalchemy.orm import InstrumentedAttribute, Session


def code_point_order(session: Session, column: InstrumentedAttribute[str]) -> ColumnElement[str]:
    """``column`` to order and compare by, in Python's ``sorted()`` order (code points).

    SQLite's default BINARY collation compares UTF-8 bytes, which is the same order;
    PostgreSQL's default collation may be a locale's (en_US ignores '-' at first, so
    ``living-room-s10-001`` sorts before ``living-room-s1-001``), so ask for "C". Keyset
    paging needs it: a page's last id, compared with ``>``, must mean the same in Python and
    in the database.
    """
    if session.get_bind().dialect.name == "postgresql":
        return column.collate("C")
    return column.expression
