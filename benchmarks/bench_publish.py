"""A learn's wall time at 10,000 rooms against the same learn at 100 rooms.

    python benchmarks/bench_publish.py [--rooms 100 10000] [--labelled-rooms 100]

Each size gets its own SQLite database. Both hold the same ``--labelled-rooms``
labelled rooms (copies of four generated rooms, two sampled trajectories each,
three simulated labels per trajectory), so the fit learns from exactly the same
waypoints; the larger database adds rooms nobody labelled yet, which is how a
deployment grows (rooms are generated in bulk, labels arrive over time). What a
learn does per room is then all that differs: the snapshot reads only labelled
rows and their rooms' specs, EM sees only labelled rooms, and publishing draws
at most ``PLANIT_LEARN_PUBLISH_ROOMS`` cost maps (default 24). It prints each
learn's wall time, the ratio measured in the same run (timings on a shared
machine are noisy: read the ratio), the cost of one on-demand map (the first
request draws it, the second reads the file), and what drawing every room's
map at learn time, as before, would have added.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.migrate import upgrade_database
from app.services import learning, room_maps, simulation, world
from app.settings import Settings
from planit.dataset import EnvironmentRecord, TrajectoryRecord, generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig

BASES = 4
TRAJECTORIES_PER_ROOM = 2


def base_rooms() -> list[tuple[EnvironmentRecord, list[TrajectoryRecord]]]:
    """Four generated rooms, each with its sampled trajectories (made once per run)."""
    rooms = generate_rooms(BASES // 2, BASES // 2, seed=5)
    return [
        (room, sample_room(room.spec, 5, SamplerConfig(n_trajectories=TRAJECTORIES_PER_ROOM)))
        for room in rooms
    ]


def populate(
    factory: SessionFactory,
    bases: list[tuple[EnvironmentRecord, list[TrajectoryRecord]]],
    n_rooms: int,
    n_labelled: int,
) -> None:
    """``n_rooms`` rooms (copies of the bases); the first ``n_labelled`` get trajectories."""
    batch = 1000
    for first in range(0, n_rooms, batch):
        records: list[EnvironmentRecord] = []
        paths: list[TrajectoryRecord] = []
        for i in range(first, min(n_rooms, first + batch)):
            room, trajectories = bases[i % len(bases)]
            env_id = f"bench-{i:05d}"
            spec = room.spec.model_copy(update={"id": env_id})
            records.append(EnvironmentRecord(id=env_id, description=room.description, spec=spec))
            if i < n_labelled:
                paths += [
                    t.model_copy(update={"id": f"{env_id}-t{j}", "environment_id": env_id})
                    for j, t in enumerate(trajectories)
                ]
        with transaction(factory) as session:
            world.add_environments(session, records)
            world.add_trajectories(session, paths)


def measure(
    bases: list[tuple[EnvironmentRecord, list[TrajectoryRecord]]],
    n_rooms: int,
    n_labelled: int,
    folder: Path,
) -> dict[str, float]:
    """Set a database up, label it, time one learn and one on-demand map (of a room
    the learn did not draw, when there are more rooms than the bound)."""
    settings = Settings(
        _env_file=None,
        database_url=f"sqlite:///{folder / 'planit.db'}",
        var_dir=folder / "var",
        media_root=folder / "media",
        learn_delay_s=0.0,
    )
    upgrade_database(settings)
    engine = build_engine(settings, name="bench-publish")
    factory = build_session_factory(engine)
    try:
        populate(factory, bases, n_rooms, min(n_labelled, n_rooms))
        simulation.simulate_crowd(
            factory, settings, simulation.CrowdSpec(n_annotators=10, labels_per_trajectory=3)
        )
        start = time.perf_counter()
        summary = learning.learn(factory, settings, seed=0)
        learn_s = time.perf_counter() - start
        version_id = int(summary["model_version"])
        with factory() as session:
            drawn = room_maps.rooms_to_publish(session, settings.learn_publish_rooms)
        undrawn = [f"bench-{i:05d}" for i in range(n_rooms) if f"bench-{i:05d}" not in drawn]
        unpublished = (undrawn or drawn)[0]
        start = time.perf_counter()
        room_maps.ensure_cost_map(factory, settings, version_id, unpublished)
        first_s = time.perf_counter() - start
        start = time.perf_counter()
        room_maps.ensure_cost_map(factory, settings, version_id, unpublished)
        second_s = time.perf_counter() - start
    finally:
        engine.dispose()
    return {
        "learn_s": learn_s,
        "labels": float(summary["n_labels"]),
        "waypoints": float(summary["n_waypoints"]),
        "drawn": float(len(drawn)),
        "first_s": first_s,
        "second_s": second_s,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, nargs=2, default=[100, 10_000])
    parser.add_argument("--labelled-rooms", type=int, default=100)
    args = parser.parse_args()
    bases = base_rooms()
    results: dict[int, dict[str, float]] = {}
    for n_rooms in args.rooms:
        with tempfile.TemporaryDirectory(prefix="bench-publish-") as tmp:
            results[n_rooms] = r = measure(bases, n_rooms, args.labelled_rooms, Path(tmp))
        print(
            f"{n_rooms:>6} rooms ({min(args.labelled_rooms, n_rooms)} labelled, "
            f"{r['labels']:.0f} labels, {r['waypoints']:.0f} waypoints): "
            f"learn {r['learn_s']:.2f} s, "
            f"{r['drawn']:.0f} cost maps drawn; an undrawn room's map: first request "
            f"{r['first_s'] * 1000:.0f} ms, second {r['second_s'] * 1000:.1f} ms"
        )
    small, large = args.rooms
    ratio = results[large]["learn_s"] / results[small]["learn_s"]
    print(f"learn at {large} rooms / at {small} rooms: {ratio:.2f}x (same run)")
    per_map = results[large]["first_s"]
    print(
        f"drawing every room's map at learn time (before) would add about "
        f"{per_map * (large - results[large]['drawn']):.0f} s at {large} rooms "
        f"({per_map:.2f} s a map)"
    )


if __name__ == "__main__":
    main()
