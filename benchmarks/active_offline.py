"""Which informativeness score picks better labels? A pool-based simulation, no database.

    python benchmarks/active_offline.py [--layouts 24 --per-room 20 --seeds 3]

Rooms are generated and split: two thirds are the pool whose trajectories can be
labelled, one third is held out. The truth is the reference preferences; a label
of a trajectory gives its bad waypoints (above the population's bad threshold,
``planit.crowd_sim``, noise-free) as one bad segment, up to k = 10 waypoints, and
nothing when no waypoint is bad. Every policy starts from the same random
``--batch`` labels; each round it labels ``--batch`` more unlabelled trajectories
(at most one label each) and EM refits warm. Policies: ``random`` (what the
balanced hand-out does while every trajectory has the same load), ``coverage``
and ``committee`` (top scores). Reported: the misclassification rate (``max``
aggregation) on the held-out rooms after each round, mean and standard error over seeds.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from planit.active.informativeness import CandidateRoom, Method, informativeness, path_costs
from planit.affordance.em import ConvergenceWarning, EMConfig, fit, training_set
from planit.affordance.features import instances_of
from planit.affordance.params import REFERENCE_PARAMS, AffordanceParams
from planit.affordance.priors import Prior
from planit.affordance.training import segment_waypoints
from planit.crowd_sim import noise_free_scores, waypoint_costs
from planit.dataset import generate_rooms, sample_room
from planit.evaluation.metrics import misclassification_rate
from planit.planning.sampler import SamplerConfig
from planit.world.geometry import polygon_area

CONFIG = EMConfig(background=True, planar_distance=True, prior=Prior(10.0), n_restarts=2)
POLICIES = ("random", "coverage", "committee")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layouts", type=int, default=24)
    parser.add_argument("--per-room", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--batch", type=int, default=20)
    parser.add_argument("--rounds", type=int, default=8)
    args = parser.parse_args()
    records = generate_rooms((args.layouts + 1) // 2, args.layouts // 2, seed=13)
    rooms, truths, paths = [], [], []
    for r in records:
        trajectories = sample_room(r.spec, 3, SamplerConfig(n_trajectories=args.per_room))
        p = [np.asarray(t.waypoints, dtype=float) for t in trajectories]
        inst = instances_of(r.spec, presence=True)
        rooms.append(CandidateRoom(inst, polygon_area(r.spec.room.polygon), p))
        truths.append([waypoint_costs(w, instances_of(r.spec), REFERENCE_PARAMS) for w in p])
        paths.append(p)
    flat = [c for room in truths for c in room]
    scores = noise_free_scores(flat)
    bad_cut = float(np.quantile(np.concatenate(flat), 0.8))  # BAD_SHARE 0.2
    held = list(range(0, len(rooms), 3))
    pool = [i for i in range(len(rooms)) if i not in held]
    offsets = np.cumsum([0] + [len(t) for t in truths])

    def bad_waypoints(room: int, j: int) -> np.ndarray:
        c, w = truths[room][j], paths[room][j]
        bad = c > bad_cut
        if not bad.any():
            return np.zeros((0, 2))
        return segment_waypoints(w, float(w[bad][0, 3]), float(w[bad][-1, 3]) + 1e-9, 10)[:, :2]

    def evaluate(params: AffordanceParams) -> float:
        rates = []
        for room in held:
            costs = path_costs(rooms[room], params, "max")
            rate = misclassification_rate(costs, scores[offsets[room] : offsets[room + 1]])
            if rate is not None:
                rates.append(rate)
        return float(np.mean(rates))

    curves = {p: np.zeros((args.seeds, args.rounds + 1)) for p in POLICIES}
    candidates = [(room, j) for room in pool for j in range(len(paths[room]))]
    for seed in range(args.seeds):
        rng = np.random.default_rng(seed)
        start = [candidates[i] for i in rng.choice(len(candidates), args.batch, replace=False)]
        for policy in POLICIES:
            policy_rng = np.random.default_rng(100 + seed)
            labelled = set(start)
            params: AffordanceParams | None = None
            for round_ in range(args.rounds + 1):
                by_room: dict[int, list[np.ndarray]] = {}
                for room, j in sorted(labelled):
                    by_room.setdefault(room, []).append(bad_waypoints(room, j))
                training = [
                    (np.concatenate(v), rooms[room].instances)
                    for room, v in sorted(by_room.items())
                ]
                areas = [rooms[room].area for room in sorted(by_room)]
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", ConvergenceWarning)
                    params = fit(
                        training_set(training, areas=areas), policy_rng, CONFIG, init=params
                    ).params
                curves[policy][seed, round_] = evaluate(params)
                if round_ == args.rounds:
                    break
                free = [c for c in candidates if c not in labelled]
                if policy == "random":
                    chosen = [free[i] for i in policy_rng.choice(len(free), args.batch, False)]
                else:
                    labelled_in = {
                        room: float(len(np.concatenate(v))) for room, v in by_room.items()
                    }
                    cand_rooms = [
                        CandidateRoom(
                            rooms[room].instances,
                            rooms[room].area,
                            rooms[room].paths,
                            labelled_in.get(room, 0.0),
                        )
                        for room in pool
                    ]
                    method: Method = "coverage" if policy == "coverage" else "committee"
                    s = informativeness(
                        method, training, params, cand_rooms, policy_rng, CONFIG, areas=areas
                    )
                    ranked = sorted(
                        (
                            (-float(s[k][j]), room, j)
                            for k, room in enumerate(pool)
                            for j in range(len(paths[room]))
                            if (room, j) not in labelled
                        )
                    )
                    chosen = [(room, j) for _, room, j in ranked[: args.batch]]
                labelled.update(chosen)
    labels = [args.batch * (r + 1) for r in range(args.rounds + 1)]
    print(f"{len(pool)} pool rooms, {len(held)} held out, {args.seeds} seeds; misclassification:")
    print("labels    " + " ".join(f"{n:6d}" for n in labels))
    for policy in POLICIES:
        print(f"{policy:9s} " + " ".join(f"{v:6.3f}" for v in curves[policy].mean(axis=0)))
    print("standard errors over seeds:")
    for policy in POLICIES:
        se = curves[policy].std(axis=0, ddof=1) / np.sqrt(args.seeds) if args.seeds > 1 else 0
        print(f"{policy:9s} " + " ".join(f"{v:6.3f}" for v in np.broadcast_to(se, len(labels))))


if __name__ == "__main__":
    main()
