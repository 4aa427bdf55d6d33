"""Table I's methods trained as the service trains: on every other room, both categories.

    python benchmarks/pooled_training.py [--bedrooms 61] [--living-rooms 61] [--seed 0]
        [--crowd planit --crowd proxemic] [--spammers 0.1] [--cache FILE]

The paper's protocols train on one category (within category: the other folds'
rooms of the same category; cross category: every room of the other one). The
service's learn fits one model to every label, whatever the room, so the model a
researcher gets from the API is trained on both. This prints, on the paper-size set
of docs/evaluation.md (labelled in memory as ``benchmarks/planar_distance.py`` does,
so with ``planit`` and seed 0 these are the committed report's labels), for each
crowd and category and the same test folds:

- every method's misclassification within category (Table I) and trained with the
  other categories too (:func:`planit.evaluation.protocol.with_other_categories`),
  and the difference, paired over the test rooms;
- in each protocol, the paired margin of PlanIt's best aggregation over the best of
  the paper's baselines (Chance ... TPP, TPP trained on the same rooms) and over GBM.

The hand-made baselines learn nothing, so they score the same in both. Run time
on the 2-core machine: see docs/evaluation.md ("Trained on every category").
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from planar_distance import CATEGORIES, SHOWN, add_paper_set_arguments, margin, sampled_rooms

from planit.evaluation.metrics import Summary, paired_difference
from planit.evaluation.options import relabel
from planit.evaluation.protocol import (
    BASELINES,
    BEYOND_PAPER,
    Room,
    Settings,
    with_other_categories,
    within_category,
)
from planit.evaluation.report import display

METHODS = (*BASELINES, *BEYOND_PAPER, *SHOWN)
Results = dict[str, dict[str, Summary]]


def rate(results: Results, method: str) -> Summary:
    return results[method]["misclassification"]


def best_of(results: Results, methods: tuple[str, ...]) -> str:
    return min(methods, key=lambda m: rate(results, m).mean)


def compare(rooms: list[Room], category: str, settings: Settings, seed: int) -> None:
    """Both protocols on ``category``'s folds, printed side by side and as margins."""
    began = time.perf_counter()
    runs = {
        "within category": within_category(rooms, category, settings, methods=METHODS, seed=seed),
        "with the other category": with_other_categories(
            rooms, category, settings, methods=METHODS, seed=seed
        ),
    }
    within, pooled = runs.values()
    print(f"  {category}: misclassification (se over rooms); {time.perf_counter() - began:.0f} s")
    print(f"    {'method':18s} {'within category':17s} {'with the other':17s} other - within")
    for m in METHODS:
        a, b = rate(within, m), rate(pooled, m)
        d = paired_difference(b, a)
        print(f"    {display(m):18s} {a!s:17s} {b!s:17s} {d.mean:+.3f} (paired se {d.se:.3f})")
    for name, res in runs.items():
        ours = best_of(res, SHOWN)
        paper = best_of(res, BASELINES)
        print(
            f"    {name}: {display(ours)} over {display(paper)} "
            f"{margin(rate(res, paper), rate(res, ours))}; over GBM "
            f"{margin(rate(res, 'gbm'), rate(res, ours))}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_paper_set_arguments(parser)
    parser.add_argument("--cache", type=Path)
    args = parser.parse_args()
    began = time.perf_counter()
    base = sampled_rooms(args.bedrooms, args.living_rooms, args.seed, args.cache)
    settings = Settings(seed=args.seed)  # the service's defaults, as `planit evaluate`
    for preference in args.crowd or ["planit", "proxemic"]:
        rooms = relabel(base, spammers=args.spammers, preference=preference, seed=args.seed)
        print(f"crowd {preference!r}, {args.spammers:.0%} spammers, {len(rooms)} rooms")
        for category in CATEGORIES:
            compare(rooms, category, settings, args.seed)
            print(f"  ({time.perf_counter() - began:.0f} s so far)", flush=True)


if __name__ == "__main__":
    main()
