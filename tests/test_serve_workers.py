"""``planit serve --workers N`` gives its server processes time to start on a busy machine."""

from __future__ import annotations

from typing import Any

import pytest
import uvicorn
from click.testing import CliRunner
from sqlalchemy import Engine

from app import cli
from app.settings import Settings


def test_workers_get_time_to_start(
    engine: Engine, settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    """uvicorn's default (5 s) killed and restarted slow-starting workers forever."""
    del engine  # migrated: serve refuses an unmigrated database
    seen: dict[str, Any] = {}
    monkeypatch.setattr(uvicorn, "run", lambda *args, **kwargs: seen.update(kwargs))
    monkeypatch.setenv("PLANIT_DATABASE_URL", settings.database_url)
    monkeypatch.setattr(cli, "get_settings", lambda: settings)
    result = CliRunner().invoke(cli.cli, ["serve", "--workers", "2"])
    assert result.exit_code == 0, result.output
    assert seen["workers"] == 2
    assert seen["timeout_worker_healthcheck"] >= 60
