"""Bounds shared by path, query and body parameters: what the database can hold."""

from __future__ import annotations

from typing import Annotated

from fastapi import Path

#: Largest id a 32-bit integer primary key holds (PostgreSQL ``integer``); a larger id
#: names nothing, and SQLite would overflow on it.
MAX_ROW_ID = 2**31 - 1

#: A row id in a path.
RowIdPath = Annotated[int, Path(ge=1, le=MAX_ROW_ID)]
