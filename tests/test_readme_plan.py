"""The README's "Planning with the learned cost" example, run verbatim (about 50 s).

The shell block runs under ``bash -euo pipefail`` in a scratch directory that holds
the repository's ``docs/examples`` (the block imports from there) and an empty
``docs/img`` (the block writes its video there), on a fresh SQLite database. What it
prints must be what the README says it prints, and the learned plan must do what the
README says: cross the watcher's line of sight beside the TV, as the plan under the
crowd's true preference does, where ``shortest`` crosses in the middle.
"""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.db import build_engine, build_session_factory, transaction
from app.models import Environment
from app.services import learning
from app.services.world import environment_spec
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS
from planit.planning.preference import plan
from planit.world import geometry
from planit.world.spec import EnvironmentSpec
from tests.helpers import REPO_ROOT, run_readme_shell, settings_env
from tests.planning_fixtures import GOAL, START, true_cost

pytestmark = pytest.mark.slow

SECTION = "## Planning with the learned cost"
#: The plan's weight in the README's command.
README_WEIGHT = 8.0


def readme_section() -> str:
    text = (REPO_ROOT / "README.md").read_text()
    start = text.index(SECTION)
    return text[start : text.index("\n## ", start + len(SECTION))]


def line_of_sight_crossings(path: np.ndarray, spec: EnvironmentSpec) -> list[float]:
    """x of each step of a (K, >=2) path that crosses the watcher's line of sight."""
    (activity,) = spec.activities
    human = spec.humans_by_id[activity.human].pose.xy[None]
    target = spec.target_position(activity)[None]
    hit = geometry.segments_cross(path[:-1, :2], path[1:, :2], human, target).ravel()
    return [float(x) for x in path[:-1][hit, 0]]


def test_readme_plan_example_prints_what_the_readme_says(
    settings: Settings, tmp_path: Path
) -> None:
    if not settings.is_sqlite:
        pytest.skip("one backend is enough for the README")
    section = readme_section()
    (shell,) = re.findall(r"```sh\n(.*?)```", section, flags=re.S)
    printed = re.findall(r"`((?:shortest|learned \(grid,\s+weight \d+\)):[^`]*)`", section)
    assert len(printed) == 2, printed
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "examples").symlink_to(REPO_ROOT / "docs" / "examples")
    (tmp_path / "docs" / "img").mkdir()
    ran = run_readme_shell(shell, tmp_path, settings_env(settings), timeout=600)
    # The README wraps its quote over a line; compare with the spaces normalised.
    said = [" ".join(line.split()) for line in printed]
    # pybullet's C code prints its build time on stdout too, so pick the plan's lines.
    got = [line for line in ran.stdout.splitlines() if line.startswith(("shortest:", "learned ("))]
    assert said == got, (
        "the README's planning example prints something else now: re-measure it and update "
        "README.md and docs/planning.md ('The committed example')\n" + ran.stdout
    )
    video = cv2.VideoCapture(str(tmp_path / "docs" / "img" / "plan-side-by-side.webm"))
    assert video.isOpened()
    assert video.get(cv2.CAP_PROP_FRAME_COUNT) > 10

    engine = build_engine(settings, name="planit-readme-plan")
    try:
        with transaction(build_session_factory(engine)) as session:
            params = learning.current_params(session)
            room = session.get(Environment, "watching-room")
            assert params is not None
            assert room is not None
            spec = environment_spec(room)
    finally:
        engine.dispose()
    learned = plan(spec, params, START, GOAL, planner="grid", weight=README_WEIGHT)
    shortest = plan(spec, params, START, GOAL, planner="shortest", weight=README_WEIGHT)
    truth = plan(spec, REFERENCE_PARAMS, START, GOAL, planner="grid", weight=README_WEIGHT)
    # "shortest ... through the middle of their view; the learned cost ... cross next to
    # the TV (x = 0.25), ... as a plan under the crowd's own true preference does".
    assert line_of_sight_crossings(shortest.path, spec) == pytest.approx([START[0]], abs=0.05)
    (crossing,) = line_of_sight_crossings(learned.path, spec)
    (true_crossing,) = line_of_sight_crossings(truth.path, spec)
    assert crossing < 1.2, (crossing, true_crossing)
    assert abs(crossing - true_crossing) < 0.1, (crossing, true_crossing)
    assert true_cost(learned.path, spec) <= 0.5 * true_cost(shortest.path, spec)
