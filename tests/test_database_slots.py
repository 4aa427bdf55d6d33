"""How many requests may hold a database session at once (app.main.database_slots)."""

from __future__ import annotations

import anyio

from app.main import SPARE_THREADS, SQLITE_SESSION_SLOTS, database_slots
from app.settings import Settings


def slots_for(database_url: str, pool: int, overflow: int) -> tuple[float, float]:
    async def build() -> tuple[float, float]:
        settings = Settings(
            _env_file=None,
            database_url=database_url,
            db_pool_size=pool,
            db_max_overflow=overflow,
        )
        limiter = database_slots(settings)
        return limiter.total_tokens, anyio.to_thread.current_default_thread_limiter().total_tokens

    return anyio.run(build)


def test_sqlite_lets_two_requests_hold_a_session_whatever_the_pool() -> None:
    assert slots_for("sqlite:////tmp/x.db", 5, 10)[0] == SQLITE_SESSION_SLOTS == 2
    assert slots_for("sqlite:////tmp/x.db", 1, 0)[0] == 1


def test_postgresql_lets_every_pooled_connection_hold_one_and_leaves_spare_threads() -> None:
    slots, threads = slots_for("postgresql+psycopg://u@127.0.0.1/db", 30, 20)
    assert slots == 50
    assert threads >= 50 + SPARE_THREADS
