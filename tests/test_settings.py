"""Settings: URL fix-ups, refused placeholders, the generated secret key."""

from __future__ import annotations

import ast
import logging
import stat
import threading
from pathlib import Path

import pytest
from pydantic import ValidationError

from app.settings import (
    ADMIN_PASSWORD_MAX_CHARS,
    ADMIN_PASSWORD_MIN_CHARS,
    LOG_LEVELS,
    Settings,
    describe_invalid,
    get_settings,
)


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


@pytest.mark.parametrize("url", ["nonsense", "", "mysql://u@h/d"])
def test_a_database_url_sqlalchemy_cannot_use_is_refused(url: str) -> None:
    with pytest.raises(ValidationError, match="database_url"):
        Settings(_env_file=None, database_url=url)
    assert Settings(_env_file=None, database_url="sqlite:///x.db").is_sqlite


@pytest.mark.parametrize(
    ("given", "level"), [("debug", "DEBUG"), ("Warn", "WARNING"), ("ERROR", "ERROR")]
)
def test_log_levels_are_names_logging_and_uvicorn_both_know(given: str, level: str) -> None:
    import uvicorn.config

    assert Settings(_env_file=None, log_level=given).log_level == level
    for name in LOG_LEVELS:
        assert isinstance(logging.getLevelName(name), int)
        assert name.lower() in uvicorn.config.LOG_LEVELS  # planit serve passes it lower-cased
    for bad in ("LOUD", "trace", "10", ""):
        with pytest.raises(ValidationError, match="must be one of CRITICAL, ERROR, WARNING"):
            Settings(_env_file=None, log_level=bad)


PLACEHOLDERS = [
    "changethis",
    "changeme",
    "change-me",
    "Change_Me",
    "CHANGE ME",
    "Secret!",
    "plan.it",
]


@pytest.mark.parametrize("placeholder", PLACEHOLDERS)
def test_placeholders_are_refused_outside_development(placeholder: str) -> None:
    def make(environment: str, value: str) -> Settings:
        return Settings.model_validate({"environment": environment, "secret_key": value})

    assert make("development", placeholder)
    for environment in ("test", "production"):
        with pytest.raises(ValidationError, match="PLANIT_SECRET_KEY is a known placeholder"):
            make(environment, placeholder)
    assert make("production", "a-real-long-secret-value")
    assert make("production", "change-me-to-x7Qp2")  # only the whole value is compared


@pytest.mark.parametrize("environment", ["development", "test", "production"])
def test_the_admin_password_is_as_long_as_any_admins(environment: str) -> None:
    """``PLANIT_ADMIN_PASSWORD`` follows the named admins' rule, 12 to 1024 characters, in
    every environment (so the short placeholders are refused everywhere too)."""

    def make(value: str) -> Settings:
        return Settings.model_validate({"environment": environment, "admin_password": value})

    too_long = "x" * (ADMIN_PASSWORD_MAX_CHARS + 1)  # the login form would refuse it
    for bad in [*PLACEHOLDERS, "x" * (ADMIN_PASSWORD_MIN_CHARS - 1), too_long]:
        with pytest.raises(ValidationError) as refused:
            make(bad)
        line = describe_invalid(refused.value)
        assert line.startswith(
            "invalid setting: PLANIT_ADMIN_PASSWORD=(hidden): must be 12 to 1024 characters"
        )
        assert bad not in line
    for fine in ("x" * ADMIN_PASSWORD_MIN_CHARS, "x" * ADMIN_PASSWORD_MAX_CHARS):
        assert make(fine).admin_password is not None
    # A long placeholder is still one outside development.
    long_placeholder = "C-H-A-N-G-E-T-H-I-S"
    if environment == "development":
        assert make(long_placeholder)
    else:
        with pytest.raises(ValidationError, match="PLANIT_ADMIN_PASSWORD is a known placeholder"):
            make(long_placeholder)


@pytest.mark.parametrize("empty", ["", "  ", "\t"])
def test_an_empty_admin_password_is_no_admin(
    empty: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """``PLANIT_ADMIN_PASSWORD=`` (an empty line of a .env template) means no user admin, as
    unset does; it is not a valid empty password, in production neither."""
    from app.main import create_app

    monkeypatch.setenv("PLANIT_ENVIRONMENT", "production")
    monkeypatch.setenv("PLANIT_ADMIN_PASSWORD", empty)
    monkeypatch.setenv("PLANIT_SECRET_KEY", "a-real-long-secret-value")
    monkeypatch.chdir(tmp_path)  # no .env file
    get_settings.cache_clear()
    try:
        settings = get_settings()
        assert settings.admin_password is None
        app = create_app()
        assert app.state.settings.admin_password is None
    finally:
        get_settings.cache_clear()


@pytest.mark.parametrize("empty", ["", "  "])
def test_an_empty_secret_key_is_generated_as_when_unset(
    empty: str, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("PLANIT_SECRET_KEY", empty)
    monkeypatch.setenv("PLANIT_VAR_DIR", str(tmp_path / "var"))
    settings = Settings(_env_file=None)
    assert settings.secret_key is None
    key = settings.resolved_secret_key()
    assert len(key) >= 32
    assert (tmp_path / "var" / "secret_key").read_text().strip() == key
    assert Settings(_env_file=None, secret_key=empty).resolved_secret_key() == key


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


def _is_settings(node: ast.expr) -> bool:
    """Whether ``node`` is how the code names a Settings object: ``settings``,
    ``self.settings``, ``get_settings()``, ``cli_settings()``, ``_settings(request)``…"""
    if isinstance(node, ast.Call):
        node = node.func
    if isinstance(node, ast.Name):
        return node.id.endswith("settings")
    return isinstance(node, ast.Attribute) and node.attr.endswith("settings")


def _own_reads(tree: ast.Module) -> set[str]:
    """``self.<name>`` read in the Settings class's methods, its field validators left out
    (they get the one value they check; the model validator's reads are real: the
    placeholder check is ``environment``'s effect)."""
    reads: set[str] = set()
    for cls in tree.body:
        if not (isinstance(cls, ast.ClassDef) and cls.name == "Settings"):
            continue
        for method in cls.body:
            if not isinstance(method, ast.FunctionDef) or any(
                "field_validator" in ast.unparse(d) for d in method.decorator_list
            ):
                continue
            reads |= {
                n.attr
                for n in ast.walk(method)
                if isinstance(n, ast.Attribute)
                and isinstance(n.ctx, ast.Load)
                and isinstance(n.value, ast.Name)
                and n.value.id == "self"
            }
    return reads


def unread_settings(code: dict[str, str]) -> list[str]:
    """Settings no code reads: an attribute read of a settings object (``settings.<name>``,
    ``self.settings.<name>``, ``get_settings().<name>``…) in ``app/`` or ``worker/``, or
    ``self.<name>`` in the settings class's own methods. Only code counts (parsed, not
    searched): a name in a string, such as a validator's decorator, a docstring or a
    comment is no read."""
    reads: set[str] = set()
    for path, text in code.items():
        tree = ast.parse(text, filename=path)
        reads |= {
            n.attr
            for n in ast.walk(tree)
            if isinstance(n, ast.Attribute)
            and isinstance(n.ctx, ast.Load)
            and _is_settings(n.value)
        }
        if path == "app/settings.py":
            reads |= _own_reads(tree)
    return [name for name in Settings.model_fields if name not in reads]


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
    # Names in strings are no reads: the validator's decorator ("log_level") stays, and a
    # docstring and a comment name both settings.
    mentions = '"""settings.log_level, settings.datasets_dir"""\n# settings.datasets_dir\n'
    without = {
        p: t.replace(".log_level", ".x").replace(".datasets_dir", ".x") for p, t in code.items()
    }
    assert '"log_level"' in without["app/settings.py"]
    without["app/mentions.py"] = mentions
    assert unread_settings(without) == ["datasets_dir", "log_level"]
    # The settings class's own reads count only in its methods, not in its field validators.
    own = code["app/settings.py"].replace("self.environment", "environment")
    assert unread_settings({**code, "app/settings.py": own}) == ["environment"]
