"""How many requests may hold a database session at once (app.main.database_slots)."""

from __future__ import annotations

import anyio

from app.main import (
    POSTGRESQL_SESSION_SLOTS,
    SPARE_THREADS,
    SQLITE_SESSION_SLOTS,
    database_slots,
)
from app.settings import Settings


def slots_for(
    database_url: str, pool: int, overflow: int, slots: int | None = None
) -> tuple[float, float]:
    async def build() -> tuple[float, float]:
        settings = Settings(
            _env_file=None,
            database_url=database_url,
            db_pool_size=pool,
            db_max_overflow=overflow,
            db_session_slots=slots,
        )
        limiter = database_slots(settings)
        return limiter.total_tokens, anyio.to_thread.current_default_thread_limiter().total_tokens

    return anyio.run(build)


def test_sqlite_lets_two_requests_hold_a_session_by_default() -> None:
    assert slots_for("sqlite:////tmp/x.db", 5, 10)[0] == SQLITE_SESSION_SLOTS == 2
    assert slots_for("sqlite:////tmp/x.db", 1, 0)[0] == 1  # never more than the pool


def test_postgresql_lets_four_by_default_and_leaves_spare_threads() -> None:
    slots, threads = slots_for("postgresql+psycopg://u@127.0.0.1/db", 5, 10)
    assert slots == POSTGRESQL_SESSION_SLOTS == 4
    assert threads >= 4 + SPARE_THREADS


def test_the_setting_chooses_within_the_pool() -> None:
    assert slots_for("postgresql+psycopg://u@127.0.0.1/db", 30, 20, slots=40)[0] == 40
    assert slots_for("postgresql+psycopg://u@127.0.0.1/db", 3, 2, slots=40)[0] == 5
    assert slots_for("sqlite:////tmp/x.db", 5, 10, slots=8)[0] == 8
