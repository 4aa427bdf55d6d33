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

from planar_distance import (  # the benchmark beside this file
    add_paper_set_arguments,
    compare_two_cross,
    compare_two_within,
    sampled_rooms,
)

from planit.evaluation.options import relabel
from planit.evaluation.protocol import (
    Room,
    Settings,
    learning_curve,
)

CATEGORIES = ("bedroom", "living_room")
VARIANTS = {"mixture": False, "exposure": True}


def settings(exposure: bool, args: argparse.Namespace) -> Settings:
    return Settings(seed=args.seed, exposure=exposure, presence=not args.no_presence)


def variants(args: argparse.Namespace) -> dict[str, Settings]:
    """The protocol's defaults fitted by the paper's mixture alone and with the refit."""
    return {name: settings(on, args) for name, on in VARIANTS.items()}


def curves(rooms: Sequence[Room], category: str, args: argparse.Namespace) -> None:
    for name, on in VARIANTS.items():
        curve = learning_curve(rooms, category, settings(on, args), methods=("planit-max",))
        points = "  ".join(f"{n}: {mean:.3f} (sd {sd:.3f})" for n, mean, sd in curve["planit-max"])
        print(f"  curve, {category}, {name}, PlanIt (max): {points}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_paper_set_arguments(parser)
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
            compare_two_within(rooms, category, variants(args), "mixture", args.seed)
            compare_two_cross(rooms, category, variants(args), args.seed)
            if args.curve:
                curves(rooms, category, args)
        print(f"  ({time.perf_counter() - began:.0f} s so far)", flush=True)


if __name__ == "__main__":
    main()
