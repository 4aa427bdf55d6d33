"""docker-compose.yml describes the scale-out topology (no Docker engine runs here to start it)."""

from __future__ import annotations

import re
from typing import Any

import pytest
import yaml

from app.settings import PLACEHOLDER_SECRETS, Settings, placeholder_form
from tests.helpers import REPO_ROOT


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    loaded: dict[str, Any] = yaml.safe_load((REPO_ROOT / "docker-compose.yml").read_text())
    return loaded


ROLES = ("migrate", "api", "worker")


def option(command: list[str], name: str) -> str:
    """The value after ``name`` in a command list."""
    assert name in command, command
    return command[command.index(name) + 1]


def test_services_and_commands(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) == {"db", *ROLES}
    assert services["db"]["image"].startswith("postgres:")
    assert services["migrate"]["command"] == ["planit", "db", "upgrade"]
    assert services["migrate"]["restart"] == "no"  # one shot
    api = services["api"]["command"]
    assert api[:2] == ["planit", "serve"]
    assert option(api, "--host") == "0.0.0.0"
    assert int(option(api, "--workers")) >= 2  # several API processes
    assert services["api"]["ports"] == [f"{option(api, '--port')}:{option(api, '--port')}"]
    assert services["worker"]["command"] == ["planit", "worker"]
    assert services["worker"]["deploy"]["replicas"] >= 2
    # One image for every role, built from the Dockerfile.
    assert {services[role]["image"] for role in ROLES} == {"planit:latest"}
    assert all(services[role]["build"] == "." for role in ROLES)


def test_database_volume_and_health_check(compose: dict[str, Any]) -> None:
    db = compose["services"]["db"]
    assert db["volumes"] == ["pgdata:/var/lib/postgresql/data"]
    assert "pgdata" in compose["volumes"]
    check = " ".join(db["healthcheck"]["test"])
    env = db["environment"]
    assert f"pg_isready -U {env['POSTGRES_USER']} -d {env['POSTGRES_DB']}" in check
    url = compose["services"]["api"]["environment"]["PLANIT_DATABASE_URL"]
    assert url == (
        f"postgresql+psycopg://{env['POSTGRES_USER']}:{env['POSTGRES_PASSWORD']}"
        f"@db:5432/{env['POSTGRES_DB']}"
    )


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
    assert "media" in compose["volumes"]  # a named volume, not a host path
    assert env["PLANIT_VAR_DIR"].startswith("/data/")
    # /admin/data: the api checks the folder, a worker imports from it or exports to it.
    assert env["PLANIT_DATASETS_DIR"] == "/data/datasets"
    # Secrets must be supplied, never defaulted.
    assert env["PLANIT_SECRET_KEY"].startswith("${PLANIT_SECRET_KEY:?")


def test_every_variable_is_a_setting(compose: dict[str, Any]) -> None:
    fields = {f"PLANIT_{name.upper()}" for name in Settings.model_fields}
    for name, service in compose["services"].items():
        planit = {var for var in service.get("environment", {}) if var.startswith("PLANIT_")}
        assert planit <= fields, f"{name}: {sorted(planit - fields)} are not settings"
    assert len(compose["services"]["api"]["environment"]) >= 5


def test_the_readme_explains_running_at_scale(compose: dict[str, Any]) -> None:
    readme = (REPO_ROOT / "README.md").read_text()
    section = readme.split("## Running at scale", 1)[1].split("\n## ", 1)[0]
    for service in compose["services"]:
        assert f"`{service}`" in section
    for words in ("planit db upgrade", "--workers", "planit worker", "PLANIT_MEDIA_ROOT"):
        assert words in section
    env = compose["services"]["api"]["environment"]
    for name in ("PLANIT_MEDIA_ROOT", "PLANIT_DATASETS_DIR", "PLANIT_VAR_DIR"):
        assert f"`{name}={env[name]}`" in section
    # The command to copy sets real secrets: compose runs in production, which refuses
    # placeholders.
    for value in re.findall(r"PLANIT_(?:ADMIN_PASSWORD|SECRET_KEY)=(\S+)", section):
        assert placeholder_form(value.strip("\"'")) not in PLACEHOLDER_SECRETS, value


def test_dockerfile_installs_the_console_script() -> None:
    dockerfile = (REPO_ROOT / "Dockerfile").read_text()
    assert re.search(r"^RUN pip install \.", dockerfile, re.M)
    for package in ("planit", "app", "worker", "migrations"):
        assert f"COPY {package} ./{package}" in dockerfile
