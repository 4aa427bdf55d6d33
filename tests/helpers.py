"""Helpers for tests that run real ``planit`` processes."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from app.settings import Settings

REPO_ROOT = Path(__file__).resolve().parent.parent


def settings_env(settings: Settings) -> dict[str, str]:
    """Environment for a child ``planit`` process that uses ``settings``."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
    env.update(
        PLANIT_DATABASE_URL=settings.database_url,
        PLANIT_VAR_DIR=str(settings.var_dir),
        PLANIT_MEDIA_ROOT=str(settings.media_root),
        PLANIT_ENVIRONMENT=settings.environment.value,
        PLANIT_JOB_POLL_S=str(settings.job_poll_s),
        PLANIT_JOB_LEASE_S=str(settings.job_lease_s),
        PLANIT_JOB_BACKOFF_BASE_S=str(settings.job_backoff_base_s),
        PLANIT_LOG_LEVEL="INFO",
        PYTHONUNBUFFERED="1",
    )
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
