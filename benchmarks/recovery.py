"""Recovery on predictions: simulate a crowd from the reference preferences, fit, compare maps.

    python benchmarks/recovery.py [--rooms 60] [--per-room 20] [--annotators 30]
        [--labels-per 3] [--noise 0.1] [--prior-strength 10] [--no-background]
        [--presence] [--corridor] [--no-planar] [--no-exposure]

Rooms are generated (half bedrooms, half living rooms), trajectories sampled,
and simulated annotators (planit.crowd_sim, with their quirks) judge them
under a true preference (``--preference``: ``planit``, the reference
parameters, or ``proxemic``); their bad segments give the training waypoints (k = 10
per segment) and EM fits them as the service does (MAP priors, background
component, planar close-proximity terms, three starts, then the
exposure-normalised refit), except that the presence component is off unless
``--presence`` (the ``planit`` truth has none), and ``--corridor`` adds the
corridor term, which the service leaves off by default. Printed (planit.evaluation.recovery):

- (``planit`` only) per activity type, the correlation of learned and true Ψ over the reachable
  cells of its local 2 m x 2 m grid (the target at the rooms' median
  human-target distance for that type), with the bad waypoints' share of that
  type and, for reference, the parameter errors;
- the correlation of the learned and true room cost maps (mean and minimum
  over rooms);
- the misclassification rate of each aggregation against the noise-free
  truth (every trajectory scored from the true cost, without annotator noise).

The demo's size: ``--rooms 12 --per-room 5 --annotators 10 --labels-per 3``.
"""

from __future__ import annotations

import argparse
import json
import math
import pickle
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planit.affordance import exposure, heatmaps
from planit.affordance.em import EMConfig, FitResult, fit, training_set
from planit.affordance.features import Instances, instances_of
from planit.affordance.params import (
    AT_A_DISTANCE,
    REFERENCE_PARAMS,
    TYPES,
    AffordanceParams,
    params_to_json,
)
from planit.affordance.priors import Prior
from planit.affordance.training import segment_waypoints
from planit.crowd_sim import Crowd, make_crowd, noise_free_scores
from planit.dataset import EnvironmentRecord, generate_rooms, sample_room
from planit.evaluation.learned import AGGREGATIONS, trajectory_cost
from planit.evaluation.metrics import misclassification_rate
from planit.evaluation.recovery import activity_correlation, reachable_cells, room_correlation
from planit.planning.sampler import SamplerConfig
from planit.preferences import PREFERENCE_NAMES, Preference, get_preference
from planit.world.draw import write_png
from planit.world.geometry import polygon_area
from planit.world.spec import EnvironmentSpec


@dataclass
class Trajectory:
    room: EnvironmentRecord
    waypoints: np.ndarray
    duration_s: float


def sample(args: argparse.Namespace) -> list[Trajectory]:
    """The rooms' sampled trajectories (from ``--cache`` when it holds this draw)."""
    key = f"rooms{args.rooms}-per{args.per_room}-seed{args.seed}.pickle"
    if args.cache and (args.cache / key).exists():
        cached: list[Trajectory] = pickle.loads((args.cache / key).read_bytes())
        return cached
    rooms = generate_rooms(args.rooms // 2, args.rooms - args.rooms // 2, seed=args.seed)
    config = SamplerConfig(n_trajectories=args.per_room)
    trajectories = [
        Trajectory(room, np.asarray(t.waypoints, dtype=float), t.duration_s)
        for room in rooms
        for t in sample_room(room.spec, args.seed, config)
    ]
    if args.cache:
        args.cache.mkdir(parents=True, exist_ok=True)
        (args.cache / key).write_bytes(pickle.dumps(trajectories))
    return trajectories


def label(
    trajectories: list[Trajectory], costs: list[np.ndarray], args: argparse.Namespace
) -> dict[str, list[np.ndarray]]:
    """Bad waypoints per room from the simulated crowd."""
    rng = np.random.default_rng(args.seed if args.crowd_seed is None else args.crowd_seed)
    people = make_crowd(args.annotators, noise=args.noise, spammers=args.spammers, rng=rng)
    crowd = Crowd.judging(people, costs)
    points: dict[str, list[np.ndarray]] = defaultdict(list)
    for t, cost in zip(trajectories, costs, strict=True):
        for _person, segments in crowd.label(
            t.waypoints, cost, k=args.labels_per, duration_s=t.duration_s, fps=10.0, rng=rng
        ):
            for seg in segments:
                if seg.label == "bad":
                    points[t.room.id].append(segment_waypoints(t.waypoints, seg.start_s, seg.end_s))
    return points


def learn(
    trajectories: list[Trajectory],
    points: dict[str, list[np.ndarray]],
    instances: dict[str, Instances],
    args: argparse.Namespace,
) -> FitResult:
    specs = {t.room.id: t.room.spec for t in trajectories}
    ids = sorted(points)
    bad = {k: np.concatenate(points[k]) for k in ids}
    data = training_set(
        [(bad[k], instances[k]) for k in ids],
        areas=None if args.no_background else [polygon_area(specs[k].room.polygon) for k in ids],
    )
    config = EMConfig(
        n_restarts=args.restarts,
        max_iter=500,
        background=not args.no_background,
        prior=Prior(args.prior_strength),
        nearest_start=not args.random_starts,
        planar_distance=args.planar,
        corridor=args.corridor,
    )
    seed = args.seed if args.crowd_seed is None else args.crowd_seed
    result = fit(data, np.random.default_rng(seed + 1), config)
    print(
        f"{data.n_waypoints} bad waypoints ({data.n_dropped} unexplainable dropped), "
        f"{result.n_iter} iterations, converged {result.converged}, {result.seconds:.1f}s"
    )
    if not args.exposure:
        return result
    seen: dict[str, list[np.ndarray]] = defaultdict(list)
    for t in trajectories:
        seen[t.room.id].append(np.asarray(t.waypoints, dtype=float)[:, :2])
    rooms = [
        exposure.ExposureRoom(
            bad[k][:, :2],
            np.concatenate(seen[k]),
            np.full(sum(len(s) for s in seen[k]), float(args.labels_per)),
            instances[k],
        )
        for k in ids
    ]
    exposed = exposure.fit(
        exposure.exposure_set(rooms, stride=args.exposure_stride), result.params, config
    )
    print(
        f"exposure-normalised EM from that fit: {exposed.n_iter} iterations, converged "
        f"{exposed.converged}, {exposed.safeguarded} refused, {exposed.seconds:.1f}s"
    )
    return exposed


def typical_distances(instances: dict[str, Instances]) -> dict[int, float]:
    """Median human-target distance of each at-a-distance type over the rooms."""
    found: dict[int, list[float]] = defaultdict(list)
    for inst in instances.values():
        for t, h, o in zip(inst.type_index, inst.human, inst.target, strict=True):
            found[int(t)].append(float(np.linalg.norm(o - h)))
    return {t: float(np.median(v)) for t, v in found.items()}


def parameter_errors(q: AffordanceParams, truth: AffordanceParams, i: int) -> str:
    dmu = math.degrees(abs(math.remainder(q.mu_h[i] - truth.mu_h[i], 2 * math.pi)))
    line = f"mu_h {dmu:5.1f} deg, kappa_h {q.kappa_h[i]:6.2f}/{truth.kappa_h[i]:4.2f}"
    if AT_A_DISTANCE[i]:
        dmo = math.degrees(abs(math.remainder(q.mu_o[i] - truth.mu_o[i], 2 * math.pi)))
        m = q.alpha[i] / (q.alpha[i] + q.beta[i])
        mt = truth.alpha[i] / (truth.alpha[i] + truth.beta[i])
        line += f"; mu_o {dmo:5.1f} deg, kappa_o {q.kappa_o[i]:6.2f}/{truth.kappa_o[i]:4.2f}"
        return line + f"; Beta mean {m:.2f}/{mt:.2f}"
    return line + f"; g {q.g[i]:.2f}/{truth.g[i]:.2f} m"


def report_activities(
    q: AffordanceParams, instances: dict[str, Instances], specs: list[EnvironmentSpec]
) -> None:
    """Per activity type: grid correlations against the reference parameters."""
    truth = REFERENCE_PARAMS
    distances = typical_distances(instances)
    eta = q.eta / q.eta.sum()
    print(
        f"\n{'activity':12s} {'grid corr':>9s} {'rank corr':>9s} {'cells':>6s} {'eta':>6s}"
        "  parameters"
    )
    for i in truth.components:
        kind = TYPES[i]
        distance = distances.get(i, 1.0) if AT_A_DISTANCE[i] else 0.5
        cells = reachable_cells(i, specs)
        corr = activity_correlation(q, truth, i, distance, cells)
        rank_corr = activity_correlation(q, truth, i, distance, cells, rank=True)
        errors = parameter_errors(q, truth, i)
        print(
            f"{kind.value:12s} {corr:9.3f} {rank_corr:9.3f} {int(cells.sum()):6d} "
            f"{eta[i]:6.1%}  {errors}"
        )


def report_rooms(
    q: AffordanceParams,
    trajectories: list[Trajectory],
    costs: list[np.ndarray],
    instances: dict[str, Instances],
    truth: Preference,
) -> None:
    """Room cost-map correlations and misclassification against the noise-free truth."""
    specs = {t.room.id: t.room.spec for t in trajectories}
    for rank in (False, True):
        rooms = [room_correlation(spec, q, truth, rank=rank) for spec in specs.values()]
        print(
            f"room cost maps{' (rank)' if rank else ''}: correlation mean {np.nanmean(rooms):.3f}, "
            f"min {np.nanmin(rooms):.3f}"
        )
    truth_scores = noise_free_scores(costs)
    by_room: dict[str, list[int]] = defaultdict(list)
    for n, t in enumerate(trajectories):
        by_room[t.room.id].append(n)
    print("misclassification against the noise-free truth (mean over rooms):")
    for how in AGGREGATIONS:
        rates = []
        for room_id, members in by_room.items():
            area = polygon_area(specs[room_id].room.polygon)
            ours = [
                trajectory_cost(trajectories[n].waypoints, instances[room_id], q, how, area=area)
                for n in members
            ]
            rate = misclassification_rate(ours, list(truth_scores[members]))
            rates.append(np.nan if rate is None else rate)
        print(f"  {how:8s} {np.nanmean(rates):.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rooms", type=int, default=60)
    parser.add_argument("--per-room", type=int, default=20)
    parser.add_argument("--annotators", type=int, default=30)
    parser.add_argument("--labels-per", type=int, default=3)
    parser.add_argument("--noise", type=float, default=0.1)
    parser.add_argument("--spammers", type=float, default=0.0)
    parser.add_argument("--preference", choices=PREFERENCE_NAMES, default="planit")
    parser.add_argument("--prior-strength", type=float, default=10.0)
    parser.add_argument("--no-background", action="store_true")
    parser.add_argument("--restarts", type=int, default=3)
    parser.add_argument("--presence", action="store_true", help="Fit the presence component.")
    parser.add_argument(
        "--corridor",
        action="store_true",
        help="The at-a-distance types' corridor term (off in the service by default).",
    )
    parser.add_argument("--random-starts", action="store_true", help="No nearest-instance start.")
    parser.add_argument(
        "--planar",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="Close-proximity terms as planar densities (the service's default).",
    )
    parser.add_argument(
        "--exposure",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="Refit with the exposure-normalised EM (planit.affordance.exposure; the "
        "service's default).",
    )
    parser.add_argument(
        "--exposure-stride",
        type=int,
        default=exposure.EXPOSURE_STRIDE,
        help="Every how many labelled waypoints one enters the exposure.",
    )
    parser.add_argument("--seed", type=int, default=0, help="Rooms, trajectories, crowd, EM.")
    parser.add_argument("--crowd-seed", type=int, help="Another crowd and EM on the same rooms.")
    parser.add_argument("--heatmaps", type=Path, help="Write the learned model's pictures here.")
    parser.add_argument("--cache", type=Path, help="Keep sampled trajectories here between runs.")
    args = parser.parse_args()
    began = time.perf_counter()
    trajectories = sample(args)
    n_rooms = len({t.room.id for t in trajectories})
    print(
        f"{n_rooms} rooms, {len(trajectories)} trajectories in {time.perf_counter() - began:.0f}s"
    )
    instances = {t.room.id: instances_of(t.room.spec, presence=args.presence) for t in trajectories}
    truth = get_preference(args.preference)
    costs = [truth(t.waypoints, t.room.spec) for t in trajectories]
    points = label(trajectories, costs, args)
    result = learn(trajectories, points, instances, args)
    q = result.params
    if args.preference == "planit":
        report_activities(
            q, instances, list({t.room.id: t.room.spec for t in trajectories}.values())
        )
    report_rooms(q, trajectories, costs, instances, truth)
    if args.heatmaps:
        write_pictures(q, trajectories[0].room, instances, args.heatmaps)


def montage(images: list[np.ndarray], columns: int = 3) -> np.ndarray:
    """Equal-sized BGR images side by side, ``columns`` to a row, on white."""
    blank = np.full_like(images[0], 255)
    rows = [
        np.hstack((images[i : i + columns] + [blank] * columns)[:columns])
        for i in range(0, len(images), columns)
    ]
    return np.vstack(rows)


def write_pictures(
    q: AffordanceParams, room: EnvironmentRecord, instances: dict[str, Instances], out: Path
) -> None:
    """The learned model's pictures: every heatmap (one by one and together), the edge
    curves together, a room's cost map and the parameters."""
    tops, edges = [], []
    for i in q.components:
        kind = TYPES[i]
        tops.append(heatmaps.activity_heatmap(q, i))
        write_png(tops[-1], out / f"learned-{kind.value}.png")
        if AT_A_DISTANCE[i]:
            edges.append(heatmaps.edge_curve(q, i))
    write_png(montage(tops), out / "learned-affordances.png")
    write_png(montage(edges), out / "learned-edge-curves.png")
    write_png(
        heatmaps.room_cost_map(room.spec, instances[room.id], q),
        out / f"learned-cost-map-{room.id}.png",
    )
    (out / "learned-parameters.json").write_text(json.dumps(params_to_json(q), indent=2) + "\n")


if __name__ == "__main__":
    main()
