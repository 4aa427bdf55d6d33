"""Whole simulated campaigns through the real hand-out, labels service and learn job."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from sqlalchemy import func, select

from app.cli import cli
from app.db import SessionFactory
from app.models import LabelSubmission
from app.services import campaign, campaign_report
from app.services.campaign import CampaignSpec, run_campaign, split_rooms
from app.settings import Settings, get_settings
from planit.dataset import generate_rooms, sample_room
from planit.evaluation.protocol import Labelled, Room
from planit.planning.sampler import SamplerConfig

PER_ROOM = 6


@pytest.fixture(scope="module")
def rooms() -> list[Room]:
    """Two bedrooms and two living rooms with a few sampled trajectories each."""
    out = []
    for record in generate_rooms(2, 2, seed=11):
        sampled = sample_room(record.spec, 0, SamplerConfig(n_trajectories=PER_ROOM))
        out.append(
            Room(
                record.spec,
                [
                    Labelled(t.id, record.id, np.asarray(t.waypoints, dtype=float), [])
                    for t in sampled
                ],
            )
        )
    return out


@pytest.fixture
def base(tmp_path: Path) -> Settings:
    """Settings a campaign starts from (it makes its own scratch database)."""
    return Settings(_env_file=None, var_dir=tmp_path / "var", media_root=tmp_path / "media")


def test_split_holds_out_rooms_of_each_category(rooms: list[Room]) -> None:
    train, test = split_rooms(rooms, 0.3, seed=0)
    assert {r.category for r in test} == {"bedroom", "living_room"}
    assert {r.id for r in train}.isdisjoint(r.id for r in test)
    assert len(train) + len(test) == len(rooms)
    assert [r.id for r in split_rooms(rooms, 0.3, seed=0)[1]] == [r.id for r in test]


def test_split_refuses_a_category_of_one_room(rooms: list[Room]) -> None:
    with pytest.raises(ValueError, match="at least two bedroom rooms"):
        split_rooms([rooms[0], rooms[2], rooms[3]], 0.3, seed=0)


def test_a_balanced_campaign_labels_every_trajectory_k_times(
    rooms: list[Room], base: Settings
) -> None:
    spec = CampaignSpec(policy="balanced", annotators=12, checkpoints=(10, 20), learn_every=15)
    result = run_campaign(rooms, base, spec)
    k = base.crowd_labels_per_trajectory
    assert result.trajectories == sum(len(r.trajectories) for r in split_rooms(rooms, 0.3, 0)[0])
    assert result.stored == k * result.trajectories  # the pool ran dry at K each
    assert result.labelled_trajectories == result.trajectories
    # The checkpoints, then the last label; a model at each, newer as labels grow.
    assert [p.labels for p in result.points] == [10, 20, result.stored]
    versions = [p.model_version for p in result.points]
    assert versions == sorted(versions)
    assert len(set(versions)) == len(versions)
    assert result.learns >= result.stored // spec.learn_every
    for p in result.points:
        for scores in (p.crowd, p.truth):
            assert 0.0 <= scores.misclassification <= 1.0
            assert len(scores.per_room) == result.test_rooms


def test_a_campaign_stops_at_its_labels_and_replays_for_its_seed(
    rooms: list[Room], base: Settings
) -> None:
    spec = CampaignSpec(policy="balanced", labels=25, annotators=8, checkpoints=(10,))
    first = run_campaign(rooms, base, spec)
    again = run_campaign(rooms, base, spec)
    assert first.stored == 25
    assert [p.labels for p in first.points] == [10, 25]
    assert [p.crowd.per_room for p in first.points] == [p.crowd.per_room for p in again.points]
    other = run_campaign(rooms, base, replace(spec, seed=1))
    assert [p.crowd.per_room for p in other.points] != [p.crowd.per_room for p in first.points]


def test_the_cli_plays_on_a_copy_of_the_configured_rooms(
    rooms: list[Room],
    settings: Settings,
    session_factory: SessionFactory,
    cli_env: None,
    tmp_path: Path,
) -> None:
    campaign.build_database(session_factory, rooms, settings.video_fps)
    loaded = campaign.load_world(session_factory)
    assert sorted(r.id for r in loaded) == sorted(r.id for r in rooms)
    assert sum(len(r.trajectories) for r in loaded) == PER_ROOM * len(rooms)
    out = tmp_path / "curve.json"
    args = ["crowd", "campaign", "--policy", "balanced", "--labels", "12", "--out", str(out)]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    assert "12 labels on 12 of" in result.output
    curve = json.loads(out.read_text())["curve"]
    assert [p["labels"] for p in curve] == [12]
    with session_factory() as session:  # the configured database is only read
        assert session.scalar(select(func.count()).select_from(LabelSubmission)) == 0


def test_the_cli_refuses_a_database_without_rooms(engine: object, cli_env: None) -> None:
    result = CliRunner().invoke(cli, ["crowd", "campaign", "--labels", "5"])
    assert result.exit_code == 1
    assert "no rooms with trajectories" in result.output
    assert "Traceback" not in result.output


@pytest.fixture
def cli_env(monkeypatch: pytest.MonkeyPatch, settings: Settings) -> Iterator[None]:
    """The CLI's settings pointed at the test database."""
    monkeypatch.setenv("PLANIT_DATABASE_URL", settings.database_url)
    monkeypatch.setenv("PLANIT_VAR_DIR", str(settings.var_dir))
    monkeypatch.setenv("PLANIT_MEDIA_ROOT", str(settings.media_root))
    get_settings.cache_clear()
    yield
    get_settings.cache_clear()


def test_the_study_report_pairs_arms_room_by_room(
    rooms: list[Room], base: Settings, tmp_path: Path
) -> None:
    study = campaign_report.run_study(rooms, base, crowds=("planit",), seeds=(0,), labels=30)
    assert set(study["planit"]) == set(campaign_report.ARMS)
    runs = study["planit"]
    rows = campaign_report.rows_of(runs["balanced"], runs["active (coverage)"])
    assert [r.labels for r in rows] == [20, 30]
    b, a = runs["balanced"][0].points[-1], runs["active (coverage)"][0].points[-1]
    pairs = [
        (x, y)
        for x, y in zip(a.crowd.per_room, b.crowd.per_room, strict=True)
        if x is not None and y is not None
    ]
    assert rows[-1].difference == pytest.approx(np.mean([x - y for x, y in pairs]))
    in_processes = campaign_report.run_study(
        rooms, base, crowds=("planit",), seeds=(0,), labels=30, processes=2
    )
    for arm in campaign_report.ARMS:
        ours, theirs = runs[arm][0], in_processes["planit"][arm][0]
        assert [p.crowd.per_room for p in theirs.points] == [p.crowd.per_room for p in ours.points]
    path = campaign_report.write_campaign_report(study, tmp_path)
    text = path.read_text()
    assert "| 30 |" in text
    for chart in ("campaign-planit.png", "campaign-planit-truth.png"):
        assert chart in text
        assert (tmp_path / chart).stat().st_size > 1000
    summary = json.loads((tmp_path / campaign_report.SUMMARY).read_text())
    for against in ("crowd", "truth"):
        assert summary["planit"][against]["rows"]["active (coverage)"][-1]["labels"] == 30
        assert set(summary["planit"][against]["verdicts"]) == {
            "active (committee)",
            "active (coverage)",
        }
    lines = campaign_report.report_lines(tmp_path)
    assert any("campaign-planit-truth.png" in line for line in lines)


def test_learns_come_sooner_while_labels_are_few() -> None:
    at, schedule = 0, []
    while at < 400:
        at += campaign.learn_gap(at, 100)
        schedule.append(at)
    assert schedule[:6] == [10, 20, 30, 45, 67, 100]
    assert all(b - a == 100 for a, b in zip(schedule[-3:], schedule[-2:], strict=False))


def test_labels_to_match_reads_the_curve() -> None:
    row = campaign_report.Row
    rows = [row(50, 0.30, 0.28, 0, 0), row(100, 0.25, 0.21, 0, 0), row(400, 0.22, 0.20, 0, 0)]
    assert campaign_report.labels_to_match(rows) == 100
    assert "25% of them" in campaign_report.verdict(rows)
    assert "balanced itself" not in campaign_report.verdict(rows)
    flat = [row(50, 0.30, 0.20, 0, 0), row(100, 0.21, 0.21, 0, 0), row(400, 0.22, 0.22, 0, 0)]
    assert campaign_report.verdict(flat).endswith("balanced itself is there from 100 labels (25%)")
    worse = [row(50, 0.30, 0.31, 0, 0), row(400, 0.22, 0.23, 0, 0)]
    assert campaign_report.labels_to_match(worse) is None
    assert "never reaches" in campaign_report.verdict(worse)


def test_points_pair_on_their_label_counts() -> None:
    scores = campaign.Scores(0.1, 0.0, (0.1,), 1.0)

    def run(labels: list[int]) -> campaign.CampaignResult:
        points = [campaign.CampaignPoint(n, 1, scores, scores) for n in labels]
        return campaign.CampaignResult(CampaignSpec(policy="balanced"), points=points)

    # No model yet at 20 labels in the second run; each run's last point is its "all".
    pairs = campaign_report.aligned([run([20, 50, 100, 240]), run([50, 100, 250])])
    assert [[p.labels for p in points] for points in pairs] == [[50, 50], [100, 100], [240, 250]]
