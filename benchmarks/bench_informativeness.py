"""Seconds to score and store every trajectory's informativeness (docs/active.md).

    python benchmarks/bench_informativeness.py [--rooms 60 --per-room 20] [--layouts 12]
        [--database-url sqlite:///var/bench-inf.db]

Science: ``--layouts`` generated rooms, each with ``--per-room`` sampled
trajectories, repeated to ``--rooms`` rooms (sampling is the slow part, and the
scores' cost depends on the numbers of rooms, trajectories, waypoints and
instances, not on the layouts). Half of each room's trajectories are
"labelled": their waypoints above the 80th percentile of the reference cost
give up to k = 10 bad waypoints each. The fit is EM with the default learn
settings (background, presence, planar distance, MAP prior 10); then each
method is timed once (``committee`` with 4 members of 5 iterations).

Database (with ``--database-url``, which must name an empty database): the
same trajectories inserted with video rows, then the service's load of the
candidates and :func:`app.services.informativeness.store_scores` timed in one
transaction that is rolled back.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from planit.active.informativeness import (
    CandidateRoom,
    committee_params,
    informativeness,
    rank_disagreement,
)
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import instances_of
from planit.affordance.params import REFERENCE_PARAMS
from planit.affordance.priors import Prior
from planit.affordance.training import segment_waypoints
from planit.crowd_sim import waypoint_costs
from planit.dataset import EnvironmentRecord, TrajectoryRecord, generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from planit.world.geometry import polygon_area

CONFIG = EMConfig(background=True, planar_distance=True, prior=Prior(10.0))


def layouts(n: int, per_room: int) -> list[tuple[EnvironmentRecord, list[TrajectoryRecord]]]:
    rooms = generate_rooms((n + 1) // 2, n // 2, seed=11)
    return [(r, sample_room(r.spec, 7, SamplerConfig(n_trajectories=per_room))) for r in rooms]


def science(
    args: argparse.Namespace, made: list[tuple[EnvironmentRecord, list[TrajectoryRecord]]]
) -> None:
    training, areas, rooms = [], [], []
    for i in range(args.rooms):
        record, trajectories = made[i % len(made)]
        truth = instances_of(record.spec)
        inst = instances_of(record.spec, presence=True)
        area = polygon_area(record.spec.room.polygon)
        paths = [np.asarray(t.waypoints, dtype=float) for t in trajectories]
        costs = [waypoint_costs(p, truth, REFERENCE_PARAMS) for p in paths]
        cut = float(np.quantile(np.concatenate(costs), 0.8))
        bad = [
            segment_waypoints(p, float(p[c > cut][0, 3]), float(p[c > cut][-1, 3]) + 1e-9, 10)
            for p, c in zip(paths[: len(paths) // 2], costs, strict=False)
            if (c > cut).any()
        ]
        if bad:
            training.append((np.concatenate(bad)[:, :2], inst))
            areas.append(area)
        rooms.append(CandidateRoom(inst, area, paths, float(sum(len(b) for b in bad))))
    began = time.perf_counter()
    data = training_set(training, areas=areas)
    params = fit(data, np.random.default_rng(0), CONFIG).params
    n_paths = sum(len(r.paths) for r in rooms)
    n_points = sum(len(p) for r in rooms for p in r.paths)
    print(
        f"{args.rooms} rooms, {n_paths} trajectories, {n_points} waypoints; "
        f"{data.n_waypoints} labelled waypoints; fit {time.perf_counter() - began:.2f}s"
    )
    for method in ("coverage", "committee"):
        began = time.perf_counter()
        scores = informativeness(
            method, training, params, rooms, np.random.default_rng(1), CONFIG, areas=areas
        )
        seconds = time.perf_counter() - began
        q = np.quantile(np.concatenate(scores), [0.1, 0.5, 0.9])
        print(f"  {method:9s} {seconds:6.2f}s  score p10/p50/p90 {q[0]:.3f} {q[1]:.3f} {q[2]:.3f}")
    members = committee_params(training, params, np.random.default_rng(1), CONFIG, areas=areas)
    d = np.concatenate(rank_disagreement(members, rooms))
    q = np.quantile(d, [0.1, 0.5, 0.9])
    print(f"  D alone: p10/p50/p90 {q[0]:.3f} {q[1]:.3f} {q[2]:.3f}, max {d.max():.3f}")


def database(
    args: argparse.Namespace, made: list[tuple[EnvironmentRecord, list[TrajectoryRecord]]]
) -> None:
    from sqlalchemy import insert

    from app import migrate
    from app.db import build_engine, build_session_factory, transaction
    from app.models import ModelVersion, Trajectory, Video
    from app.services import informativeness as service
    from app.services import world
    from app.settings import Settings

    settings = Settings(database_url=args.database_url, environment="test")
    engine = build_engine(settings, name="bench-informativeness")
    migrate.upgrade(engine)
    factory = build_session_factory(engine)
    ids: list[str] = []
    with transaction(factory) as session:
        envs, trajs, videos = [], [], []
        for i in range(args.rooms):
            record, trajectories = made[i % len(made)]
            env_id = f"{record.id}-c{i}"
            spec = record.spec.model_copy(update={"id": env_id})
            envs.append(EnvironmentRecord(id=env_id, spec=spec))
            for j, t in enumerate(trajectories):
                tid = f"{env_id}-t{j}"
                ids.append(tid)
                trajs.append(
                    {
                        "id": tid,
                        "environment_id": env_id,
                        "waypoints": [list(w) for w in t.waypoints],
                        "duration_s": t.duration_s,
                        "length_m": t.length_m,
                        "speed_mps": t.speed_mps,
                    }
                )
                videos.append(
                    {
                        "trajectory_id": tid,
                        "path": f"videos/{tid}.webm",
                        "fps": 10.0,
                        "n_frames": 10,
                        "duration_s": 1.0,
                        "width": 16,
                        "height": 16,
                        "codec": "vp8",
                        "size_bytes": 1,
                        "sha256": "0" * 64,
                    }
                )
        world.add_environments(session, envs)
        session.execute(insert(Trajectory), trajs)
        session.execute(insert(Video), videos)
    rng = np.random.default_rng(2)
    with factory() as session:
        began = time.perf_counter()
        found = service.candidates(session, presence=True)
        loaded = time.perf_counter() - began
        scores = {t: float(rng.random()) for t in ids}
        version = ModelVersion(
            schema_version=1,
            parameters={},
            log_likelihood_trace=[],
            n_iter=0,
            converged=True,
            n_labels=0,
            n_waypoints=0,
            n_annotators=0,
            fit_seconds=0.0,
        )
        session.add(version)
        session.flush()
        began = time.perf_counter()
        service.store_scores(session, version.id, scores, 3)
        stored = time.perf_counter() - began
        session.rollback()
    print(
        f"  {engine.dialect.name}: load {sum(len(r[2]) for r in found)} candidates {loaded:.2f}s, "
        f"store_scores {stored:.2f}s"
    )
    engine.dispose()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=60)
    parser.add_argument("--per-room", type=int, default=20)
    parser.add_argument("--layouts", type=int, default=12)
    parser.add_argument("--database-url")
    args = parser.parse_args()
    made = layouts(args.layouts, args.per_room)
    science(args, made)
    if args.database_url:
        database(args, made)


if __name__ == "__main__":
    main()
