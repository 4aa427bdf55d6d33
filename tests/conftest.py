"""Shared fixtures: a real database per test, on SQLite and (when configured) PostgreSQL.

Database tests take the ``database_url`` fixture, which is parametrised over
both backends. SQLite gets a fresh file under ``tmp_path``; PostgreSQL gets a
fresh schema in ``PLANIT_TEST_DATABASE_URL`` (selected with ``search_path``),
dropped afterwards. Without that variable the PostgreSQL runs skip.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest
from sqlalchemy import Engine, create_engine, text
from sqlalchemy.engine import make_url

from app import migrate
from app.db import SessionFactory, build_engine, build_session_factory
from app.settings import Settings
from tests.helpers import CHROMIUM, CHROMIUM_FLAGS

if TYPE_CHECKING:
    from playwright.sync_api import Browser

PG_ENV = "PLANIT_TEST_DATABASE_URL"


@pytest.fixture(params=["sqlite", "postgresql"])
def database_url(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[str]:
    """URL of an empty database of the parametrised backend."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'planit.db'}"
        return
    base = os.environ.get(PG_ENV)
    if not base:
        pytest.skip(f"{PG_ENV} is not set; PostgreSQL runs skip")
    schema = f"t_{secrets.token_hex(6)}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    try:
        with admin.connect() as conn:
            conn.execute(text(f'CREATE SCHEMA "{schema}"'))
        url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
        yield url.render_as_string(hide_password=False)
        with admin.connect() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
    finally:
        admin.dispose()


@pytest.fixture
def settings(database_url: str, tmp_path: Path) -> Settings:
    return Settings(
        database_url=database_url,
        var_dir=tmp_path / "var",
        media_root=tmp_path / "var" / "media",
        environment="test",
        job_poll_s=0.05,
        job_lease_s=2.0,
        job_backoff_base_s=0.0,
    )


@pytest.fixture
def bare_engine(settings: Settings) -> Iterator[Engine]:
    """An engine on the empty database (no migrations run)."""
    engine = build_engine(settings, name="planit-test")
    yield engine
    engine.dispose()


@pytest.fixture
def engine(bare_engine: Engine) -> Engine:
    """An engine on a database migrated to head with the real migrations."""
    migrate.upgrade(bare_engine)
    return bare_engine


@pytest.fixture
def session_factory(engine: Engine) -> SessionFactory:
    return build_session_factory(engine)


@pytest.fixture
def browser() -> Iterator[Browser]:
    """Debian's Chromium driven by Playwright (never ``playwright install``)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        launched = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_FLAGS)
        yield launched
        launched.close()


@pytest.fixture
def shots(tmp_path: Path) -> Path:
    """Where screenshots go: ``$PLANIT_SCREENSHOT_DIR`` (how docs/img is made), else tmp."""
    directory = Path(os.environ.get("PLANIT_SCREENSHOT_DIR") or tmp_path)
    directory.mkdir(parents=True, exist_ok=True)
    return directory
