"""``planit demo`` on a new embedded database: server ready, worker working, Ctrl-C stops both."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from tests.helpers import free_port, planit_command, wait_for_http

pytestmark = pytest.mark.slow


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PLANIT_")}
    env["PYTHONUNBUFFERED"] = "1"
    return env


def test_demo_from_nothing(tmp_path: Path) -> None:
    port = free_port()
    demo = subprocess.Popen(
        planit_command("demo", "--port", str(port)),
        cwd=tmp_path,
        env=_clean_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        wait_for_http(f"{base}/healthz", timeout_s=60, process=demo)
        ready = httpx.get(f"{base}/readyz")
        assert ready.status_code == 200, ready.text
        assert (tmp_path / "var" / "planit.db").exists()
        assert (tmp_path / "var" / "secret_key").exists()

        queued = subprocess.run(
            planit_command("jobs", "enqueue", "ping"),
            cwd=tmp_path,
            env=_clean_env(),
            capture_output=True,
            text=True,
            check=True,
        )
        assert "queued job 1" in queued.stdout
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            listing = subprocess.run(
                planit_command("jobs", "list"),
                cwd=tmp_path,
                env=_clean_env(),
                capture_output=True,
                text=True,
                check=True,
            )
            if "done=1" in listing.stdout:
                break
            time.sleep(0.5)
        else:
            pytest.fail(f"the demo's worker did not run the job:\n{listing.stdout}")
    finally:
        demo.send_signal(signal.SIGINT)  # what Ctrl-C sends
        out, _ = demo.communicate(timeout=60)
    assert demo.returncode == 0, out
    with pytest.raises(httpx.TransportError):
        httpx.get(f"{base}/healthz", timeout=2)
    assert "stopped after" in out  # the worker shut down cleanly, not killed
