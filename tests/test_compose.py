"""docker-compose.yml describes the scale-out topology (no Docker engine runs here to start it)."""

from __future__ import annotations

import re
from typing import Any

import pytest
import yaml

from app.settings import Settings
from tests.helpers import REPO_ROOT


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load((REPO_ROOT / "docker-compose.yml").read_text())
    return loaded


def test_services_and_commands(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == {"db", "migrate", "api", "worker"}
    assert services["db"]["image"].startswith("postgres:")
    assert services["migrate"]["command"] == ["planit", "db", "upgrade"]
    assert services["api"]["command"][:2] == ["planit", "serve"]
    assert "0.0.0.0" in services["api"]["command"]
    assert services["worker"]["command"] == ["planit", "worker"]
    assert services["worker"]["deploy"]["replicas"] >= 2


def test_start_order(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert services["migrate"]["depends_on"]["db"]["condition"] == "service_healthy"
    for role in ("api", "worker"):
        assert services[role]["depends_on"]["migrate"]["condition"] == (
            "service_completed_successfully"
        )
    assert "/readyz" in " ".join(services["api"]["healthcheck"]["test"])


def test_roles_share_database_and_media(compose: dict[str, Any]) -> None:
    services = compose["services"]
    envs = [services[role]["environment"] for role in ("migrate", "api", "worker")]
    assert all(env == envs[0] for env in envs)
    env = envs[0]
    assert env["PLANIT_DATABASE_URL"].startswith("postgresql+psycopg://")
    assert "@db:5432/" in env["PLANIT_DATABASE_URL"]
    assert env["PLANIT_ENVIRONMENT"] == "production"
    assert env["PLANIT_MEDIA_ROOT"].startswith("/data/")
    assert services["api"]["volumes"] == services["worker"]["volumes"] == ["media:/data"]
    # Secrets must be supplied, never defaulted.
    assert env["PLANIT_SECRET_KEY"].startswith("${PLANIT_SECRET_KEY:?")


def test_every_variable_is_a_setting(compose: dict[str, Any]) -> None:
    env = compose["services"]["api"]["environment"]
    fields = {f"PLANIT_{name.upper()}" for name in Settings.model_fields}
    assert set(env) <= fields


def test_dockerfile_installs_the_console_script() -> None:
    dockerfile = (REPO_ROOT / "Dockerfile").read_text()
    assert re.search(r"^RUN pip install \.", dockerfile, re.M)
    for package in ("planit", "app", "worker", "migrations"):
        assert f"COPY {package} ./{package}" in dockerfile
