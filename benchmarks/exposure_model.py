"""The exposure-normalised EM against the paper's mixture: Table I's protocol, paired over rooms.

    python benchmarks/exposure_model.py [--bedrooms 61] [--living-rooms 61] [--seed 0]
        [--crowd planit --crowd proxemic] [--spammers 0.1] [--no-presence] [--curve]
        [--cache FILE]

The paper-size set of docs/evaluation.md, labelled in memory by
``options.relabel`` exactly as ``benchmarks/planar_distance.py`` does (same
rooms, trajectories and labels; ``--cache`` is the same pickle). For each
crowd and category it prints, within category (5 folds), PlanIt's
misclassification fitted by the paper's mixture (the protocol's defaults:
background, presence, planar terms, MAP) and refitted by the
exposure-normalised EM (:mod:`planit.affordance.exposure`), their paired
difference over rooms, TPP and GBM, and each variant's best aggregation's
paired margins over both; then cross category. ``--curve`` adds PlanIt (max)'s
learning curve for both.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from pathlib import Path

from planar_distance import SHOWN, best, margin, sampled_rooms  # the benchmark beside this file

from planit.evaluation.options import relabel
from planit.evaluation.protocol import (
    LEARNED,
    Room,
    Settings,
    cross_category,
    learning_curve,
    within_category,
)

CATEGORIES = ("bedroom", "living_room")
VARIANTS = {"mixture": False, "exposure": True}


def settings(exposure: bool, args: argparse.Namespace) -> Settings:
    return Settings(seed=args.seed, exposure=exposure, presence=not args.no_presence)


def compare_within(rooms: Sequence[Room], category: str, args: argparse.Namespace) -> None:
    runs = {
        name: within_category(
            rooms,
            category,
            settings(on, args),
            methods=(*LEARNED, "tpp", "gbm") if not on else LEARNED,
            seed=args.seed,
        )
        for name, on in VARIANTS.items()
    }
    mixture, exposed = runs["mixture"], runs["exposure"]
    print(f"  within category, {category}: misclassification (se over rooms)")
    for m in SHOWN:
        a, b = mixture[m]["misclassification"], exposed[m]["misclassification"]
        print(f"    {m:15s} mixture {a}  exposure {b}  mixture - exposure {margin(a, b)}")
    for m in ("tpp", "gbm"):
        print(f"    {m:15s} {mixture[m]['misclassification']}")
    for name, res in runs.items():
        ours = res[best(res)]["misclassification"]
        for m in ("tpp", "gbm"):
            other = mixture[m]["misclassification"]
            print(f"    {name} best ({best(res)}) over {m}: {margin(other, ours)}")


def compare_cross(rooms: Sequence[Room], category: str, args: argparse.Namespace) -> None:
    other = "bedroom" if category == "living_room" else "living_room"
    line = []
    for name, on in VARIANTS.items():
        res = cross_category(rooms, other, category, settings(on, args), seed=args.seed)
        line.append(f"{name} {res['planit-max']['misclassification']}")
    print(f"  cross category (trained on {other}s), {category}, PlanIt (max): " + ", ".join(line))


def curves(rooms: Sequence[Room], category: str, args: argparse.Namespace) -> None:
    for name, on in VARIANTS.items():
        curve = learning_curve(rooms, category, settings(on, args), methods=("planit-max",))
        points = "  ".join(f"{n}: {mean:.3f} (sd {sd:.3f})" for n, mean, sd in curve["planit-max"])
        print(f"  curve, {category}, {name}, PlanIt (max): {points}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bedrooms", type=int, default=61)
    parser.add_argument("--living-rooms", type=int, default=61)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--crowd", action="append", choices=("planit", "proxemic"))
    parser.add_argument("--spammers", type=float, default=0.1)
    parser.add_argument("--no-presence", action="store_true", help="Fit without presence.")
    parser.add_argument("--curve", action="store_true")
    parser.add_argument("--cache", type=Path)
    args = parser.parse_args()
    began = time.perf_counter()
    base = sampled_rooms(args.bedrooms, args.living_rooms, args.seed, args.cache)
    for preference in args.crowd or ["planit", "proxemic"]:
        rooms = relabel(base, spammers=args.spammers, preference=preference, seed=args.seed)
        print(f"crowd {preference!r}, {args.spammers:.0%} spammers, {len(rooms)} rooms")
        for category in CATEGORIES:
            compare_within(rooms, category, args)
            compare_cross(rooms, category, args)
            if args.curve:
                curves(rooms, category, args)
        print(f"  ({time.perf_counter() - began:.0f} s so far)", flush=True)


if __name__ == "__main__":
    main()
