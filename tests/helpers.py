"""Helpers for tests that run real ``planit`` processes, and for counting SQL."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from enum import Enum
from pathlib import Path

import httpx
import pytest
from pydantic import SecretStr
from sqlalchemy import Engine, event

from app.settings import Settings

REPO_ROOT = Path(__file__).resolve().parent.parent

#: Debian's chromium, driven by Playwright (never ``playwright install``).
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]


def settings_env(settings: Settings) -> dict[str, str]:
    """Environment for a child ``planit`` process that uses ``settings``.

    Every field the test set explicitly is passed on, plus the ones a child must
    share with the test (database, directories, queue timings).
    """
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
    shared = {"database_url", "var_dir", "media_root", "environment", "job_poll_s", "job_lease_s"}
    for name in sorted(settings.model_fields_set | shared | {"job_backoff_base_s"}):
        value = getattr(settings, name)
        if value is None:
            continue
        if isinstance(value, SecretStr):
            value = value.get_secret_value()
        env[f"PLANIT_{name.upper()}"] = str(value.value if isinstance(value, Enum) else value)
    env.update(PLANIT_LOG_LEVEL="INFO", PYTHONUNBUFFERED="1")
    return env


def planit_command(*args: str) -> list[str]:
    """The ``planit`` console script of this interpreter, with ``args``."""
    return [sys.executable, "-m", "worker.cli", *args]


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def wait_for_http(url: str, *, timeout_s: float, process: subprocess.Popen[str]) -> httpx.Response:
    """Poll ``url`` until it answers (any status); fail early if ``process`` exits."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process.poll() is not None:
            out = process.stdout.read() if process.stdout else ""
            pytest.fail(f"process exited with {process.returncode} before serving:\n{out}")
        try:
            return httpx.get(url, timeout=2.0)
        except httpx.TransportError:
            time.sleep(0.1)
    pytest.fail(f"{url} did not answer within {timeout_s}s")


def run_planit(
    settings: Settings,
    *args: str,
    timeout_s: float = 300,
    extra_env: Mapping[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:
    """Run ``planit ARGS`` to completion with ``settings`` (and ``extra_env`` over them);
    output captured as text."""
    return subprocess.run(
        planit_command(*args),
        env={**settings_env(settings), **(extra_env or {})},
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=timeout_s,
    )


def start_server(settings: Settings, port: int) -> subprocess.Popen[str]:
    """``planit serve`` on ``port`` in the background; output on its stdout pipe."""
    return subprocess.Popen(
        planit_command("serve", "--port", str(port)),
        env=settings_env(settings),
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


@contextmanager
def serving(settings: Settings) -> Iterator[str]:
    """A real uvicorn serving ``settings``' database; yields its base URL, stops it after."""
    port = free_port()
    process = start_server(settings, port)
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/healthz", timeout_s=30, process=process)
        yield base
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=30)


@contextmanager
def recorded_statements(engine: Engine) -> Iterator[list[str]]:
    """Every SQL statement ``engine``'s connections run inside the block, as sent."""
    statements: list[str] = []

    def record(_conn: object, _cursor: object, statement: str, *_args: object) -> None:
        statements.append(statement)

    event.listen(engine, "before_cursor_execute", record)
    try:
        yield statements
    finally:
        event.remove(engine, "before_cursor_execute", record)


def run_readme_shell(
    shell: str, cwd: Path, env: Mapping[str, str], *, timeout: float
) -> subprocess.CompletedProcess[str]:
    """Run a README shell block as a reader would, after ``source .venv/bin/activate``:
    under ``bash -euo pipefail`` with this interpreter's ``bin/`` first on ``PATH``; it must
    succeed."""
    path = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', os.environ.get('PATH', ''))}"
    ran = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", shell],
        cwd=cwd,
        env={**env, "PATH": path},
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert ran.returncode == 0, ran.stderr + ran.stdout
    return ran
