"""Settings: URL fix-ups, refused placeholders, the generated secret key."""

from __future__ import annotations

import stat
import threading
from pathlib import Path

import pytest
from pydantic import ValidationError

from app.settings import Settings


def test_defaults_are_the_embedded_setup(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("PLANIT_DATABASE_URL", "PLANIT_MEDIA_ROOT", "PLANIT_ENVIRONMENT"):
        monkeypatch.delenv(name, raising=False)
    settings = Settings(_env_file=None)
    assert settings.database_url == "sqlite:///var/planit.db"
    assert settings.media_root == Path("var/media")
    assert settings.is_sqlite


def test_environment_variables_use_the_prefix(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PLANIT_DATABASE_URL", "postgresql://u@db/planit")
    monkeypatch.setenv("PLANIT_LOG_LEVEL", "debug")
    settings = Settings(_env_file=None)
    assert settings.database_url == "postgresql+psycopg://u@db/planit"
    assert settings.log_level == "DEBUG"
    assert not settings.is_sqlite


@pytest.mark.parametrize("url", ["postgres://u@h/d", "postgresql://u@h/d"])
def test_postgres_urls_use_psycopg3(url: str) -> None:
    assert Settings(database_url=url).database_url == "postgresql+psycopg://u@h/d"


@pytest.mark.parametrize("field", ["secret_key", "admin_password"])
def test_placeholders_are_refused_outside_development(field: str) -> None:
    def make(environment: str, value: str) -> Settings:
        return Settings.model_validate({"environment": environment, field: value})

    assert make("development", "changethis")
    with pytest.raises(ValidationError, match=f"PLANIT_{field.upper()} is a known placeholder"):
        make("production", "changethis")
    assert make("production", "a-real-long-secret-value")


def test_secret_key_is_generated_once(tmp_path: Path) -> None:
    settings = Settings(var_dir=tmp_path / "var")
    keys: list[str] = []
    threads = [
        threading.Thread(target=lambda: keys.append(settings.resolved_secret_key()))
        for _ in range(4)
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(set(keys)) == 1
    assert len(keys[0]) >= 32
    path = tmp_path / "var" / "secret_key"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert Settings(var_dir=tmp_path / "var").resolved_secret_key() == keys[0]
    assert list(path.parent.iterdir()) == [path]  # no temporary files left behind


def test_configured_secret_key_wins(tmp_path: Path) -> None:
    settings = Settings(var_dir=tmp_path, secret_key="configured-secret")
    assert settings.resolved_secret_key() == "configured-secret"
    assert not (tmp_path / "secret_key").exists()


def test_every_setting_is_documented_in_the_readme_and_nothing_else_is() -> None:
    """The README's configuration table names exactly the settings that exist."""
    import re

    from app.settings import Settings
    from tests.helpers import REPO_ROOT

    readme = (REPO_ROOT / "README.md").read_text()
    start = readme.index("\n## Configuration")
    table = readme[start : readme.index("\n## ", start + 1)]
    documented = set(re.findall(r"`(PLANIT_[A-Z0-9_]+)`", table))
    fields = {f"PLANIT_{name.upper()}" for name in Settings.model_fields}
    assert fields - documented == set(), "settings missing from the README"
    assert documented - fields == set(), "README names settings that do not exist"


def unread_settings(code: dict[str, str]) -> list[str]:
    """Settings no code reads: neither ``settings.<name>`` in ``app/`` or ``worker/``, nor
    ``self.<name>`` in the settings class itself (its validators and key helper)."""
    import re

    unread = []
    for name in Settings.model_fields:
        read = re.compile(rf"\bsettings\.{name}\b")
        own = re.compile(rf"\bself\.{name}\b|\"{name}\"")
        if not any(
            read.search(text) or (path == "app/settings.py" and own.search(text))
            for path, text in code.items()
        ):
            unread.append(name)
    return unread


def test_every_setting_is_read() -> None:
    """An unread setting promises a knob that turns nothing: remove it or read it."""
    from tests.helpers import REPO_ROOT

    code = {
        path.relative_to(REPO_ROOT).as_posix(): path.read_text()
        for folder in ("app", "worker")
        for path in (REPO_ROOT / folder).rglob("*.py")
    }
    assert unread_settings(code) == []
    # The guard can fail: a setting read nowhere is named.
    without_poll = {p: t.replace("settings.job_poll_s", "settings.x") for p, t in code.items()}
    assert unread_settings(without_poll) == ["job_poll_s"]
