"""A learn's wall time at 10,000 rooms against the same learn at 100 rooms.

Each size gets its own SQLite database. Both hold the same ``--labelled-rooms``
labelled rooms (copies of four generated rooms, two sampled trajectories each,
three simulated labels per trajectory), so the fit learns from exactly the same
waypoints; the larger database adds rooms nobody labelled yet, which is how a
deployment grows (rooms are generated in bulk, labels arrive over time). What a
learn does per room is then all that differs: the snapshot reads only labelled
rows and their rooms' specs, EM sees only labelled rooms, and publishing draws
at most ``PLANIT_LEARN_PUBLISH_ROOMS`` cost maps (default 24). It prints each
learn's wall time (best of ``--repeats`` learns per size, interleaved, each
repeat warm-started from the last in both databases alike), the ratio measured
in the same run (timings on a shared machine are noisy: read the ratio), the
cost of one on-demand map (the first request draws it, the second reads the
file), and what drawing every room's map at learn time, as before, would have
added.

    python benchmarks/bench_publish.py [--rooms 100 10000] [--labelled-rooms 100] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any

from sqlalchemy import Engine, select

from app.db import SessionFactory, build_engine, build_session_factory, transaction
from app.migrate import upgrade_database
from app.models import Environment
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


def prepare(
    bases: list[tuple[EnvironmentRecord, list[TrajectoryRecord]]],
    n_rooms: int,
    n_labelled: int,
    folder: Path,
) -> tuple[Settings, Engine]:
    """A migrated, populated and labelled database of ``n_rooms`` rooms in ``folder``."""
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
    populate(factory, bases, n_rooms, min(n_labelled, n_rooms))
    simulation.simulate_crowd(
        factory, settings, simulation.CrowdSpec(n_annotators=10, labels_per_trajectory=3)
    )
    return settings, engine


def time_learn(settings: Settings, engine: Engine) -> tuple[float, dict[str, Any]]:
    """One learn's wall time, seconds, and its summary."""
    start = time.perf_counter()
    summary = learning.learn(build_session_factory(engine), settings, seed=0)
    return time.perf_counter() - start, summary


def time_on_demand(settings: Settings, engine: Engine, version_id: int) -> dict[str, float]:
    """How many maps the learn drew, and the first and second request of one it did not."""
    factory = build_session_factory(engine)
    with factory() as session:
        drawn = room_maps.rooms_to_publish(session, settings.learn_publish_rooms)
        rooms = list(session.scalars(select(Environment.id).order_by(Environment.id)))
    undrawn = [room for room in rooms if room not in set(drawn)]
    room = (undrawn or drawn)[0]
    start = time.perf_counter()
    room_maps.ensure_cost_map(factory, settings, version_id, room)
    first_s = time.perf_counter() - start
    start = time.perf_counter()
    room_maps.ensure_cost_map(factory, settings, version_id, room)
    second_s = time.perf_counter() - start
    return {"drawn": float(len(drawn)), "first_s": first_s, "second_s": second_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, nargs=2, default=[100, 10_000])
    parser.add_argument("--labelled-rooms", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3, help="Learns per size, interleaved.")
    args = parser.parse_args()
    bases = base_rooms()
    with tempfile.TemporaryDirectory(prefix="bench-publish-") as tmp:
        dbs = {n: prepare(bases, n, args.labelled_rooms, Path(tmp) / str(n)) for n in args.rooms}
        times: dict[int, list[float]] = {n: [] for n in args.rooms}
        summaries: dict[int, dict[str, Any]] = {}
        on_demand: dict[int, dict[str, float]] = {}
        # Interleaved: each repeat learns the same data from the same warm start in both.
        for _ in range(args.repeats):
            for n, (settings, engine) in dbs.items():
                seconds, summaries[n] = time_learn(settings, engine)
                times[n].append(seconds)
        for n, (settings, engine) in dbs.items():
            on_demand[n] = r = time_on_demand(settings, engine, int(summaries[n]["model_version"]))
            engine.dispose()
            print(
                f"{n:>6} rooms ({min(args.labelled_rooms, n)} labelled, "
                f"{summaries[n]['n_labels']} labels, {summaries[n]['n_waypoints']} waypoints): "
                f"learn {min(times[n]):.2f} s (best of {args.repeats}: "
                f"{', '.join(f'{t:.2f}' for t in times[n])}), {r['drawn']:.0f} cost maps drawn; "
                f"an undrawn room's map: first request {r['first_s'] * 1000:.0f} ms, "
                f"second {r['second_s'] * 1000:.1f} ms"
            )
    small, large = args.rooms
    ratio = min(times[large]) / min(times[small])
    r = on_demand[large]
    print(f"learn at {large} rooms / at {small} rooms: {ratio:.2f}x (best of each, same run)")
    print(
        f"drawing every room's map at learn time (before) would add about "
        f"{r['first_s'] * (large - r['drawn']):.0f} s at {large} rooms "
        f"({r['first_s']:.2f} s a map)"
    )


if __name__ == "__main__":
    main()
