"""The streamed exports: byte for byte what ``planit data export`` writes, in flat memory."""

from __future__ import annotations

import datetime as dt
import gc
import tracemalloc
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from app.db import SessionFactory, transaction
from app.main import create_app
from app.services import api_keys, datasets, exports, world
from app.settings import Settings
from planit.dataset import (
    AnnotatorRef,
    Dataset,
    EnvironmentRecord,
    LabelRecord,
    SegmentRecord,
    TrajectoryRecord,
    generate_rooms,
    sample_room,
    write_dataset,
)
from planit.planning.sampler import SamplerConfig
from tests.helpers import run_planit


def _renamed(room: EnvironmentRecord, new_id: str) -> EnvironmentRecord:
    return room.model_copy(
        update={"id": new_id, "spec": room.spec.model_copy(update={"id": new_id})}
    )


@pytest.fixture(scope="module")
def dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Rooms, sampled trajectories (one with gold) and labels, with ids that sort awkwardly."""
    rooms = generate_rooms(1, 1, seed=8)
    # Upper case, '-', '_' and '.' order differently under a locale's collation
    # than under sorted(): the export must follow sorted().
    extra = [
        _renamed(rooms[0], new_id)
        for new_id in ("Room-b", "room-a", "room.a", "room_a", "room-a2", "roomA")
    ]
    rooms = rooms + extra
    trajectories = [
        t for r in rooms[:2] for t in sample_room(r.spec, 8, SamplerConfig(n_trajectories=3))
    ]
    trajectories[1] = trajectories[1].model_copy(
        update={
            "gold_segments": [
                SegmentRecord(start_s=1.5, end_s=2.0, label="good"),
                SegmentRecord(start_s=0.5, end_s=1.5, label="bad"),
            ]
        }
    )
    labels = [
        LabelRecord(
            id=label_id,
            trajectory_id=trajectories[i].id,
            annotator=AnnotatorRef(source="prolific", external_id=f"P{i % 2}"),
            source="crowd",
            excluded=i == 3,
            created_at=dt.datetime(2026, 12, 1, 12, 0, i, 123456, tzinfo=dt.UTC),
            segments=[
                SegmentRecord(start_s=1.2, end_s=2.5, label="bad"),
                SegmentRecord(start_s=0.0, end_s=1.2, label="good"),
            ],
        )
        for i, label_id in enumerate(["sub-B", "sub-a", "sub_a", "sub.a", "sub-a-2"])
    ]
    directory = tmp_path_factory.mktemp("dataset")
    write_dataset(Dataset(rooms, trajectories, labels), directory)
    return directory


def test_streams_equal_what_planit_data_export_writes(
    settings: Settings, session_factory: SessionFactory, dataset_dir: Path, tmp_path: Path
) -> None:
    with transaction(session_factory) as session:
        datasets.import_dataset(session, dataset_dir)
    exported = run_planit(settings, "data", "export", str(tmp_path / "cli"))
    assert exported.returncode == 0, exported.stderr
    with transaction(session_factory) as session:
        key = api_keys.create(session, "exporter").plaintext
    with TestClient(create_app(settings)) as client:
        for name in exports.EXPORT_FILES:
            expected = (tmp_path / "cli" / name).read_bytes()
            assert expected.count(b"\n") >= 5, name
            response = client.get(
                f"/api/v1/export/{name}", headers={"Authorization": f"Bearer {key}"}
            )
            assert response.status_code == 200, response.text
            assert response.headers["content-type"] == "application/x-ndjson"
            assert response.content == expected, name
            # Chunk boundaries change nothing.
            for chunk_rows in (1, 2, 3):
                streamed = b"".join(exports.STREAMS[name](session_factory, chunk_rows=chunk_rows))
                assert streamed == expected, (name, chunk_rows)


def test_an_empty_database_streams_nothing(session_factory: SessionFactory) -> None:
    for stream in exports.STREAMS.values():
        assert b"".join(stream(session_factory)) == b""


# --- memory --------------------------------------------------------------------------------

WAYPOINTS = 100


def _seed(factory: SessionFactory, n_rooms: int, per_room: int) -> None:
    (room,) = generate_rooms(1, 0, seed=1)
    rooms = [_renamed(room, f"room-{i:05d}") for i in range(n_rooms)]
    with transaction(factory) as session:
        world.add_environments(session, rooms)
    waypoints = [(0.01 * i, 0.02 * i, 0.0, 0.1 * i) for i in range(WAYPOINTS)]
    for r in rooms if per_room else []:
        with transaction(factory) as session:
            world.add_trajectories(
                session,
                [
                    TrajectoryRecord(
                        id=f"{r.id}-t{j}",
                        environment_id=r.id,
                        speed_mps=0.5,
                        length_m=1.0,
                        duration_s=waypoints[-1][3],
                        waypoints=waypoints,
                    )
                    for j in range(per_room)
                ],
            )


def _peak_bytes(stream: Callable[[], Iterator[bytes]]) -> tuple[int, int]:
    """Peak traced memory while consuming ``stream`` chunk by chunk; and the bytes it gave."""
    total = sum(len(c) for c in stream())  # warm caches (compiled statements, imports)
    gc.collect()
    tracemalloc.start()
    try:
        total = 0
        for chunk in stream():
            total += len(chunk)
            # Each chunk's session leaves some cyclic garbage for the collector's
            # next pass; collecting here measures what the stream keeps alive.
            gc.collect()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return peak, total


# (stream, rows per chunk, rooms at 1x, trajectories per room): 1x is 3 chunks, 10x is 30.
MEMORY_CASES = [("environments.jsonl", 1, 3, 0), ("trajectories.jsonl", 10, 1, 30)]


@pytest.mark.slow  # ~10 s: a full garbage collection per chunk under tracemalloc
@pytest.mark.parametrize(("name", "chunk", "rooms", "per_room"), MEMORY_CASES)
def test_memory_stays_flat_as_the_table_grows(
    settings: Settings, tmp_path: Path, name: str, chunk: int, rooms: int, per_room: int
) -> None:
    from app import migrate
    from app.db import build_engine, build_session_factory

    if not settings.is_sqlite:
        pytest.skip("the streaming code is the same on PostgreSQL; measured once, on SQLite")
    peaks: dict[str, int] = {}
    sizes: dict[str, int] = {}
    for label, scale in (("1x", 1), ("10x", 10)):
        engine = build_engine(
            settings.model_copy(update={"database_url": f"sqlite:///{tmp_path / label}.db"})
        )
        try:
            migrate.upgrade(engine)
            factory = build_session_factory(engine)
            if name == "environments.jsonl":
                _seed(factory, rooms * scale, per_room=per_room)
            else:
                _seed(factory, rooms, per_room=per_room * scale)
            stream = exports.STREAMS[name]
            peaks[label], sizes[label] = _peak_bytes(partial(stream, factory, chunk_rows=chunk))
            if label == "10x":
                # The same stream in one chunk holds every row: what the test must catch.
                peaks["whole"], _ = _peak_bytes(partial(stream, factory, chunk_rows=10_000))
        finally:
            engine.dispose()
    assert sizes["10x"] >= 9 * sizes["1x"]
    # Rows held would make the 10x peak about 9x the 1x one.
    assert peaks["10x"] < 1.5 * peaks["1x"], peaks
    assert peaks["whole"] > 3 * peaks["10x"], peaks
