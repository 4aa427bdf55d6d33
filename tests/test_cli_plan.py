"""``planit plan``: two paths side by side in one video, as a real process."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from app.db import SessionFactory, transaction
from app.models import ModelVersion
from app.services import world
from app.settings import Settings
from planit.affordance.params import REFERENCE_PARAMS, SCHEMA_VERSION, params_to_json
from planit.dataset import EnvironmentRecord
from tests.helpers import run_planit
from tests.planning_fixtures import GOAL, START, watching_room

pytestmark = pytest.mark.slow

ROOM = "watching-room"


def _reference_model() -> ModelVersion:
    return ModelVersion(
        schema_version=SCHEMA_VERSION,
        parameters=params_to_json(REFERENCE_PARAMS),
        log_likelihood_trace=[],
        n_iter=0,
        converged=True,
        n_labels=0,
        n_waypoints=0,
        n_annotators=0,
        fit_seconds=0.0,
        is_current=True,
    )


def _store_room(session_factory: SessionFactory, *, with_model: bool) -> None:
    spec = watching_room()
    with transaction(session_factory) as session:
        world.add_environments(
            session, [EnvironmentRecord(id=ROOM, description="a watcher", seed=0, spec=spec)]
        )
        if with_model:
            # Any model will do for the command's plumbing; the claim that a *learned*
            # one keeps out of the line of sight is tests/test_preference_planning.py's.
            session.add(_reference_model())


def _plan(settings: Settings, video: Path, *extra: str) -> list[str]:
    start, goal = f"{START[0]},{START[1]}", f"{GOAL[0]},{GOAL[1]}"
    return [
        "plan", ROOM, "--start", start, "--goal", goal, "--video", str(video),
        "--width", "96", "--height", "72", "--fps", "4", "--speed", "2", *extra,
    ]  # fmt: skip


def test_plan_renders_shortest_and_learned_side_by_side(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    _store_room(session_factory, with_model=True)
    video = tmp_path / "out" / "plan.webm"
    done = run_planit(settings, *_plan(settings, video, "--weight", "5"))
    assert done.returncode == 0, done.stderr
    assert "shortest: " in done.stdout
    assert "learned (grid, weight 5): " in done.stdout

    capture = cv2.VideoCapture(str(video))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    assert len(frames) > 0
    assert frames[0].shape == (72, 2 * 96, 3)
    poster = cv2.imread(str(video.with_suffix(".jpg")))
    assert poster is not None
    assert poster.shape == (72, 2 * 96, 3)


def test_plan_without_a_model_or_with_a_blocked_start_says_so(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    _store_room(session_factory, with_model=False)
    video = tmp_path / "plan.webm"
    no_model = run_planit(settings, *_plan(settings, video))
    assert no_model.returncode == 1
    assert "no current model" in no_model.stderr
    assert not video.exists()

    with transaction(session_factory) as session:
        session.add(_reference_model())
    on_chair = [*_plan(settings, video)]
    on_chair[on_chair.index("--start") + 1] = "3.6,2.5"
    blocked = run_planit(settings, *on_chair)
    assert blocked.returncode == 2
    assert "--start" in blocked.stderr
    assert "start (3.600, 2.500)" in blocked.stderr
    unknown = run_planit(settings, "plan", "no-such-room", "--start", "1,1", "--goal", "2,2",
                         "--video", str(video))  # fmt: skip
    assert unknown.returncode == 2
    assert "no environment 'no-such-room'" in unknown.stderr
