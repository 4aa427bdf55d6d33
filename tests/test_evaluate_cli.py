"""``planit evaluate`` on a simulated crowd's labels: the report and its figures."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from app.db import SessionFactory
from app.services import simulation
from app.settings import Settings
from tests.crowd_fixtures import seed_sampled_rooms
from tests.helpers import run_planit

pytestmark = pytest.mark.slow


def _labelled_rooms(session_factory: SessionFactory, settings: Settings, *, seed: int) -> None:
    """Three sampled rooms per category, labelled by six simulated annotators."""
    seed_sampled_rooms(session_factory, per_category=3)
    simulation.simulate_crowd(
        session_factory, settings, simulation.CrowdSpec(n_annotators=6, seed=seed)
    )


def test_evaluate_writes_a_table_one_report(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    _labelled_rooms(session_factory, settings, seed=1)
    out = tmp_path / "report"
    result = run_planit(
        settings,
        "evaluate", "--report", str(out), "--folds", "3", "--crowd", "labels", "--crowd", "planit",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    text = (out / "report.md").read_text()
    crowds = text.split("## Misclassification rate (standard error over rooms): ")[1:]
    assert [c.splitlines()[0] for c in crowds] == [
        "the labels",
        "a simulated crowd with the 'planit' preference (10% spammers)",
    ]
    for section in crowds:  # Table I, in the paper's names, and the paired margins
        assert "| method | bedroom | living room |" in section
        for row in (
            "| Chance |",
            "| HICMCC |",
            "| TPP |",
            "| GBM |",
            "| PlanIt (max), within category |",
            "| PlanIt (product), cross category |",
        ):
            assert row in section
        table_one = section.split("\n## nDCG")[0]  # the last crowd's runs on to the end
        margins = [line for line in table_one.splitlines() if line.startswith("- ")]
        assert [m.split(":")[0] for m in margins] == ["- bedrooms", "- living rooms"]
        for m in margins:
            assert "against the best baseline" in m
            assert "against GBM" in m
            assert "margin/se" in m
    curve = text[text.index("## Learning curve") :]
    assert "| PlanIt (max) |" in curve
    assert "| GBM |" in curve
    assert "| method | all (" in curve  # 3 rooms of 5 trajectories: fewer than 50 labels a fold
    figures = [
        "ndcg-bedroom.png",
        "ndcg-living_room.png",
        "ndcg-planit-bedroom.png",
        "learning-curve.png",
    ]
    for figure in figures:
        assert f"]({figure})" in text
        assert cv2.imread(str(out / figure)) is not None
    assert (out / "heatmap-watching.png").exists()
    for crowd in ("planit", "proxemic"):
        assert f"reliability weights ({crowd} crowd)" in text
    for share in ("| 0% | plain |", "| 10% | background |", "| 30% | reliability weights |"):
        assert share in text


def test_evaluate_an_exported_dataset(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    _labelled_rooms(session_factory, settings, seed=2)
    exported = run_planit(settings, "data", "export", str(tmp_path / "data"))
    assert exported.returncode == 0, exported.stderr
    from_db = run_planit(
        settings, "evaluate", "--report", str(tmp_path / "a"), "--folds", "3", "--no-options"
    )
    from_files = run_planit(
        settings,
        "evaluate",
        "--dataset",
        str(tmp_path / "data"),
        "--report",
        str(tmp_path / "b"),
        "--folds",
        "3",
        "--no-options",
    )
    assert from_db.returncode == 0, from_db.stderr
    assert from_files.returncode == 0, from_files.stderr

    def table(directory: Path) -> str:
        text = (directory / "report.md").read_text()
        return text[text.index("| method |") : text.index("## nDCG")]

    # The same labels give the same Table I, whichever way they are read.
    assert table(tmp_path / "a") == table(tmp_path / "b")


def test_evaluate_without_labels_says_so(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    result = run_planit(settings, "evaluate", "--report", str(tmp_path / "r"))
    assert result.returncode == 1
    assert "no labelled trajectories" in result.stderr


def test_evaluate_refuses_fewer_rooms_than_folds_and_unknown_crowds(
    settings: Settings, session_factory: SessionFactory, tmp_path: Path
) -> None:
    _labelled_rooms(session_factory, settings, seed=3)
    too_many = run_planit(settings, "evaluate", "--report", str(tmp_path / "r"), "--folds", "4")
    assert too_many.returncode == 1
    assert "bedroom: 3 room(s) with labelled trajectories, fewer than the 4 folds" in (
        too_many.stderr
    )
    unknown = run_planit(
        settings, "evaluate", "--report", str(tmp_path / "r"), "--folds", "3", "--crowd", "nobody"
    )
    assert unknown.returncode == 1
    assert "unknown preference 'nobody'; known: planit, proxemic" in unknown.stderr
    for result in (too_many, unknown):
        assert "Traceback" not in result.stderr
    assert not (tmp_path / "r" / "report.md").exists()


def test_the_report_links_the_manipulation_table_only_when_it_was_written(tmp_path: Path) -> None:
    from app.services.evaluation import _manipulation_lines

    assert _manipulation_lines(tmp_path) == []
    (tmp_path / "manipulation.md").write_text("# Evaluation: manipulation\n")
    lines = _manipulation_lines(tmp_path)
    assert lines[0] == "## Manipulation"
    assert "[manipulation.md](manipulation.md)" in "\n".join(lines)
