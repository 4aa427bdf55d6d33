"""``planit gold add|list|remove`` as real processes, and gold rows in the dataset export."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from sqlalchemy import select

from app.db import SessionFactory
from app.models import Annotator, GoldSegment, LabelSubmission
from app.settings import Settings
from tests.crowd_fixtures import add_annotator, add_submission, seed_trajectories
from tests.helpers import run_planit

pytestmark = pytest.mark.slow


def test_gold_add_list_remove(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    tid, _ = seed_trajectories(session_factory, 2)
    good = tmp_path / "gold.json"
    good.write_text(json.dumps({"segments": [{"start_s": 0.52, "end_s": 1.48, "label": "bad"}]}))
    added = run_planit(settings, "gold", "add", tid, "--segments", str(good))
    assert added.returncode == 0, added.stderr
    assert "0.50 to    1.50 s  bad" in added.stdout  # snapped to the 10 fps frames
    with session_factory() as session:
        rows = session.scalars(select(GoldSegment)).all()
        assert [(g.trajectory_id, g.start_s, g.end_s) for g in rows] == [(tid, 0.5, 1.5)]

    listed = run_planit(settings, "gold", "list")
    assert f"{tid}\t1 segment(s)" in listed.stdout

    exported = run_planit(settings, "data", "export", str(tmp_path / "export"))
    assert exported.returncode == 0, exported.stderr
    lines = (tmp_path / "export" / "trajectories.jsonl").read_text().splitlines()
    gold_rows = [json.loads(line) for line in lines if json.loads(line)["id"] == tid]
    assert gold_rows[0]["gold_segments"] == [{"start_s": 0.5, "end_s": 1.5, "label": "bad"}]

    removed = run_planit(settings, "gold", "remove", tid)
    assert "removed 1 gold segment(s)" in removed.stdout


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ('[{"start_s": 1.5, "end_s": 0.5, "label": "bad"}]', "segments[0].end_s"),
        ('[{"start_s": 0, "end_s": 30, "label": "bad"}]', "after the video ends"),
        ('[{"start_s": 0, "end_s": 1, "label": "awful"}]', "segments[0].label"),
        ("[{", "not valid JSON"),
    ],
)
def test_gold_add_names_the_problem(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path, content: str, message: str
) -> None:
    tid, *_ = seed_trajectories(session_factory, 1)
    path = tmp_path / "gold.json"
    path.write_text(content)
    result = run_planit(settings, "gold", "add", tid, "--segments", str(path))
    assert result.returncode == 1
    assert message in result.stderr


def test_gold_add_unknown_trajectory(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    path = tmp_path / "gold.json"
    path.write_text('[{"start_s": 0, "end_s": 1, "label": "bad"}]')
    result = run_planit(settings, "gold", "add", "nope-t00", "--segments", str(path))
    assert result.returncode == 1
    assert "'nope-t00' does not exist" in result.stderr


def test_gold_add_and_remove_rescore_the_annotators(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    """The CLI goes through the same service as the admin page: scores follow the gold."""
    tid, _ = seed_trajectories(session_factory, 2)
    right = add_annotator(session_factory, "right")
    wrong = add_annotator(session_factory, "wrong")
    add_submission(session_factory, right, tid, [(0.5, 1.5, "bad")])
    add_submission(session_factory, wrong, tid, [(0.0, 2.0, "good")])

    def scores() -> dict[int, tuple[float | None, int]]:
        with session_factory() as session:
            return {
                a.id: (a.reliability, a.n_gold_scored) for a in session.scalars(select(Annotator))
            }

    path = tmp_path / "gold.json"
    path.write_text(json.dumps([{"start_s": 0.5, "end_s": 1.5, "label": "bad"}]))
    added = run_planit(settings, "gold", "add", tid, "--segments", str(path))
    assert added.returncode == 0, added.stderr
    assert scores() == {right: (1.0, 1), wrong: (0.0, 1)}
    with session_factory() as session:
        assert {g.created_by for g in session.scalars(select(GoldSegment))} == {None}

    removed = run_planit(settings, "gold", "remove", tid)
    assert removed.returncode == 0, removed.stderr
    assert scores() == {right: (None, 0), wrong: (None, 0)}
    with session_factory() as session:
        agreements = session.scalars(select(LabelSubmission.gold_agreement)).all()
        assert agreements == [None, None]
