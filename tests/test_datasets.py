"""Dataset export and import on a real database: exact round trips, all-or-nothing imports."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import pytest
from sqlalchemy import func, select

from app.db import SessionFactory, transaction
from app.models import Environment, LabelSubmission, Trajectory
from app.services import datasets, world
from planit.dataset import (
    AnnotatorRef,
    DatasetError,
    LabelRecord,
    SegmentRecord,
    generate_rooms,
    sample_room,
)
from planit.planning.sampler import SamplerConfig

FILES = ("dataset.json", "environments.jsonl", "trajectories.jsonl", "labels.jsonl")


@pytest.fixture(scope="module")
def source_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small dataset on disk, written by the planit layer alone."""
    from planit.dataset import Dataset, write_dataset

    rooms = generate_rooms(2, 1, seed=8)
    config = SamplerConfig(n_trajectories=3)
    trajectories = [t for r in rooms for t in sample_room(r.spec, 8, config)]
    gold = trajectories[0].model_copy(
        update={"gold_segments": [SegmentRecord(start_s=0.5, end_s=1.5, label="bad")]}
    )
    trajectories[0] = gold
    labels = [
        LabelRecord(
            id=f"sub-{i}",
            trajectory_id=trajectories[i].id,
            annotator=AnnotatorRef(source="prolific", external_id=f"P{i % 2}"),
            source="crowd",
            created_at=dt.datetime(2026, 12, 1, 12, 0, i, 123456, tzinfo=dt.UTC),
            segments=[
                SegmentRecord(start_s=0.0, end_s=1.2, label="good"),
                SegmentRecord(start_s=1.2, end_s=2.5, label="bad"),
            ],
        )
        for i in range(4)
    ]
    directory = tmp_path_factory.mktemp("source")
    write_dataset(Dataset(rooms, trajectories, labels), directory)
    return directory


def _count(factory: SessionFactory, model: type) -> int:
    with factory() as session:
        return session.scalar(select(func.count()).select_from(model)) or 0


def test_round_trip_is_byte_identical(
    session_factory: SessionFactory, source_dir: Path, tmp_path: Path
) -> None:
    with transaction(session_factory) as session:
        counts = datasets.import_dataset(session, source_dir)
    assert counts == {"environments": 3, "trajectories": 9, "labels": 4}
    with transaction(session_factory) as session:
        datasets.export_dataset(session, tmp_path / "out")
    for name in FILES:
        assert (tmp_path / "out" / name).read_bytes() == (source_dir / name).read_bytes(), name
    manifest = json.loads((tmp_path / "out" / "dataset.json").read_text())
    assert manifest["counts"] == counts


def test_a_bad_line_writes_nothing(
    session_factory: SessionFactory, source_dir: Path, tmp_path: Path
) -> None:
    broken = tmp_path / "broken"
    broken.mkdir()
    for name in FILES:
        (broken / name).write_bytes((source_dir / name).read_bytes())
    lines = (broken / "environments.jsonl").read_text().splitlines()
    bad = json.loads(lines[1])
    bad["spec"]["activities"][0]["human"] = "nobody"
    lines[1] = json.dumps(bad)
    (broken / "environments.jsonl").write_text("\n".join(lines) + "\n")
    with pytest.raises(DatasetError) as caught, transaction(session_factory) as session:
        datasets.import_dataset(session, broken)
    assert "environments.jsonl:2: spec: activities.0.human: unknown human 'nobody'" in str(
        caught.value
    )
    assert _count(session_factory, Environment) == 0
    assert _count(session_factory, Trajectory) == 0


def test_dangling_references_are_named(source_dir: Path, tmp_path: Path) -> None:
    from planit.dataset import read_dataset

    broken = tmp_path / "dangling"
    broken.mkdir()
    for name in FILES:
        (broken / name).write_bytes((source_dir / name).read_bytes())
    text = (
        (broken / "labels.jsonl").read_text().replace('"trajectory_id":"', '"trajectory_id":"x', 1)
    )
    (broken / "labels.jsonl").write_text(text)
    with pytest.raises(DatasetError, match=r"labels.jsonl:1: trajectory_id: unknown trajectory 'x"):
        read_dataset(broken)


def _copy_with_manifest(source_dir: Path, target: Path, manifest: str | None) -> Path:
    """``source_dir``'s files in ``target``, with ``manifest`` as dataset.json (none: no file)."""
    target.mkdir()
    for name in FILES[1:]:
        (target / name).write_bytes((source_dir / name).read_bytes())
    if manifest is not None:
        (target / "dataset.json").write_text(manifest)
    return target


@pytest.mark.parametrize(
    ("manifest", "problem"),
    [
        (
            '{"format": "planit-dataset", "version": 99, "counts": {}}',
            "dataset.json:1: version: Input should be 1",
        ),
        (
            '{"format": "something-else", "version": 1, "counts": {"environments": 999}}',
            "dataset.json:1: format: Input should be 'planit-dataset'",
        ),
        (
            '{"format": "planit-dataset", "version": 1, "counts": {"environments": 999}}',
            "dataset.json:1: counts.environments: says 999, but environments.jsonl has 3 record(s)",
        ),
        (
            '{"format": "planit-dataset", "version": 1, '
            '"counts": {"environments": 3, "trajectories": 9, "labels": 5}}',
            "dataset.json:1: counts.labels: says 5, but labels.jsonl has 4 record(s)",
        ),
        (
            '{"format": "planit-dataset", "version": 1, "counts": {"videos": 1}}',
            "dataset.json:1: counts.videos.[key]: Input should be 'environments', "
            "'trajectories' or 'labels'",
        ),
        ('{"format": "planit-dataset", "version": 1}', "dataset.json:1: counts: Field required"),
        ("[1]", "dataset.json:1: Input should be an object"),
        ("{nope", "dataset.json:1: Invalid JSON"),
    ],
)
def test_a_manifest_of_another_format_version_or_counts_is_refused(
    session_factory: SessionFactory, source_dir: Path, tmp_path: Path, manifest: str, problem: str
) -> None:
    from planit.dataset import read_dataset

    folder = _copy_with_manifest(source_dir, tmp_path / "manifest", manifest)
    with pytest.raises(DatasetError) as caught:
        read_dataset(folder)
    assert caught.value.problems[0].startswith(problem), caught.value.problems
    assert len(caught.value.problems) == 1
    with pytest.raises(DatasetError), transaction(session_factory) as session:
        datasets.import_dataset(session, folder)
    assert _count(session_factory, Environment) == 0


def test_a_dataset_without_a_manifest_or_with_a_hand_written_one_is_read(
    source_dir: Path, tmp_path: Path
) -> None:
    from planit.dataset import read_dataset

    bare = read_dataset(_copy_with_manifest(source_dir, tmp_path / "bare", None))
    assert (len(bare.environments), len(bare.trajectories), len(bare.labels)) == (3, 9, 4)
    pretty = json.dumps(
        {"format": "planit-dataset", "version": 1, "counts": {"labels": 4}}, indent=2
    )
    partial = read_dataset(_copy_with_manifest(source_dir, tmp_path / "pretty", pretty))
    assert len(partial.labels) == 4


def test_importing_twice_is_refused_and_writes_nothing(
    session_factory: SessionFactory, source_dir: Path
) -> None:
    with transaction(session_factory) as session:
        datasets.import_dataset(session, source_dir)
    with (
        pytest.raises(world.AlreadyExists, match="already exist"),
        transaction(session_factory) as session,
    ):
        datasets.import_dataset(session, source_dir)
    assert _count(session_factory, Environment) == 3
    assert _count(session_factory, LabelSubmission) == 4


def test_a_manifest_that_cannot_be_read_is_a_dataset_problem(
    source_dir: Path, tmp_path: Path
) -> None:
    from planit.dataset import read_dataset

    folder = _copy_with_manifest(source_dir, tmp_path / "manifest", None)
    (folder / "dataset.json").mkdir()
    with pytest.raises(DatasetError) as caught:
        read_dataset(folder)
    assert caught.value.problems == ["dataset.json: Is a directory"]
