"""The close-proximity terms as planar densities: before and after, paired over rooms.

    python benchmarks/planar_distance.py [--bedrooms 61] [--living-rooms 61] [--seed 0]
        [--crowd planit --crowd proxemic] [--spammers 0.1] [--curve] [--cache FILE]

The paper-size set of docs/evaluation.md (``generate_rooms(61, 61, seed=0)``,
``sample_room(spec, 0, SamplerConfig())``), labelled in memory by
``options.relabel`` (30 annotators, 3 labels a trajectory, 10 % flips, 10 %
spammers, the seed) under each ``--crowd`` preference; with ``planit`` and
seed 0 these are the labels of the committed report. For each crowd and
category it prints, within category (5 folds), PlanIt's misclassification
with the paper's close-proximity term (``planar_distance=False``) and with
VM · N(r) / r (the default), both fitted by the paper's mixture (no exposure
refit, as when these figures were taken), their paired difference over rooms, TPP and GBM,
and the paired margins of each variant's best aggregation over them; then
cross category, and the g (metres) each variant fits to all rooms of a
category. ``--curve`` adds PlanIt (max)'s learning curve for both variants
(the report's label counts, two draws). ``--cache`` keeps the sampled rooms
(a pickle) between runs: sampling is most of a run's first 3 minutes.
"""

from __future__ import annotations

import argparse
import pickle
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from planit.affordance.params import TYPES
from planit.dataset import generate_rooms, sample_room
from planit.evaluation.metrics import Summary, paired_difference
from planit.evaluation.options import relabel
from planit.evaluation.protocol import (
    LEARNED,
    Labelled,
    Room,
    Settings,
    cross_category,
    fit_rooms,
    learning_curve,
    within_category,
)
from planit.planning.sampler import SamplerConfig

CATEGORIES = ("bedroom", "living_room")
VARIANTS = {"paper": False, "planar": True}
#: The aggregations compared (logsum is at chance either way).
SHOWN = ("planit-product", "planit-mean", "planit-max")


def variant(seed: int, planar: bool) -> Settings:
    """The protocol's settings with or without the planar terms, fitted by the paper's
    mixture alone (the exposure refit came later: these are the figures as measured); the
    corridor term pinned off, as it was."""
    return Settings(seed=seed, planar_distance=planar, exposure=False, corridor=False)


def add_paper_set_arguments(parser: argparse.ArgumentParser) -> None:
    """The options that pick the paper-size set and its crowds (``--cache`` apart)."""
    parser.add_argument("--bedrooms", type=int, default=61)
    parser.add_argument("--living-rooms", type=int, default=61)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--crowd", action="append", choices=("planit", "proxemic"))
    parser.add_argument("--spammers", type=float, default=0.1)


def sampled_rooms(bedrooms: int, living_rooms: int, seed: int, cache: Path | None) -> list[Room]:
    """The rooms with their sampled trajectories, unlabelled (read from ``cache`` if there)."""
    if cache is not None and cache.exists():
        rooms: list[Room] = pickle.loads(cache.read_bytes())
        return rooms
    rooms = []
    for record in generate_rooms(bedrooms, living_rooms, seed):
        trajectories = sample_room(record.spec, 0, SamplerConfig())
        rooms.append(
            Room(
                record.spec,
                [
                    Labelled(t.id, record.id, np.asarray(t.waypoints, dtype=float), [])
                    for t in trajectories
                ],
            )
        )
    if cache is not None:
        cache.write_bytes(pickle.dumps(rooms))
    return rooms


def margin(other: Summary, ours: Summary) -> str:
    d = paired_difference(other, ours)
    return f"{d.mean:+.3f} (paired se {d.se:.3f}, {d.mean / d.se:+.1f} se, {d.n} rooms)"


def best(results: dict[str, dict[str, Summary]]) -> str:
    return min(SHOWN, key=lambda m: results[m]["misclassification"].mean)


def compare_two_within(
    rooms: Sequence[Room],
    category: str,
    variants: dict[str, Settings],
    baselines_from: str,
    seed: int,
) -> None:
    """Within category, two variants' PlanIt aggregations, their paired difference, TPP and
    GBM (trained with the settings of the variant named ``baselines_from``), and each
    variant's best aggregation's paired margins over both. Shared by this file's siblings."""
    a_name, b_name = variants
    runs = {
        name: within_category(
            rooms,
            category,
            settings,
            methods=(*LEARNED, "tpp", "gbm") if name == baselines_from else LEARNED,
            seed=seed,
        )
        for name, settings in variants.items()
    }
    print(f"  within category, {category}: misclassification (se over rooms)")
    for m in SHOWN:
        a, b = runs[a_name][m]["misclassification"], runs[b_name][m]["misclassification"]
        print(f"    {m:15s} {a_name} {a}  {b_name} {b}  {a_name} - {b_name} {margin(a, b)}")
    for m in ("tpp", "gbm"):
        print(f"    {m:15s} {runs[baselines_from][m]['misclassification']}")
    for name, res in runs.items():
        ours = res[best(res)]["misclassification"]
        for m in ("tpp", "gbm"):
            other = runs[baselines_from][m]["misclassification"]
            print(f"    {name} best ({best(res)}) over {m}: {margin(other, ours)}")


def compare_two_cross(
    rooms: Sequence[Room], category: str, variants: dict[str, Settings], seed: int
) -> None:
    """PlanIt (max) trained on the other category, for each variant."""
    other = "bedroom" if category == "living_room" else "living_room"
    line = []
    for name, settings in variants.items():
        res = cross_category(rooms, other, category, settings, seed=seed)
        line.append(f"{name} {res['planit-max']['misclassification']}")
    print(f"  cross category (trained on {other}s), {category}, PlanIt (max): " + ", ".join(line))


def compare_within(rooms: Sequence[Room], category: str, seed: int) -> None:
    """:func:`compare_two_within` of the paper's close-proximity term and the planar one."""
    variants = {name: variant(seed, on) for name, on in VARIANTS.items()}
    compare_two_within(rooms, category, variants, "planar", seed)


def compare_cross(rooms: Sequence[Room], category: str, seed: int) -> None:
    """:func:`compare_two_cross` of the paper's close-proximity term and the planar one."""
    compare_two_cross(rooms, category, {n: variant(seed, on) for n, on in VARIANTS.items()}, seed)


def fitted_distances(rooms: Sequence[Room], category: str, seed: int) -> None:
    mine = [r for r in rooms if r.category == category]
    for name, on in VARIANTS.items():
        p = fit_rooms(mine, variant(seed, on), seed=seed)
        near = [
            f"{t.value} {p.g[i]:.2f}±{np.sqrt(p.s2[i]):.2f}"
            for i, t in enumerate(TYPES)
            if np.isfinite(p.g[i]) and p.eta[i] > 0
        ]
        print(f"  {category}, {name}: g ± sd, m: {', '.join(near)}; background η₀ {p.eta0[0]:.3f}")


def curves(rooms: Sequence[Room], category: str, seed: int) -> None:
    for name, on in VARIANTS.items():
        curve = learning_curve(rooms, category, variant(seed, on), methods=("planit-max",))
        points = "  ".join(f"{n}: {mean:.3f} (sd {sd:.3f})" for n, mean, sd in curve["planit-max"])
        print(f"  curve, {category}, {name}, PlanIt (max): {points}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_paper_set_arguments(parser)
    parser.add_argument("--curve", action="store_true")
    parser.add_argument("--cache", type=Path)
    args = parser.parse_args()
    began = time.perf_counter()
    base = sampled_rooms(args.bedrooms, args.living_rooms, args.seed, args.cache)
    for preference in args.crowd or ["planit", "proxemic"]:
        rooms = relabel(base, spammers=args.spammers, preference=preference, seed=args.seed)
        print(f"crowd {preference!r}, {args.spammers:.0%} spammers, {len(rooms)} rooms")
        for category in CATEGORIES:
            compare_within(rooms, category, args.seed)
            compare_cross(rooms, category, args.seed)
            fitted_distances(rooms, category, args.seed)
            if args.curve:
                curves(rooms, category, args.seed)
        print(f"  ({time.perf_counter() - began:.0f} s so far)", flush=True)


if __name__ == "__main__":
    main()
