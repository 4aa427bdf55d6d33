"""Time to generate the paper-sized dataset: 122 rooms and 20 trajectories each, on one core.

    .venv/bin/python benchmarks/bench_dataset.py [--bedrooms 61 --living-rooms 61 --per-env 20]

Prints the time for the rooms, for the trajectories, per room, and the total
against the 10-minute target. Pure ``planit``: no database.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

TARGET_S = 600.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bedrooms", type=int, default=61)
    parser.add_argument("--living-rooms", type=int, default=61)
    parser.add_argument("--per-env", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core

    from planit.dataset import generate_rooms, sample_room
    from planit.planning.sampler import SamplerConfig

    t0 = time.perf_counter()
    rooms = generate_rooms(args.bedrooms, args.living_rooms, args.seed)
    t_rooms = time.perf_counter() - t0
    config = SamplerConfig(n_trajectories=args.per_env)
    per_room: list[float] = []
    counts: list[int] = []
    t1 = time.perf_counter()
    for room in rooms:
        start = time.perf_counter()
        counts.append(len(sample_room(room.spec, args.seed, config)))
        per_room.append(time.perf_counter() - start)
    t_paths = time.perf_counter() - t1
    total = t_rooms + t_paths
    print(
        f"cores used: {len(os.sched_getaffinity(0)) if hasattr(os, 'sched_getaffinity') else '?'}"
    )
    print(f"rooms: {len(rooms)} in {t_rooms:.1f} s")
    print(
        f"trajectories: {sum(counts)} in {t_paths:.1f} s "
        f"(per room: median {statistics.median(per_room):.2f} s, max {max(per_room):.2f} s)"
    )
    short = [f"{r.id} ({c})" for r, c in zip(rooms, counts, strict=True) if c < args.per_env]
    print(f"rooms with fewer than {args.per_env}: {len(short)} {', '.join(short)}")
    print(f"total: {total:.1f} s = {total / TARGET_S:.2f} x the 600 s target")


if __name__ == "__main__":
    main()
