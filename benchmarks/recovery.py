"""Parameter recovery: simulate a crowd from the reference preferences, fit, compare.

    python benchmarks/recovery.py [--rooms 60] [--per-room 20] [--annotators-per 3] [--noise 0.1]

Rooms are generated (half bedrooms, half living rooms), trajectories sampled,
and simulated annotators judge them (planit.crowd_sim); their bad segments
give the training waypoints (k = 10 per segment) and EM fits from random
starts. Prints, per activity type, the learned and true parameters and the
errors the issue's targets are stated in: μ in degrees, κ relative, Beta mean,
Gaussian mean in metres.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from planit.affordance import heatmaps
from planit.affordance.em import EMConfig, fit, training_set
from planit.affordance.features import instances_of
from planit.affordance.params import AT_A_DISTANCE, REFERENCE_PARAMS, TYPES, params_to_json
from planit.affordance.training import segment_waypoints
from planit.crowd_sim import judge, make_crowd, thresholds, waypoint_costs
from planit.dataset import generate_rooms, sample_room
from planit.planning.sampler import SamplerConfig
from planit.world.draw import write_png


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=60)
    parser.add_argument("--per-room", type=int, default=20)
    parser.add_argument("--annotators-per", type=int, default=3)
    parser.add_argument("--noise", type=float, default=0.1)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--heatmaps", type=Path, help="Write the learned model's pictures here.")
    args = parser.parse_args()
    began = time.perf_counter()
    rooms = generate_rooms(args.rooms // 2, args.rooms - args.rooms // 2, seed=args.seed)
    trajectories = []
    for room in rooms:
        for t in sample_room(room.spec, args.seed, SamplerConfig(n_trajectories=args.per_room)):
            trajectories.append((room, np.asarray(t.waypoints, dtype=float), t.duration_s))
    took = time.perf_counter() - began
    print(f"{len(rooms)} rooms, {len(trajectories)} trajectories in {took:.0f}s")
    truth = REFERENCE_PARAMS
    instances = {room.id: instances_of(room.spec) for room in rooms}
    costs = [waypoint_costs(w, instances[room.id], truth) for room, w, _ in trajectories]
    bad_above, good_below = thresholds(costs)
    rng = np.random.default_rng(args.seed)
    crowd = make_crowd(max(10, args.annotators_per), noise=args.noise, spammers=0.0, rng=rng)
    points: dict[str, list[np.ndarray]] = {}
    for (room, waypoints, duration), cost in zip(trajectories, costs, strict=True):
        for index in rng.choice(len(crowd), size=args.annotators_per, replace=False):
            for seg in judge(
                waypoints,
                cost,
                crowd[int(index)],
                bad_above=bad_above,
                good_below=good_below,
                duration_s=duration,
                fps=10.0,
                rng=rng,
            ):
                if seg.label == "bad":
                    points.setdefault(room.id, []).append(
                        segment_waypoints(waypoints, seg.start_s, seg.end_s)
                    )
    data = training_set([(np.concatenate(p), instances[k]) for k, p in points.items()])
    result = fit(data, np.random.default_rng(args.seed + 1), EMConfig(n_restarts=5, max_iter=500))
    print(
        f"{data.n_waypoints} bad waypoints ({data.n_dropped} unexplainable dropped), "
        f"{result.n_iter} iterations, converged {result.converged}, {result.seconds:.1f}s"
    )
    q = result.params
    for i, kind in enumerate(TYPES):
        dmu = math.degrees(abs(math.remainder(q.mu_h[i] - truth.mu_h[i], 2 * math.pi)))
        dk = (q.kappa_h[i] - truth.kappa_h[i]) / truth.kappa_h[i]
        line = (
            f"{kind.value:12s} human mu err {dmu:5.1f} deg, "
            f"kappa {q.kappa_h[i]:6.2f} vs {truth.kappa_h[i]:5.2f} ({dk:+.0%})"
        )
        if AT_A_DISTANCE[i]:
            dmo = math.degrees(abs(math.remainder(q.mu_o[i] - truth.mu_o[i], 2 * math.pi)))
            dko = (q.kappa_o[i] - truth.kappa_o[i]) / truth.kappa_o[i]
            m = q.alpha[i] / (q.alpha[i] + q.beta[i])
            mt = truth.alpha[i] / (truth.alpha[i] + truth.beta[i])
            line += (
                f"; target mu err {dmo:5.1f} deg, kappa {dko:+.0%}; Beta mean {m:.2f} vs {mt:.2f}"
            )
        else:
            line += f"; Gaussian mean {q.g[i]:.2f} vs {truth.g[i]:.2f} m"
        print(line)
    if args.heatmaps:
        for i, kind in enumerate(TYPES):
            write_png(heatmaps.activity_heatmap(q, i), args.heatmaps / f"learned-{kind.value}.png")
            if AT_A_DISTANCE[i]:
                write_png(
                    heatmaps.edge_curve(q, i), args.heatmaps / f"learned-edge-{kind.value}.png"
                )
        room = rooms[0]
        write_png(
            heatmaps.room_cost_map(room.spec, instances[room.id], q),
            args.heatmaps / f"learned-cost-map-{room.id}.png",
        )
        (args.heatmaps / "learned-parameters.json").write_text(
            json.dumps(params_to_json(q), indent=2) + "\n"
        )


if __name__ == "__main__":
    main()
