"""The README's "Using the API" examples, run verbatim against a live uvicorn.

The shell block runs under ``bash -euo pipefail`` and the Python block under this
interpreter, both with ``PLANIT_URL`` pointing at the server and this
interpreter's ``bin/`` first on ``PATH`` (as after ``source .venv/bin/activate``).
The database holds the demo's rooms (``planit demo`` generates the same ones) and a
stored model, so the ids the README names exist.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from app import migrate
from app.db import build_engine, build_session_factory, transaction
from app.services import world
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.dataset import generate_rooms
from tests.helpers import REPO_ROOT, run_readme_shell, serving, settings_env
from tests.research_fixtures import store_model

pytestmark = pytest.mark.slow

SECTION = "## Using the API"


def readme_blocks() -> list[tuple[str, str]]:
    """(language, code) of every fenced block in the README's "Using the API" section."""
    text = (REPO_ROOT / "README.md").read_text()
    start = text.index(SECTION)
    end = text.find("\n## ", start + len(SECTION))
    section = text[start : end if end >= 0 else len(text)]
    return re.findall(r"```(sh|python)\n(.*?)```", section, flags=re.S)


def _seed(settings: Settings) -> None:
    engine = build_engine(settings, name="planit-readme")
    try:
        migrate.upgrade(engine)
        factory = build_session_factory(engine)
        with transaction(factory) as session:
            world.add_environments(session, generate_rooms(6, 6, 0))
        store_model(factory, REFERENCE_PARAMS)
    finally:
        engine.dispose()


def test_the_readme_names_both_kinds_of_example() -> None:
    languages = [language for language, _ in readme_blocks()]
    assert languages == ["sh", "python"]


def test_readme_api_examples_run_verbatim(settings: Settings, tmp_path: Path) -> None:
    if not settings.is_sqlite:
        pytest.skip("one backend is enough for the README")
    _seed(settings)
    ((shell, python),) = [(readme_blocks()[0][1], readme_blocks()[1][1])]
    with serving(settings) as base:
        env = {**settings_env(settings), "PLANIT_URL": base}
        # The shell block exports PLANIT_KEY; print it at the end for the Python block.
        shell += '\necho; echo "KEY=$PLANIT_KEY"'
        out = run_readme_shell(shell, tmp_path, env, timeout=120).stdout
        for expected in ('"items"', '"next"', '"trajectory_costs"', '"path"', '"length_m"'):
            assert expected in out  # the rooms page, POST /cost, POST /plan
        assert (tmp_path / "costmap.zip").stat().st_size > 0
        key = re.findall(r"^KEY=(\S+)$", out, flags=re.M)[-1]
        env["PLANIT_KEY"] = key
        script = tmp_path / "example.py"
        script.write_text(python)
        ran = subprocess.run(
            [sys.executable, str(script)],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert ran.returncode == 0, ran.stderr + ran.stdout
        assert "cells, highest cost" in ran.stdout
        for planner in ("shortest", "rrtstar"):
            assert re.search(rf"^{planner} \d+\.\d+ m, cost \d+\.\d+$", ran.stdout, flags=re.M)
