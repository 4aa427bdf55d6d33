"""``planit demo`` on a new embedded database: rooms, server ready, videos rendering, Ctrl-C."""

from __future__ import annotations

import os
import re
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

        # First start: rooms and trajectories were generated, and the worker renders
        # their videos in the background; the first one appears and is served.
        videos = tmp_path / "var" / "media" / "videos"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(videos.glob("[!.]*.webm")):
            time.sleep(0.5)
        rendered = sorted(videos.glob("[!.]*.webm"))
        assert rendered, "the demo's worker rendered no video"
        served = httpx.get(f"{base}/media/videos/{rendered[0].name}")
        assert served.status_code == 200
        assert served.headers["content-type"] == "video/webm"

        # The demo opens on the crowd entry page, and a new annotator gets a rendered video.
        with httpx.Client(base_url=base, follow_redirects=True) as browser:
            entry = browser.get("/")
            assert entry.url.path == "/crowd"
            assert "Help a robot learn" in entry.text
            token = re.search(r'name="csrf_token" value="([0-9a-f]+)"', entry.text)
            assert token, entry.text
            task = browser.post(
                "/crowd/start", data={"consent": "yes", "csrf_token": token.group(1)}
            )
            assert task.url.path == "/crowd/task", task.text
            video_src = re.search(r'<video id="video" src="([^"]+)"', task.text)
            assert video_src, task.text
            assert browser.get(video_src.group(1)).status_code == 200

        # The simulated crowd's labels were learned from: the heatmaps are shown.
        deadline = time.monotonic() + 90
        latest = httpx.get(f"{base}/api/v1/models/latest")
        while latest.status_code != 200 and time.monotonic() < deadline:
            time.sleep(0.5)
            latest = httpx.get(f"{base}/api/v1/models/latest")
        assert latest.status_code == 200, latest.text
        page = httpx.get(f"{base}/models")
        assert "Planning affordances, model version" in page.text
        first_heatmap = latest.json()["heatmaps"][0]["url"]
        assert f'src="{first_heatmap}"' in page.text
        assert httpx.get(base + first_heatmap).status_code == 200
    finally:
        demo.send_signal(signal.SIGINT)  # what Ctrl-C sends
        out, _ = demo.communicate(timeout=60)
    assert demo.returncode == 0, out
    with pytest.raises(httpx.TransportError):
        httpx.get(f"{base}/healthz", timeout=2)
    assert "stopped after" in out  # the worker shut down cleanly, not killed
