"""RRT*'s path cost as a ratio to the grid optimum, after 1 s and 5 s (issue 12).

    python benchmarks/bench_planning.py [--rooms 4] [--queries 3] [--weight 1.0] [--times 1 5]

A model is learned first, in memory, from a simulated crowd's labels in the 8
generated living rooms of seed 0 (:mod:`planit.planning.simulated_model`).
The queries are in other rooms, the generated living rooms of seed 1: in each,
``--queries`` start/goal pairs from the sampler's endpoint candidates, the
farthest-apart first. For every query the ``grid`` plan is the reference
(J* and its time), and ``rrtstar`` is run with each time limit (seed 0); the
ratio is J(rrtstar) / J*, every J from the one evaluator
(:func:`planit.planning.objective.path_cost`). Printed: the median, the
worst and the median iterations per time limit. Issue 12's targets:
<= 1.1 after 1 s, <= 1.2 after 5 s.

Timings on a shared 2-core machine are noisy; RRT* is stopped by the clock,
so a busy machine gives it fewer iterations.
"""

from __future__ import annotations

import argparse
import itertools
import statistics
import time

import numpy as np

from planit.dataset import generate_rooms
from planit.planning.collision import CollisionWorld
from planit.planning.preference import NoPathFound, plan
from planit.planning.sampler import endpoint_candidates
from planit.planning.simulated_model import learned_on_living_rooms
from planit.world.spec import EnvironmentSpec


def queries(spec: EnvironmentSpec, n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The ``n`` farthest-apart endpoint pairs of a room, no endpoint used twice."""
    ends = endpoint_candidates(spec, CollisionWorld.from_spec(spec))
    pairs = sorted(
        itertools.combinations(range(len(ends)), 2),
        key=lambda ij: -float(np.linalg.norm(ends[ij[0]] - ends[ij[1]])),
    )
    used: set[int] = set()
    out = []
    for i, j in pairs:
        if i in used or j in used:
            continue
        out.append((ends[i], ends[j]))
        used |= {i, j}
        if len(out) == n:
            break
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=4, help="generated living rooms of seed 1")
    parser.add_argument("--queries", type=int, default=3, help="start/goal pairs per room")
    parser.add_argument("--weight", type=float, default=1.0)
    parser.add_argument("--times", type=float, nargs="+", default=[1.0, 5.0])
    args = parser.parse_args()

    began = time.perf_counter()
    params = learned_on_living_rooms(8, seed=0)
    print(f"model learned from a simulated crowd in {time.perf_counter() - began:.1f} s")
    ratios: dict[float, list[float]] = {t: [] for t in args.times}
    iterations: dict[float, list[int]] = {t: [] for t in args.times}
    grid_s: list[float] = []
    failed: dict[float, int] = dict.fromkeys(args.times, 0)
    for record in generate_rooms(0, args.rooms, seed=1):
        spec = record.spec
        for start, goal in queries(spec, args.queries):
            t0 = time.perf_counter()
            try:
                grid = plan(spec, params, start, goal, planner="grid", weight=args.weight)
            except NoPathFound:
                # Endpoint candidates are not all joined (a narrow passage splits a room).
                print(f"{spec.id} {start.round(2)} -> {goal.round(2)}: not joined, skipped")
                continue
            grid_s.append(time.perf_counter() - t0)
            line = f"{spec.id} {start.round(2)} -> {goal.round(2)}: grid J {grid.cost:.2f}"
            for limit in args.times:
                try:
                    rrt = plan(
                        spec,
                        params,
                        start,
                        goal,
                        planner="rrtstar",
                        weight=args.weight,
                        time_limit_s=limit,
                        seed=0,
                    )
                except NoPathFound as exc:  # out of time (PlanningTimeout) or not found
                    failed[limit] += 1
                    line += f", rrt* {limit:g} s: no path ({exc})"
                    continue
                ratios[limit].append(rrt.cost / grid.cost)
                iterations[limit].append(int(rrt.stats["iterations"]))
                line += f", rrt* {limit:g} s {rrt.cost / grid.cost:.3f}"
            print(line)
    print(
        f"\n{len(grid_s)} queries, weight {args.weight:g}; grid plan (cost map included) "
        f"median {statistics.median(grid_s) * 1000:.0f} ms, max {max(grid_s) * 1000:.0f} ms"
    )
    for limit in args.times:
        r = ratios[limit]
        print(
            f"rrt* after {limit:g} s: J / J_grid median {statistics.median(r):.3f}, "
            f"worst {max(r):.3f}, best {min(r):.3f}, "
            f"median iterations {statistics.median(iterations[limit]):.0f}, "
            f"no path in {failed[limit]} of {len(r) + failed[limit]}"
        )


if __name__ == "__main__":
    main()
